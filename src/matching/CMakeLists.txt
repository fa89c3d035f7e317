# hddnet_matching: descriptor matching (Eigen only; no LibTorch).
add_library(hddnet_matching STATIC
  matcher.cc)
target_include_directories(hddnet_matching PUBLIC ${PROJECT_SOURCE_DIR}/src)
# -ffp-contract=fast: the AVX-512 and AVX2 kernels fuse each multiply-add (matcher.cc), so
# that their dot products are bit-identical to each other.
target_compile_options(hddnet_matching PRIVATE ${HDDNET_WARNINGS} -ffp-contract=fast)
target_link_libraries(hddnet_matching PUBLIC hddnet_util Eigen3::Eigen)
