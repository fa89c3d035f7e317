# Matching needs no LibTorch; extraction does. They are separate so that the commands
# which only match, map or localise start without loading it (colmap_plugin/CMakeLists.txt).
add_library(hddnet_matching_controller STATIC feature_matching.cc)
target_link_libraries(hddnet_matching_controller PUBLIC
  hddnet_database hddnet_image hddnet_matching hddnet_pairing hddnet_geometry hddnet_sfm
  hddnet_util)
target_compile_options(hddnet_matching_controller PRIVATE ${HDDNET_WARNINGS})

add_library(hddnet_extraction_controller STATIC feature_extraction.cc)
target_link_libraries(hddnet_extraction_controller PUBLIC
  hddnet_features hddnet_database hddnet_image hddnet_util)
target_compile_options(hddnet_extraction_controller PRIVATE ${HDDNET_WARNINGS})

add_library(hddnet_controllers INTERFACE)
target_link_libraries(hddnet_controllers INTERFACE hddnet_matching_controller
                                                   hddnet_extraction_controller)
