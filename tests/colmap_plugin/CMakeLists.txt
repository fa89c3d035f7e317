# Runs the hddnet_colmap executable itself: options, help, exit codes.
hddnet_add_test(colmap_plugin_test
  feature_extractor_command_test.cc
  LIBS hddnet_nets hddnet_synth hddnet_database hddnet_util)
target_include_directories(colmap_plugin_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
add_dependencies(colmap_plugin_test hddnet_colmap)

# The matcher and sfm commands (colmap_plugin/matcher_commands.cc, sfm_commands.cc).
hddnet_add_test(colmap_plugin_matcher_test
  matcher_commands_test.cc
  LIBS hddnet_database hddnet_util SQLite::SQLite3)
add_dependencies(colmap_plugin_matcher_test hddnet_colmap)
target_include_directories(colmap_plugin_matcher_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)

# The localisation commands (colmap_plugin/localization_commands.cc), end to end.
hddnet_add_test(colmap_plugin_localization_test
  localization_commands_test.cc
  LIBS hddnet_localization hddnet_util)
add_dependencies(colmap_plugin_localization_test hddnet_colmap)
target_include_directories(colmap_plugin_localization_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)

# The fault campaign: kill -9, concurrent runs, file-size limits, read-only paths, broken
# models (issue 14).
hddnet_add_test(colmap_plugin_faults_test
  faults_test.cc
  LIBS hddnet_database hddnet_util SQLite::SQLite3)
add_dependencies(colmap_plugin_faults_test hddnet_colmap)

# The generated command reference (docs/commands.md) matches the executable's help.
add_test(NAME Docs.CommandsReferenceMatchesTheHelp
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/commands_doc_test.sh ${CMAKE_BINARY_DIR}
                 ${PROJECT_SOURCE_DIR})
