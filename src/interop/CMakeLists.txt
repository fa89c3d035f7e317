# hddnet_interop: other tools' file formats (the ETH local-feature benchmark's .bin files).
add_library(hddnet_interop STATIC eth_format.cc)
target_link_libraries(hddnet_interop PUBLIC hddnet_database hddnet_util)
target_compile_options(hddnet_interop PRIVATE ${HDDNET_WARNINGS})
