# hddnet_database: to be filled
