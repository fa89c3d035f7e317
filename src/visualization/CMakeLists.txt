# hddnet_visualization: pictures of keypoints and matches (draw_keypoints, draw_matches).
add_library(hddnet_visualization STATIC drawing.cc)
target_link_libraries(hddnet_visualization PUBLIC hddnet_database hddnet_image hddnet_util
  opencv_core opencv_imgproc)
target_compile_options(hddnet_visualization PRIVATE ${HDDNET_WARNINGS})
