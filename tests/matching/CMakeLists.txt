hddnet_add_test(matching_test matcher_test.cc LIBS hddnet_matching)
