# hddnet_image: to be filled
