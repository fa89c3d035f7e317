# hddnet_synth: to be filled
