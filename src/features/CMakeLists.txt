# hddnet_features: to be filled
