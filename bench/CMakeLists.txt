# Benchmarks: scripts over the installed commands (bench/*.sh), and a per-stage profile
# of extraction (not installed; bench/extraction_bench.sh documents how to call it).
add_executable(hddnet_extraction_profile extraction_profile.cc)
target_link_libraries(hddnet_extraction_profile PRIVATE hddnet_core hddnet_training
  hddnet_option_manager)
target_compile_options(hddnet_extraction_profile PRIVATE ${HDDNET_WARNINGS})
