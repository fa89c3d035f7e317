# hddnet_sfm: drives the stock colmap executable (mapper, model_analyzer) as a
# subprocess and parses its results. No LibTorch.
add_library(hddnet_sfm STATIC
  colmap_runner.cc
  mapper.cc
  model_analyzer.cc)
target_include_directories(hddnet_sfm PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_sfm PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_sfm PUBLIC hddnet_util)

# The feature-matching pipeline (src/controllers/feature_matching.cc) belongs to
# hddnet_controllers but needs matching, pairing, geometry and sfm, which are defined after
# src/controllers; it is added to that library here so that src/controllers/CMakeLists.txt
# stays as it is.
if(TARGET hddnet_controllers AND TARGET hddnet_matching)
  target_sources(hddnet_controllers PRIVATE ${PROJECT_SOURCE_DIR}/src/controllers/feature_matching.cc)
  target_link_libraries(hddnet_controllers PUBLIC hddnet_matching hddnet_pairing hddnet_geometry hddnet_sfm)
endif()
