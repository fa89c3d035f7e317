# hddnet_matching: descriptor matching (Eigen only; no LibTorch).
add_library(hddnet_matching STATIC
  matcher.cc)
target_include_directories(hddnet_matching PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_matching PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_matching PUBLIC hddnet_util Eigen3::Eigen)
