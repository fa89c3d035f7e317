hddnet_add_test(features_test
  keypoint_selection_test.cc
  extractor_test.cc
  LIBS hddnet_features hddnet_synth)
target_include_directories(features_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
