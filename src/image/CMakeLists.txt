# hddnet_image: image reading (OpenCV + libexif), camera models, image listing, masks.
add_library(hddnet_image STATIC
  bitmap.cc
  camera_models.cc
  image_list.cc)
target_include_directories(hddnet_image PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_image PRIVATE ${HDDNET_WARNINGS})
# OpenCV_LIBS holds every component found at the top level; this module needs only these.
target_link_libraries(hddnet_image
  PUBLIC hddnet_util Eigen3::Eigen opencv_core opencv_imgproc opencv_imgcodecs
  PRIVATE PkgConfig::EXIF)
target_include_directories(hddnet_image SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
