hddnet_add_test(util_test misc_test.cc cpu_isa_test.cc hash_test.cc shard_test.cc LIBS hddnet_util)
