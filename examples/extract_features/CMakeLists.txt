# A project outside this tree that uses the installed package:
#   cmake -S examples/extract_features -B build-example -DCMAKE_PREFIX_PATH=<install prefix>
cmake_minimum_required(VERSION 3.18)
project(hddnet_example LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(hddnet 0.1 REQUIRED)
add_executable(extract_features main.cc)
target_link_libraries(extract_features PRIVATE hddnet::hddnet)
target_compile_definitions(extract_features PRIVATE HDDNET_DEFAULT_MODEL="${hddnet_DEFAULT_MODEL}")
