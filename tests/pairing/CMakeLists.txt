hddnet_add_test(pairing_test pairing_test.cc LIBS hddnet_pairing)
