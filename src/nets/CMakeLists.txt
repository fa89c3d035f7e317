# The model file's configuration and byte layout, without LibTorch: light code (and the
# fuzzers) depend on this alone.
add_library(hddnet_model_format STATIC
  model_config.cc
  model_format.cc)
target_link_libraries(hddnet_model_format PUBLIC hddnet_util)
target_compile_options(hddnet_model_format PRIVATE ${HDDNET_WARNINGS})

add_library(hddnet_nets STATIC
  batch_norm_relu.cc
  layers.cc
  keynet.cc
  descriptor.cc
  quantized_conv.cc
  handcrafted_cpu.cc
  detector_cpu.cc
  small_conv_cpu.cc
  hddnet.cc
  model_file.cc)
target_link_libraries(hddnet_nets PUBLIC hddnet_model_format hddnet_util ${TORCH_LIBRARIES})
# The custom kernels split their work with at::parallel_for (see the top CMakeLists).
target_link_libraries(hddnet_nets PRIVATE OpenMP::OpenMP_CXX)
target_compile_options(hddnet_nets PRIVATE ${HDDNET_WARNINGS})
