hddnet_add_test(controllers_test
  feature_extraction_test.cc
  LIBS hddnet_controllers hddnet_synth)
target_include_directories(controllers_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
hddnet_add_test(controllers_colmap_test
  feature_extraction_colmap_test.cc
  LIBS hddnet_controllers hddnet_synth)
target_include_directories(controllers_colmap_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)

# The matching pipeline (src/controllers/feature_matching.cc): planted descriptors, and a
# full extraction -> matching -> COLMAP verification -> mapper run on a generated scene.
hddnet_add_test(controllers_matching_test
  feature_matching_test.cc
  LIBS hddnet_controllers hddnet_localization hddnet_synth)
target_include_directories(controllers_matching_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
