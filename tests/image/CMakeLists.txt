# tests for src/image (libexif writes the EXIF test files; SQLite reads colmap's database
# in the cross-check against the colmap binary)
hddnet_add_test(image_test camera_models_test.cc bitmap_test.cc image_list_test.cc
  LIBS hddnet_image PkgConfig::EXIF SQLite::SQLite3)
