add_library(hddnet_controllers STATIC
  feature_extraction.cc
  feature_matching.cc)
target_link_libraries(hddnet_controllers PUBLIC
  hddnet_features hddnet_database hddnet_image hddnet_matching hddnet_pairing hddnet_geometry
  hddnet_sfm hddnet_util)
target_compile_options(hddnet_controllers PRIVATE ${HDDNET_WARNINGS})
