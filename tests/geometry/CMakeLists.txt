hddnet_add_test(geometry_test
  alignment_test.cc
  verification_test.cc
  LIBS hddnet_geometry hddnet_database)
