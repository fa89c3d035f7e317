#!/usr/bin/env bash
# Installs every build and run-time dependency from Debian bookworm packages.
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends \
  build-essential cmake pkg-config \
  colmap \
  libtorch-dev \
  libopencv-dev \
  libeigen3-dev \
  libceres-dev \
  libsqlite3-dev sqlite3 \
  libboost-program-options-dev \
  libexif-dev \
  libhdf5-dev \
  libgtest-dev \
  gnuplot-nox bc time python3 \
  clang libclang-rt-14-dev \
  slurm-wlm munge \
  > /dev/null
echo "dependencies installed"
