# hddnet_matching: descriptor matching (Eigen only; no LibTorch).
add_library(hddnet_matching STATIC
  matcher.cc)
target_include_directories(hddnet_matching PUBLIC ${PROJECT_SOURCE_DIR}/src)
# -ffp-contract=fast: the AVX-512 and AVX2 kernels fuse each multiply-add (matcher.cc), so
# that their dot products are bit-identical to each other. GCC contracts only in a pass
# gated by -fexpensive-optimizations (on from -O2): set here, an -O1 build (the sanitizer
# build) fuses too; found by scripts/sanitize.sh, where the kernels stopped matching the
# fused reference. At -O0 nothing is contracted.
target_compile_options(hddnet_matching PRIVATE ${HDDNET_WARNINGS} -ffp-contract=fast
  $<$<CXX_COMPILER_ID:GNU>:-fexpensive-optimizations>)
target_link_libraries(hddnet_matching PUBLIC hddnet_util Eigen3::Eigen)
