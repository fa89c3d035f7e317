# hddnet_geometry: geometric verification (by colmap matches_importer) and pose errors
# against ground truth (similarity alignment). No LibTorch.
add_library(hddnet_geometry STATIC
  alignment.cc
  verification.cc)
target_include_directories(hddnet_geometry PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_geometry PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_geometry PUBLIC hddnet_sfm hddnet_util Eigen3::Eigen)
