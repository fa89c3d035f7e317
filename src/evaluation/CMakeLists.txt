# hddnet_evaluation: homography-sequence metrics, local-feature methods, reports.
# LibTorch enters only through methods_hddnet.cc, built when hddnet_features is a
# real library (the HDD-Net extractor); without it the `hddnet` method reports that
# it is unavailable and the rest works.
add_library(hddnet_evaluation STATIC
  hpatches.cc
  homography_eval.cc
  methods.cc
  process.cc
  report.cc)
target_include_directories(hddnet_evaluation PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_evaluation PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_evaluation PUBLIC
  hddnet_matching hddnet_util Eigen3::Eigen
  opencv_core opencv_imgcodecs opencv_features2d
  PRIVATE SQLite::SQLite3)

option(HDDNET_EVAL_WITH_HDDNET "Build the hddnet evaluation method when hddnet_features exists" ON)
set(HDDNET_EVALUATION_WITH_HDDNET OFF)
if(HDDNET_EVAL_WITH_HDDNET AND TARGET hddnet_features)
  get_target_property(_hddnet_features_type hddnet_features TYPE)
  if(NOT _hddnet_features_type STREQUAL "INTERFACE_LIBRARY")
    set(HDDNET_EVALUATION_WITH_HDDNET ON)
  endif()
endif()
if(HDDNET_EVALUATION_WITH_HDDNET)
  target_sources(hddnet_evaluation PRIVATE methods_hddnet.cc)
  target_compile_definitions(hddnet_evaluation PRIVATE HDDNET_EVALUATION_WITH_HDDNET)
  target_link_libraries(hddnet_evaluation PUBLIC hddnet_features)
endif()
# tests/evaluation builds the hddnet method's test only when the method is built.
set_property(GLOBAL PROPERTY HDDNET_EVALUATION_WITH_HDDNET ${HDDNET_EVALUATION_WITH_HDDNET})
message(STATUS "hddnet_evaluation: hddnet method ${HDDNET_EVALUATION_WITH_HDDNET}")
