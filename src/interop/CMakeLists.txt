# hddnet_interop: other tools' file formats: the ETH local-feature benchmark's .bin files
# and hloc's HDF5 feature and match files.
add_library(hddnet_interop STATIC eth_format.cc hloc_format.cc)
target_link_libraries(hddnet_interop PUBLIC hddnet_database hddnet_image hddnet_util
  PRIVATE ${HDF5_C_LIBRARIES})
target_include_directories(hddnet_interop SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
target_compile_definitions(hddnet_interop PRIVATE ${HDF5_DEFINITIONS})
target_compile_options(hddnet_interop PRIVATE ${HDDNET_WARNINGS})
