# Runs the hddnet_colmap executable itself: options, help, exit codes.
hddnet_add_test(colmap_plugin_test
  feature_extractor_command_test.cc
  LIBS hddnet_nets hddnet_synth hddnet_util)
target_include_directories(colmap_plugin_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
add_dependencies(colmap_plugin_test hddnet_colmap)
