add_library(hddnet_util STATIC
  allocator.cc
  cpu_isa.cc
  hash.cc
  misc.cc
  shard.cc
  timer.cc)
target_include_directories(hddnet_util PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(hddnet_util PRIVATE ${HDDNET_WARNINGS})
target_compile_definitions(hddnet_util PUBLIC
  HDDNET_BUILD_MODEL_DIR="${HDDNET_BUILD_MODEL_DIR}"
  HDDNET_INSTALL_MODEL_DIR="${HDDNET_INSTALL_MODEL_DIR}"
  HDDNET_VERSION="${PROJECT_VERSION}")
find_package(Threads REQUIRED)
target_link_libraries(hddnet_util PUBLIC Threads::Threads)
