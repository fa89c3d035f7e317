# The core library, one static library per concern (src/<module>/ defines hddnet_<module>),
# in dependency order; hddnet_core bundles what the commands need.
foreach(module util image database nets features synth matching pairing geometry sfm
               localization visualization interop evaluation training controllers)
  add_subdirectory(${module})
endforeach()

add_library(hddnet_core INTERFACE)
target_link_libraries(hddnet_core INTERFACE
  hddnet_util hddnet_image hddnet_database hddnet_nets hddnet_features hddnet_synth
  hddnet_matching hddnet_pairing hddnet_geometry hddnet_sfm hddnet_localization hddnet_visualization hddnet_interop hddnet_controllers)
