# tests for src/synth (and colmap_plugin/generate_scene_command.cc, which only wraps it)
hddnet_add_test(synth_test
  random_test.cc
  texture_test.cc
  scene_test.cc
  homography_sequence_test.cc
  LIBS hddnet_synth opencv_features2d opencv_calib3d)

hddnet_add_test(synth_generate_scene_command_test
  generate_scene_command_test.cc
  ${PROJECT_SOURCE_DIR}/colmap_plugin/generate_scene_command.cc
  LIBS hddnet_synth Boost::program_options)
target_include_directories(synth_generate_scene_command_test PRIVATE
  ${PROJECT_SOURCE_DIR}/colmap_plugin)
