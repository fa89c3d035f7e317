# The extraction options alone, without LibTorch: what the command layer needs to parse and
# check them in processes that never load the networks (colmap_plugin/CMakeLists.txt).
add_library(hddnet_feature_options STATIC extraction_options.cc)
target_link_libraries(hddnet_feature_options PUBLIC hddnet_util opencv_core Eigen3::Eigen)
target_include_directories(hddnet_feature_options SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_compile_options(hddnet_feature_options PRIVATE ${HDDNET_WARNINGS})

add_library(hddnet_features STATIC
  keypoint_selection.cc
  extractor.cc)
target_link_libraries(hddnet_features PUBLIC hddnet_feature_options hddnet_nets hddnet_util
                                             ${OpenCV_LIBS} Eigen3::Eigen)
target_compile_options(hddnet_features PRIVATE ${HDDNET_WARNINGS})
