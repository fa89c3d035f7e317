# pipelines: the ETH SfM benchmark and localisation drivers are scripts over the installed
# commands (sharing common.sh); nothing to build for them.
install(PROGRAMS eth_benchmark.sh localisation.sh DESTINATION ${CMAKE_INSTALL_DATADIR}/hddnet_colmap/pipelines)
install(FILES common.sh DESTINATION ${CMAKE_INSTALL_DATADIR}/hddnet_colmap/pipelines)

# The matching speed benchmark (bench/matching_bench.cc) is built here because
# bench/CMakeLists.txt builds nothing (its benchmarks are scripts).
if(HDDNET_BUILD_BENCH AND TARGET hddnet_matching)
  add_executable(hddnet_matching_bench ${PROJECT_SOURCE_DIR}/bench/matching_bench.cc)
  target_link_libraries(hddnet_matching_bench PRIVATE hddnet_matching hddnet_util)
  target_compile_options(hddnet_matching_bench PRIVATE ${HDDNET_WARNINGS})
endif()
