# hddnet_sfm: drives the stock colmap executable (mapper, model_analyzer) as a
# subprocess and parses its results. No LibTorch.
add_library(hddnet_sfm STATIC
  colmap_runner.cc
  mapper.cc
  model_analyzer.cc)
target_include_directories(hddnet_sfm PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_sfm PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_sfm PUBLIC hddnet_util PRIVATE hddnet_database)
