include(GoogleTest)
# Per-test time limit; scripts/sanitize.sh raises it (ASan runs the command-level tests'
# dozens of hddnet_colmap processes several times slower).
set(HDDNET_TEST_TIMEOUT 600 CACHE STRING "Seconds each test may run")
# hddnet_add_test(<name> <source>... LIBS <lib>...): one GoogleTest executable, registered with CTest.
function(hddnet_add_test name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_options(${name} PRIVATE ${HDDNET_WARNINGS})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)  # tests/testing/
  target_compile_definitions(${name} PRIVATE
    HDDNET_TEST_TMP_DIR="${CMAKE_BINARY_DIR}/test_tmp"
    HDDNET_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    HDDNET_COLMAP_EXE="$<TARGET_FILE:hddnet_colmap>"
    COLMAP_EXECUTABLE="${COLMAP_EXECUTABLE}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${HDDNET_TEST_TIMEOUT})
endfunction()

# HDDNET_TEST_MODULES (a list) restricts the test folders built, for quick local loops.
set(HDDNET_TEST_MODULES "" CACHE STRING "Test folders to build (empty = all)")
foreach(module util image database nets features synth controllers matching evaluation pairing geometry sfm localization visualization interop training colmap_plugin pipelines package)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    if(NOT HDDNET_TEST_MODULES OR module IN_LIST HDDNET_TEST_MODULES)
      add_subdirectory(${module})
    endif()
  endif()
endforeach()
