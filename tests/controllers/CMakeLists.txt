hddnet_add_test(controllers_test
  feature_extraction_test.cc
  LIBS hddnet_controllers hddnet_synth)
target_include_directories(controllers_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
hddnet_add_test(controllers_colmap_test
  feature_extraction_colmap_test.cc
  LIBS hddnet_controllers hddnet_synth)
target_include_directories(controllers_colmap_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
