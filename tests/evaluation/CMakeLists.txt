hddnet_add_test(evaluation_test
  hpatches_test.cc
  homography_eval_test.cc
  methods_test.cc
  process_test.cc
  report_test.cc
  LIBS hddnet_evaluation)

# The hddnet method needs LibTorch; its test is separate so that the rest stays light.
get_property(_with_hddnet GLOBAL PROPERTY HDDNET_EVALUATION_WITH_HDDNET)
if(_with_hddnet)
  hddnet_add_test(evaluation_hddnet_test methods_hddnet_test.cc LIBS hddnet_evaluation)
  target_include_directories(evaluation_hddnet_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
endif()
