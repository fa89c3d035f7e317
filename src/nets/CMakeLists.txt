# hddnet_nets: to be filled
