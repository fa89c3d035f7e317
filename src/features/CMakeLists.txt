# The extraction options and the keypoint selection, without LibTorch: what the command
# layer needs to parse and check the options in processes that never load the networks
# (colmap_plugin/CMakeLists.txt); the options' checks include the selection's.
add_library(hddnet_feature_options STATIC extraction_options.cc keypoint_selection.cc)
target_link_libraries(hddnet_feature_options PUBLIC hddnet_util opencv_core opencv_imgproc
                                                    Eigen3::Eigen)
target_include_directories(hddnet_feature_options SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_compile_options(hddnet_feature_options PRIVATE ${HDDNET_WARNINGS})

add_library(hddnet_features STATIC extractor.cc)
target_link_libraries(hddnet_features PUBLIC hddnet_feature_options hddnet_nets hddnet_util
                                             ${OpenCV_LIBS} Eigen3::Eigen)
target_compile_options(hddnet_features PRIVATE ${HDDNET_WARNINGS})
