#!/usr/bin/env bash
# The benchmark scripts (bench/*.sh) on a tiny generated scene: they run to the end and
# print their tables with a number in every timed cell (their timings are not checked).
# Usage: bench_scripts_test.sh BUILD SOURCE
set -euo pipefail
BUILD="$(cd "$1" && pwd)"; SRC="$2"
command -v colmap > /dev/null || { echo "no colmap: skipped"; exit 77; }
cd "$SRC"
fail() { echo "FAIL: $*"; exit 1; }
out=$(SIZE=320x240 FEATURES=256 bash bench/matching_colmap_bench.sh "$BUILD" 3) || fail "matching_colmap_bench.sh: $out"
echo "$out"
[[ $(echo "$out" | grep -cE '^\| (COLMAP SIFT|HDD-Net).* \| [0-9.]+ \| [0-9.]+ \| [0-9]+ \| 3 \| [0-9.]+ \|$') == 3 ]] \
  || fail "matching_colmap_bench.sh: not three complete rows with 3 verified pairs each"
out=$(SIZES=320x240 PRESETS=fast ISAS="native avx2" FEATURES=256 bash bench/extraction_bench.sh "$BUILD" 1 "" 1) \
  || fail "extraction_bench.sh: $out"
echo "$out"
[[ $(echo "$out" | grep -cE '^\| 320x240 \| 1 \| hddnet, preset fast \| (native|avx2) \| [0-9.]+ \| [0-9]+ \| [0-9.]+ \|$') == 2 ]] \
  || fail "extraction_bench.sh: not a row per ISA"
echo "bench scripts: ok"
