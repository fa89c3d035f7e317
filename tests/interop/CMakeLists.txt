hddnet_add_test(interop_test eth_format_test.cc hloc_format_test.cc
  LIBS hddnet_interop hddnet_database hddnet_util ${HDF5_C_LIBRARIES})
target_include_directories(interop_test SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
