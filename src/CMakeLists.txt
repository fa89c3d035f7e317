# The core library, one static library per concern (src/<module>/ defines hddnet_<module>),
# in dependency order; hddnet_core bundles what the commands need.
foreach(module util image database nets features synth matching pairing geometry sfm
               localization visualization interop evaluation training controllers)
  add_subdirectory(${module})
endforeach()

# hddnet_core_no_torch is all of it but the networks: loading LibTorch costs 0.65 s at every
# start, so the commands that never run a network link this alone.
add_library(hddnet_core_no_torch INTERFACE)
target_link_libraries(hddnet_core_no_torch INTERFACE
  hddnet_util hddnet_image hddnet_database hddnet_feature_options hddnet_synth hddnet_matching
  hddnet_pairing hddnet_geometry hddnet_sfm hddnet_localization hddnet_visualization
  hddnet_interop hddnet_matching_controller)
add_library(hddnet_core INTERFACE)
target_link_libraries(hddnet_core INTERFACE
  hddnet_core_no_torch hddnet_nets hddnet_features hddnet_extraction_controller)

# --- The installed C++ package: find_package(hddnet) gives hddnet::hddnet --------------
# One shared library holding the extraction and database modules whole, so a consumer
# links one file and needs OpenCV's core and Eigen headers only (its API takes cv::Mat and
# returns Eigen matrices); LibTorch, SQLite and libexif stay private to it.
set(HDDNET_PACKAGE_MODULES hddnet_util hddnet_image hddnet_model_format hddnet_nets
                           hddnet_feature_options hddnet_features hddnet_database)
add_library(hddnet SHARED package/version.cc)
add_library(hddnet::hddnet ALIAS hddnet)
foreach(m ${HDDNET_PACKAGE_MODULES})
  # The modules' objects themselves (already compiled, position-independent); linking the
  # archives too brings their dependencies, and no member is pulled twice.
  target_sources(hddnet PRIVATE $<TARGET_OBJECTS:${m}>)
endforeach()
target_link_libraries(hddnet PRIVATE ${HDDNET_PACKAGE_MODULES})
target_link_libraries(hddnet PUBLIC opencv_core Eigen3::Eigen Threads::Threads)
target_include_directories(hddnet PUBLIC
  "$<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>"
  "$<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>"
  "$<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/hddnet>")
set_target_properties(hddnet PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
                                        EXPORT_NAME hddnet)
target_compile_options(hddnet PRIVATE ${HDDNET_WARNINGS})

install(TARGETS hddnet EXPORT hddnetTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
# The public headers: those that need no LibTorch (the networks' own headers stay inside).
foreach(module util image features database)
  install(DIRECTORY ${module}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/hddnet/${module}
          FILES_MATCHING PATTERN "*.h")
endforeach()
install(FILES package/version.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/hddnet/package)
install(FILES nets/model_config.h nets/model_format.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/hddnet/nets)
include(CMakePackageConfigHelpers)
set(HDDNET_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/hddnet)
install(EXPORT hddnetTargets NAMESPACE hddnet:: DESTINATION ${HDDNET_CMAKE_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/hddnetConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/hddnetConfig.cmake INSTALL_DESTINATION ${HDDNET_CMAKE_DIR}
  PATH_VARS CMAKE_INSTALL_DATADIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/hddnetConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/hddnetConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/hddnetConfigVersion.cmake
        DESTINATION ${HDDNET_CMAKE_DIR})
