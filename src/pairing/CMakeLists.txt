# hddnet_pairing: which image pairs to match (exhaustive, list, sequential, retrieval).
add_library(hddnet_pairing STATIC
  pairing.cc)
target_include_directories(hddnet_pairing PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_pairing PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_pairing PUBLIC hddnet_database hddnet_util Eigen3::Eigen)
