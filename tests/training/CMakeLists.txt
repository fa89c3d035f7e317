hddnet_add_test(training_pair_generator_test pair_generator_test.cc LIBS hddnet_training)
hddnet_add_test(training_config_test config_test.cc LIBS hddnet_training)
hddnet_add_test(training_losses_test losses_test.cc LIBS hddnet_training)
hddnet_add_test(training_op_profile_test op_profile_test.cc LIBS hddnet_training)
hddnet_add_test(training_trainer_test trainer_test.cc LIBS hddnet_training)
# The end-to-end test also runs the extractor on the trained model when it is built.
if(TARGET hddnet_features)
  get_target_property(_training_features_type hddnet_features TYPE)
  if(NOT _training_features_type STREQUAL "INTERFACE_LIBRARY")
    target_link_libraries(training_trainer_test PRIVATE hddnet_features)
    target_compile_definitions(training_trainer_test PRIVATE HDDNET_TRAINING_TEST_WITH_EXTRACTOR)
  endif()
endif()
# The shipped configs must parse and pass Check().
target_compile_definitions(training_trainer_test PRIVATE
  HDDNET_TRAIN_CONFIG_DIR="${PROJECT_SOURCE_DIR}/train/configs")
