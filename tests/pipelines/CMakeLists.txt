# The pipeline drivers end to end (pipelines/*.sh) on small synthetic scenes with the
# shipped model, SIFT beside it: every stage runs, and the reports say what happened.
add_test(NAME Pipelines.EthBenchmarkAndLocalisationRunEndToEnd
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/pipelines_test.sh ${CMAKE_BINARY_DIR}
                 ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test_tmp/pipelines "${COLMAP_EXECUTABLE}")
set_tests_properties(Pipelines.EthBenchmarkAndLocalisationRunEndToEnd PROPERTIES
                     TIMEOUT ${HDDNET_TEST_TIMEOUT} SKIP_RETURN_CODE 77)

# The benchmark scripts run to the end on a tiny scene (not a timing test).
add_test(NAME Pipelines.BenchScriptsRunEndToEnd
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/bench_scripts_test.sh ${CMAKE_BINARY_DIR}
                 ${PROJECT_SOURCE_DIR})
set_tests_properties(Pipelines.BenchScriptsRunEndToEnd PROPERTIES
                     TIMEOUT ${HDDNET_TEST_TIMEOUT} SKIP_RETURN_CODE 77)

# The Middlebury scene with its upside-down views' cameras turned (the ground truth for
# --intrinsics ground_truth on templeRing): projections turned, the rest unchanged.
find_program(PYTHON3_EXECUTABLE python3 REQUIRED)
add_test(NAME Pipelines.MiddleburyTurnedSceneTurnsTheUpsideDownCameras
         COMMAND ${PYTHON3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/middlebury_turned_scene_test.py
                 ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/test_tmp/middlebury_turned_scene)
set_tests_properties(Pipelines.MiddleburyTurnedSceneTurnsTheUpsideDownCameras PROPERTIES
                     TIMEOUT ${HDDNET_TEST_TIMEOUT})
