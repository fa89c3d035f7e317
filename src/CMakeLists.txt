# The core library, one static library per concern; hddnet_core bundles them.
# Each folder's CMakeLists.txt defines hddnet_<folder>.
add_subdirectory(util)
add_subdirectory(image)
add_subdirectory(database)
add_subdirectory(nets)
add_subdirectory(features)
add_subdirectory(synth)
add_subdirectory(controllers)
# Modules owned by later stages are added when present.
foreach(module matching evaluation pairing geometry sfm training)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()

add_library(hddnet_core INTERFACE)
target_link_libraries(hddnet_core INTERFACE
  hddnet_util hddnet_image hddnet_database hddnet_nets hddnet_features hddnet_synth
  hddnet_controllers)
foreach(module matching pairing geometry sfm)
  if(TARGET hddnet_${module})
    target_link_libraries(hddnet_core INTERFACE hddnet_${module})
  endif()
endforeach()
