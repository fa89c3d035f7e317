include(GoogleTest)
# hddnet_add_test(<name> <source>... LIBS <lib>...): one GoogleTest executable, registered with CTest.
function(hddnet_add_test name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_options(${name} PRIVATE ${HDDNET_WARNINGS})
  target_compile_definitions(${name} PRIVATE
    HDDNET_TEST_TMP_DIR="${CMAKE_BINARY_DIR}/test_tmp"
    HDDNET_COLMAP_EXE="$<TARGET_FILE:hddnet_colmap>"
    COLMAP_EXECUTABLE="${COLMAP_EXECUTABLE}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

add_subdirectory(util)
add_subdirectory(image)
add_subdirectory(database)
add_subdirectory(nets)
add_subdirectory(features)
add_subdirectory(synth)
add_subdirectory(controllers)
foreach(module matching evaluation geometry training)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
