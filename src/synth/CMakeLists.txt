# hddnet_synth: synthetic images with exact ground truth (textures, a multi-view scene,
# homography sequences) for the demo, the tests and the trainer's tests.
add_library(hddnet_synth STATIC
  texture.cc
  scene.cc
  homography_sequence.cc)
target_include_directories(hddnet_synth PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_synth PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_synth PUBLIC hddnet_util opencv_core opencv_imgproc opencv_imgcodecs
                      Eigen3::Eigen)
