# hddnet_localization: visual localisation against a reference model with known poses
# (the paper's Aachen Day-Night experiment): benchmark file formats, the reference model's
# triangulation (by colmap point_triangulator), the native localiser and its evaluation.
# No LibTorch.
add_library(hddnet_localization STATIC
  benchmark_split.cc
  evaluation.cc
  localizer.cc
  model_errors.cc
  pairs.cc
  reconstruction.cc
  triangulation.cc)
target_include_directories(hddnet_localization PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_localization PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_localization PUBLIC
  hddnet_geometry hddnet_database hddnet_pairing hddnet_sfm hddnet_image hddnet_util Eigen3::Eigen)
