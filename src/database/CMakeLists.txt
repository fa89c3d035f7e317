add_library(hddnet_database STATIC
  database_schema.cc
  database_images.cc
  database_features.cc
  database_matches.cc
  statement.cc
  write_lock.cc
  merge.cc)
target_compile_options(hddnet_database PRIVATE ${HDDNET_WARNINGS})
target_link_libraries(hddnet_database PUBLIC hddnet_image hddnet_util Eigen3::Eigen PRIVATE SQLite::SQLite3)
