# hddnet_train: the thin training executable over hddnet_training.
add_executable(hddnet_train hddnet_train.cc)
target_link_libraries(hddnet_train PRIVATE hddnet_training)
target_compile_options(hddnet_train PRIVATE ${HDDNET_WARNINGS})
install(TARGETS hddnet_train RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
