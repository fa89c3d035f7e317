# libFuzzer targets (issue 14). Clang only: scripts/fuzz.sh configures a separate build
# with clang, -fsanitize=fuzzer-no-link,address,undefined on every library these link,
# builds them and runs each for a bounded time.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "HDDNET_BUILD_FUZZERS needs clang (CMAKE_CXX_COMPILER=clang++); "
                      "scripts/fuzz.sh sets it up")
endif()
set(HDDNET_FUZZ_TARGETS image_reader model_file image_list pair_list camera_params)
set(fuzz_libs_image_reader hddnet_image)
set(fuzz_libs_model_file hddnet_model_format)
set(fuzz_libs_image_list hddnet_image)
set(fuzz_libs_pair_list hddnet_pairing hddnet_database)
set(fuzz_libs_camera_params hddnet_image)
add_custom_target(hddnet_fuzzers)
foreach(target ${HDDNET_FUZZ_TARGETS})
  add_executable(fuzz_${target} fuzz_${target}.cc)
  target_link_libraries(fuzz_${target} PRIVATE ${fuzz_libs_${target}} hddnet_util)
  target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  add_dependencies(hddnet_fuzzers fuzz_${target})
endforeach()
add_executable(make_fuzz_seeds make_fuzz_seeds.cc)
target_link_libraries(make_fuzz_seeds PRIVATE hddnet_model_format hddnet_util opencv_imgcodecs)
add_dependencies(hddnet_fuzzers make_fuzz_seeds)
