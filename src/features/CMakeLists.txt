add_library(hddnet_features STATIC
  keypoint_selection.cc
  extractor.cc)
target_link_libraries(hddnet_features PUBLIC hddnet_nets hddnet_util ${OpenCV_LIBS} Eigen3::Eigen)
target_compile_options(hddnet_features PRIVATE ${HDDNET_WARNINGS})
