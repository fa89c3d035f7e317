# hddnet_eval: thin CLI over hddnet_evaluation (see eval/README.md).
add_executable(hddnet_eval hddnet_eval.cc)
target_link_libraries(hddnet_eval PRIVATE hddnet_evaluation hddnet_option_manager Boost::program_options)
target_compile_options(hddnet_eval PRIVATE ${HDDNET_WARNINGS})
install(TARGETS hddnet_eval RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
