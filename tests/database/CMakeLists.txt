hddnet_add_test(database_test database_schema_test.cc database_images_test.cc
  database_features_test.cc database_matches_test.cc
  LIBS hddnet_database SQLite::SQLite3)
hddnet_add_test(database_colmap_test database_colmap_test.cc
  LIBS hddnet_database SQLite::SQLite3)
hddnet_add_test(database_merge_test merge_test.cc
  LIBS hddnet_database)
