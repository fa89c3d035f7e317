# hddnet_training: synthetic pairs, HDD-Net's losses and the trainer behind hddnet_train.
add_library(hddnet_training STATIC
  config.cc
  pair_generator.cc
  losses.cc
  op_profile.cc
  trainer.cc
  trainer_step.cc
  trainer_validation.cc
  trainer_checkpoint.cc
  trainer_log.cc
  trainer_options.cc)
target_include_directories(hddnet_training PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_include_directories(hddnet_training SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_compile_options(hddnet_training PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_training PUBLIC hddnet_util hddnet_nets ${TORCH_LIBRARIES}
  opencv_core opencv_imgproc opencv_imgcodecs)
