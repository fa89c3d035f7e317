# colmap_plugin
