# The installed package, used from outside (examples/extract_features).
add_test(NAME Package.InstalledTreeBuildsAndRunsTheExample
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/package_test.sh ${CMAKE_BINARY_DIR}
                 ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test_tmp/package $<TARGET_FILE:hddnet_colmap>)
set_tests_properties(Package.InstalledTreeBuildsAndRunsTheExample PROPERTIES TIMEOUT ${HDDNET_TEST_TIMEOUT})
