add_library(hddnet_nets STATIC
  model_config.cc
  batch_norm_relu.cc
  layers.cc
  keynet.cc
  descriptor.cc
  handcrafted_cpu.cc
  detector_cpu.cc
  hddnet.cc
  model_file.cc)
target_link_libraries(hddnet_nets PUBLIC hddnet_util ${TORCH_LIBRARIES})
target_compile_options(hddnet_nets PRIVATE ${HDDNET_WARNINGS})
# model_config.h is torch-free; hddnet_nets_config lets light code depend on it alone.
