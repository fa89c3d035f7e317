#!/usr/bin/env bash
# Builds the whole project and its tests with AddressSanitizer + UndefinedBehaviorSanitizer
# (GCC) and runs the test suite; any sanitizer report fails the test that caused it.
# Needs the dependencies of scripts/install_deps.sh. CI-callable:
#   scripts/sanitize.sh [build-dir] [ctest args...]     (default build-asan)
# e.g. scripts/sanitize.sh build-asan -R Database   for one group of tests.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR="${1:-build-asan}"
shift || true
# -O1 keeps the networks usable under ASan; -fno-sanitize-recover turns every UBSan
# finding into a failure instead of a line in a log.
FLAGS="-O1 -g1 -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=all"
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release -DHDDNET_BUILD_BENCH=OFF \
  -DHDDNET_TEST_MODULES="" -DHDDNET_TEST_TIMEOUT=3600 -DCMAKE_CXX_FLAGS_RELEASE="$FLAGS -DNDEBUG" \
  -DCMAKE_C_FLAGS_RELEASE="$FLAGS -DNDEBUG" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined"
cmake --build "$BUILD_DIR" -j"$(nproc)"
# Leaks are checked too; the suppressions name third-party start-up allocations only.
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=0:suppressions=$PWD/scripts/sanitizer/asan.supp"
export LSAN_OPTIONS="suppressions=$PWD/scripts/sanitizer/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$PWD/scripts/sanitizer/ubsan.supp"
ctest --test-dir "$BUILD_DIR" --output-on-failure -j2 --timeout 3600 "$@"
