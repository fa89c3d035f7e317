hddnet_add_test(sfm_test
  colmap_runner_test.cc
  mapper_test.cc
  model_analyzer_test.cc
  LIBS hddnet_sfm)
