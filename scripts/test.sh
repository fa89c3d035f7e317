#!/usr/bin/env bash
# Builds (Release) and runs the whole test suite, then the fuzzers for 30 s each
# ($HDDNET_FUZZ_SECONDS). Needs the dependencies of scripts/install_deps.sh.
# Usage: scripts/test.sh [build-dir]
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR="${1:-build}"
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release -DHDDNET_TEST_MODULES=""
cmake --build "$BUILD_DIR" -j"$(nproc)"
ctest --test-dir "$BUILD_DIR" --output-on-failure -j2 --timeout 900
# The libFuzzer targets, briefly (their own clang build; longer runs: scripts/fuzz.sh --seconds N).
bash scripts/fuzz.sh --seconds "${HDDNET_FUZZ_SECONDS:-30}" --build "$BUILD_DIR-fuzz"
