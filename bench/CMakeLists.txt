# Benchmarks are scripts over the installed commands (bench/*.sh); nothing to build here.
