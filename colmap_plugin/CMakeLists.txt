# hddnet_colmap: the COLMAP-style command layer. Each command is one Run<Command>(argc, argv)
# that declares its options, parses them and calls the library; no algorithm lives here.
set(HDDNET_COMMAND_SOURCES main.cc option_manager.cc feature_extractor_command.cc model_commands.cc)
# Commands contributed by other modules are compiled in when present.
foreach(cmd generate_scene_command matcher_commands sfm_commands localization_commands
            draw_commands interop_commands database_commands)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${cmd}.cc)
    list(APPEND HDDNET_COMMAND_SOURCES ${cmd}.cc)
    string(TOUPPER ${cmd} CMD_UPPER)
    list(APPEND HDDNET_COMMAND_DEFS HDDNET_HAVE_${CMD_UPPER}=1)
  endif()
endforeach()
add_executable(hddnet_colmap ${HDDNET_COMMAND_SOURCES})
target_compile_definitions(hddnet_colmap PRIVATE ${HDDNET_COMMAND_DEFS})
target_link_libraries(hddnet_colmap PRIVATE hddnet_core Boost::program_options)
target_compile_options(hddnet_colmap PRIVATE ${HDDNET_WARNINGS})
target_include_directories(hddnet_colmap PRIVATE ${PROJECT_SOURCE_DIR})
install(TARGETS hddnet_colmap RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
