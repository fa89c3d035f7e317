# hddnet_geometry: geometric verification (by colmap matches_importer), pose errors
# against ground truth (similarity alignment) and absolute pose (P3P LO-RANSAC, Ceres
# refinement). No LibTorch.
add_library(hddnet_geometry STATIC
  absolute_pose.cc
  alignment.cc
  nerf_transforms.cc
  verification.cc)
target_include_directories(hddnet_geometry PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_geometry PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_geometry PUBLIC hddnet_image hddnet_sfm hddnet_util Eigen3::Eigen Ceres::ceres)
