hddnet_add_test(nets_test
  model_config_test.cc
  batch_norm_relu_test.cc
  keynet_test.cc
  descriptor_test.cc
  hddnet_test.cc
  small_conv_cpu_test.cc
  model_file_test.cc
  LIBS hddnet_nets)
