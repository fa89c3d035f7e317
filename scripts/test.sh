#!/usr/bin/env bash
# Builds (Release) and runs the whole test suite, then each fuzzer for 60000 inputs
# ($HDDNET_FUZZ_RUNS) from seed 1: nearly the same inputs on every machine, 7-79 s a target here. Needs the dependencies of scripts/install_deps.sh.
# Usage: scripts/test.sh [build-dir]
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR="${1:-build}"
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release -DHDDNET_TEST_MODULES=""
cmake --build "$BUILD_DIR" -j"$(nproc)"
ctest --test-dir "$BUILD_DIR" --output-on-failure -j2 --timeout 900
# The libFuzzer targets, briefly, in their own clang build. A fresh corpus keeps the run
# reproducible; exploring (longer, new seeds): scripts/fuzz.sh --seconds N --seed 0.
rm -rf "$BUILD_DIR-fuzz/fuzz-corpus"
bash scripts/fuzz.sh --runs "${HDDNET_FUZZ_RUNS:-60000}" --seconds 900 --build "$BUILD_DIR-fuzz"
