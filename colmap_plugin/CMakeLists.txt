# hddnet_colmap: the COLMAP-style command layer. Each command is one Run<Command>(argc, argv)
# that declares its options, parses them and calls the library; no algorithm lives here.
#
# Two executables from main.cc (see there): hddnet_colmap, without LibTorch, and its helper
# hddnet_colmap_nets holding the commands that run the networks, which hddnet_colmap
# executes for them. Installed, the helper lives in libexec/hddnet_colmap/.
set(HDDNET_NETS_COMMAND_SOURCES feature_extractor_command.cc model_commands.cc)
set(HDDNET_COMMAND_SOURCES)
# Commands contributed by other modules are compiled in when present.
foreach(cmd generate_scene_command matcher_commands sfm_commands localization_commands
            draw_commands interop_commands database_commands)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${cmd}.cc)
    list(APPEND HDDNET_COMMAND_SOURCES ${cmd}.cc)
    string(TOUPPER ${cmd} CMD_UPPER)
    list(APPEND HDDNET_COMMAND_DEFS HDDNET_HAVE_${CMD_UPPER}=1)
  endif()
endforeach()
set(HDDNET_NETS_HELPER_DIR ${CMAKE_INSTALL_LIBEXECDIR}/hddnet_colmap)
file(RELATIVE_PATH HDDNET_NETS_HELPER_FROM_BINDIR ${CMAKE_INSTALL_FULL_BINDIR}
     ${CMAKE_INSTALL_FULL_LIBEXECDIR}/hddnet_colmap)

add_library(hddnet_option_manager STATIC option_manager.cc)
target_link_libraries(hddnet_option_manager PUBLIC hddnet_feature_options hddnet_pairing
                                                   Boost::program_options)
target_include_directories(hddnet_option_manager PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_options(hddnet_option_manager PRIVATE ${HDDNET_WARNINGS})

add_executable(hddnet_colmap main.cc ${HDDNET_COMMAND_SOURCES})
target_compile_definitions(hddnet_colmap PRIVATE ${HDDNET_COMMAND_DEFS}
  HDDNET_NETS_HELPER_FROM_BINDIR="${HDDNET_NETS_HELPER_FROM_BINDIR}")
target_link_libraries(hddnet_colmap PRIVATE hddnet_core_no_torch hddnet_option_manager)

add_executable(hddnet_colmap_nets main.cc ${HDDNET_NETS_COMMAND_SOURCES})
target_compile_definitions(hddnet_colmap_nets PRIVATE ${HDDNET_COMMAND_DEFS} HDDNET_NETS_HELPER=1)
target_link_libraries(hddnet_colmap_nets PRIVATE hddnet_core hddnet_option_manager)
# Building hddnet_colmap builds what it runs.
add_dependencies(hddnet_colmap hddnet_colmap_nets)

foreach(exe hddnet_colmap hddnet_colmap_nets)
  target_compile_options(${exe} PRIVATE ${HDDNET_WARNINGS})
  target_include_directories(${exe} PRIVATE ${PROJECT_SOURCE_DIR})
endforeach()
install(TARGETS hddnet_colmap RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS hddnet_colmap_nets RUNTIME DESTINATION ${HDDNET_NETS_HELPER_DIR})
