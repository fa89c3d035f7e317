cmake_minimum_required(VERSION 3.18)
project(hddnet_colmap VERSION 0.1.0 LANGUAGES C CXX)

# Release by default: the networks are unusably slow without optimisation.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(HDDNET_BUILD_TESTS "Build the unit tests" ON)
option(HDDNET_BUILD_BENCH "Build the benchmarks" ON)
option(HDDNET_BUILD_FUZZERS "Build the libFuzzer targets (clang; see scripts/fuzz.sh)" OFF)

include(GNUInstallDirs)

# Every dependency is a Debian bookworm package; scripts/install_deps.sh installs them all.
macro(hddnet_require pkg debian_pkg)
  find_package(${pkg} ${ARGN} QUIET)
  if(NOT ${pkg}_FOUND)
    message(FATAL_ERROR "Missing dependency ${pkg}: install the Debian package '${debian_pkg}' "
                        "(or run scripts/install_deps.sh).")
  endif()
endmacro()

hddnet_require(Torch libtorch-dev)
hddnet_require(OpenCV libopencv-dev COMPONENTS core imgproc imgcodecs features2d calib3d)
hddnet_require(Eigen3 libeigen3-dev NO_MODULE)
hddnet_require(SQLite3 libsqlite3-dev)
hddnet_require(Boost libboost-program-options-dev COMPONENTS program_options)
hddnet_require(Ceres libceres-dev)
hddnet_require(HDF5 libhdf5-dev COMPONENTS C)
# LibTorch's at::parallel_for is an inline OpenMP loop in its headers: code that calls it
# must be compiled with OpenMP, or it runs on one thread (GCC's libgomp, as LibTorch's).
hddnet_require(OpenMP "gcc (libgomp)")
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(EXIF QUIET IMPORTED_TARGET libexif)
endif()
if(NOT EXIF_FOUND)
  message(FATAL_ERROR "Missing dependency libexif: install the Debian package 'libexif-dev' "
                      "(or run scripts/install_deps.sh).")
endif()
find_program(COLMAP_EXECUTABLE colmap)
if(NOT COLMAP_EXECUTABLE)
  message(WARNING "The 'colmap' executable (Debian package 'colmap') was not found: "
                  "tests that run COLMAP will fail.")
endif()

# Torch's CMake config adds flags of its own; keep our warnings on our targets only.
set(HDDNET_WARNINGS -Wall -Wextra -Wno-unused-parameter)

# Where models are looked for by default: the build tree first, then the install tree.
set(HDDNET_BUILD_MODEL_DIR "${CMAKE_SOURCE_DIR}/models")
set(HDDNET_INSTALL_MODEL_DIR "${CMAKE_INSTALL_FULL_DATADIR}/hddnet_colmap/models")

add_subdirectory(src)
add_subdirectory(colmap_plugin)
add_subdirectory(eval)
if(EXISTS ${CMAKE_SOURCE_DIR}/train/CMakeLists.txt)
  add_subdirectory(train)
endif()
add_subdirectory(pipelines)

if(HDDNET_BUILD_TESTS)
  hddnet_require(GTest libgtest-dev)
  enable_testing()
  add_subdirectory(tests)
endif()
if(HDDNET_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(HDDNET_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()

# The shipped model and its card; training runs (checkpoints, logs) stay in the source tree.
file(GLOB HDDNET_SHIPPED_MODELS ${CMAKE_SOURCE_DIR}/models/*.hddnet)
install(FILES ${HDDNET_SHIPPED_MODELS} models/README.md
        DESTINATION ${CMAKE_INSTALL_DATADIR}/hddnet_colmap/models)
