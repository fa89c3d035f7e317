hddnet_add_test(nets_test
  model_config_test.cc
  batch_norm_relu_test.cc
  keynet_test.cc
  descriptor_test.cc
  hddnet_test.cc
  small_conv_cpu_test.cc
  quantized_conv_test.cc
  model_file_test.cc
  LIBS hddnet_nets)

# The same tests on the capped code paths (HDDNET_MAX_ISA): an AVX-512 CI machine would
# otherwise never run the AVX2 and baseline versions of the kernels.
foreach(isa avx2 generic)
  add_test(NAME NetsTest.UnderIsaCap_${isa} COMMAND nets_test)
  set_tests_properties(NetsTest.UnderIsaCap_${isa} PROPERTIES
    ENVIRONMENT HDDNET_MAX_ISA=${isa} TIMEOUT ${HDDNET_TEST_TIMEOUT})
endforeach()
