#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz (clang, ASan + UBSan) in their own build
# folder and runs each for a bounded time, starting from generated seeds plus the
# committed regression inputs (tests/fuzz/regressions/<target>/). Fails if any target
# crashes, leaks, trips a sanitizer, hangs (>10 s per input) or exceeds the memory limit;
# the input is saved under <build>/fuzz-artifacts/ and its path printed.
#   scripts/fuzz.sh [--seconds N] [--runs R] [--seed S] [--build DIR] [--report FILE] [target...]
# Defaults: 20 s per target, libFuzzer seed 1, build-fuzz, all targets. --runs R stops each
# target after R inputs: with a fixed seed and a fresh corpus that run is nearly the same
# on every machine, unlike a time bound (the test command uses it; --seconds then only caps
# it). --seed 0 draws a new seed each run, for exploring. Needs clang and libclang-rt-14-dev
# (scripts/install_deps.sh). Longer runs: --seconds 3600; the corpus grows in
# <build>/fuzz-corpus/<target>/ and is reused by the next run.
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=20
RUNS=-1
SEED=1
BUILD=build-fuzz
REPORT=""
TARGETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) SECS="$2"; shift 2 ;;
    --runs) RUNS="$2"; shift 2 ;;
    --seed) SEED="$2"; shift 2 ;;
    --build) BUILD="$2"; shift 2 ;;
    --report) REPORT="$2"; shift 2 ;;
    -h|--help) awk 'NR > 1 && /^set -e/ { exit } NR > 1' "$0"; exit 0 ;;  # the header
    *) TARGETS+=("$1"); shift ;;
  esac
done
[ ${#TARGETS[@]} -gt 0 ] || TARGETS=(image_reader model_file image_list pair_list camera_params)
CXX_CLANG=$(command -v clang++ || command -v clang++-14 || true)
CC_CLANG=$(command -v clang || command -v clang-14 || true)
if [ -z "$CXX_CLANG" ] || [ -z "$CC_CLANG" ]; then
  echo "fuzz.sh: clang not found (install the Debian packages clang and libclang-rt-14-dev)" >&2
  exit 1
fi
FLAGS="-O1 -g -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined"
mkdir -p "$BUILD"
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=Release -DCMAKE_C_COMPILER="$CC_CLANG" \
  -DCMAKE_CXX_COMPILER="$CXX_CLANG" -DHDDNET_BUILD_TESTS=OFF -DHDDNET_BUILD_BENCH=OFF \
  -DHDDNET_BUILD_FUZZERS=ON -DCMAKE_CXX_FLAGS_RELEASE="$FLAGS" -DCMAKE_C_FLAGS_RELEASE="$FLAGS" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" > "$BUILD/configure.log" 2>&1 ||
  { cat "$BUILD/configure.log" >&2; exit 1; }
cmake --build "$BUILD" -j"$(nproc)" --target hddnet_fuzzers
SEEDS="$BUILD/fuzz-seeds"
ASAN_OPTIONS=detect_leaks=0 "$BUILD/tests/fuzz/make_fuzz_seeds" "$SEEDS" models/hddnet_default.hddnet
# Real files beside the encoder-made seeds: a plot the evaluation wrote (PNG).
cp eval/results/oxford-affine-2026-12-15-schemes/default/mma.png "$SEEDS/image_reader/real_plot.png" 2>/dev/null || true

export ASAN_OPTIONS="detect_leaks=1:allocator_may_return_null=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
mkdir -p "$BUILD/fuzz-artifacts"
status=0
table="| target | seconds | executions | corpus (inputs) | crashes |\n|---|---|---|---|---|\n"
for t in "${TARGETS[@]}"; do
  corpus="$BUILD/fuzz-corpus/$t"
  mkdir -p "$corpus"
  cp -n "$SEEDS/$t"/* "$corpus"/ 2>/dev/null || true
  [ -d "tests/fuzz/regressions/$t" ] && cp -n "tests/fuzz/regressions/$t"/* "$corpus"/ 2>/dev/null || true
  log="$BUILD/fuzz-$t.log"
  rc=0
  t0=$SECONDS
  # Images up to 256 KiB; the memory limit stands for "no unbounded memory".
  "$BUILD/tests/fuzz/fuzz_$t" -max_total_time="$SECS" -runs="$RUNS" -seed="$SEED" -timeout=10 -rss_limit_mb=3072 \
    -max_len=262144 -print_final_stats=1 -artifact_prefix="$BUILD/fuzz-artifacts/$t-" \
    "$corpus" > "$log" 2>&1 || rc=$?
  took=$((SECONDS - t0))
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  size=$(ls "$corpus" | wc -l)
  crashes=0
  if [ $rc -ne 0 ]; then
    crashes=1
    status=1
    echo "fuzz_$t FAILED (exit $rc); log $log, input:" >&2
    grep -E "^(==[0-9]+==|SUMMARY|.*Test unit written to)" "$log" | head -20 >&2
  fi
  echo "fuzz_$t: $execs executions in ${took} s, corpus $size, crashes $crashes"
  table+="| $t | $took | $execs | $size | $crashes |\n"
done
if [ -n "$REPORT" ]; then printf "%b" "$table" > "$REPORT"; fi
printf "%b" "$table"
exit $status
