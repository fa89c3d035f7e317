hddnet_add_test(localization_test
  reconstruction_test.cc
  localizer_test.cc
  evaluation_test.cc
  benchmark_split_test.cc
  triangulation_test.cc
  model_errors_test.cc
  LIBS hddnet_localization)
