hddnet_add_test(evaluation_test
  hpatches_test.cc
  homography_eval_test.cc
  methods_test.cc
  process_test.cc
  report_test.cc
  LIBS hddnet_evaluation)
