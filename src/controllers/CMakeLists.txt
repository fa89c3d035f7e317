# hddnet_controllers: to be filled
