# hddnet_training: to be filled
