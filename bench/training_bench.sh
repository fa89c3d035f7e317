#!/usr/bin/env bash
# Training step cost of hddnet_train on this CPU: batch 8 pairs at 192x192, the two
# schedules the shipped model uses (stage 1: detector only, M-SIP; stages 2/3: joint
# detector + release descriptor, L_M-SIP + 0.4 L_MS-Trip and HardNet), in float and in
# bf16 autocast (train.precision), on 1 and 2 threads; then where the time of a 2-thread
# joint step goes in each precision (train.profile_steps, LibTorch's profiler).
# Data: a generated scene (no dataset needed); a step's cost does not depend on content.
# Run it on a quiet machine (pause any training: kill -INT, then --resume 1).
# Usage: bench/training_bench.sh [build-dir] [steps] [profile-dir]  -> Markdown on stdout.
set -euo pipefail
BUILD="${1:-build}"
STEPS="${2:-12}"
PROFILE_DIR="${3:-}"
TRAIN="$BUILD/train/hddnet_train"
HC="$BUILD/colmap_plugin/hddnet_colmap"
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
"$HC" generate_scene --output_path "$WORK/scene" --num_images 12 --width 640 --height 480 > /dev/null

# Median of step_s over the logged steps after the first two (warm-up).
median_step() {
  awk -F, 'NR == 1 { for (i = 1; i <= NF; ++i) if ($i == "step_s") c = i; next } NR > 3 { print $c }' "$1" |
    sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'
}

run() {  # config threads precision out [extra args]
  local cfg=$1 t=$2 p=$3 out=$4
  shift 4
  "$TRAIN" --config "$ROOT/train/configs/$cfg.toml" --data_dir "$WORK/scene/images" \
      --output_dir "$out" --train.max_steps="$STEPS" --train.log_every=1 \
      --train.checkpoint_every=0 --validation.every=0 --validation.at_start=0 \
      --train.num_threads="$t" --train.precision="$p" --train.max_seconds=0 "$@" \
      > "$WORK/log" 2>&1 || { cat "$WORK/log"; exit 1; }
}

echo "| schedule | config | precision | threads | median s / step | steps / h | images / s | peak RSS |"
echo "|---|---|---|---|---|---|---|---|"
for CFG in detector_release hddnet_release; do
  for P in fp32 bf16; do
    for T in 1 2; do
      OUTD="$WORK/run_${CFG}_${P}_$T"
      run "$CFG" "$T" "$P" "$OUTD"
      S=$(median_step "$OUTD/log.csv")
      RSS=$(grep -o 'peak memory [0-9]* MiB' "$WORK/log" | awk '{ print $3 " MiB" }')
      SCHED=$([ "$CFG" = detector_release ] && echo "detector (M-SIP)" || echo "joint (M-SIP + MS-Trip, HardNet)")
      awk -v s="$S" -v sc="$SCHED" -v c="$CFG" -v t="$T" -v p="$P" -v r="$RSS" \
          'BEGIN { printf "| %s | %s.toml | %s | %s | %.2f | %.0f | %.1f | %s |\n", sc, c, p, t, s, 3600 / s, 16 / s, r }'
    done
  done
done
if [ -n "$PROFILE_DIR" ]; then
  mkdir -p "$PROFILE_DIR"
  for P in fp32 bf16; do
    run hddnet_release 2 "$P" "$WORK/profile_$P" --train.max_steps=6 --train.profile_steps=4
    cp "$WORK/profile_$P/profile.md" "$PROFILE_DIR/profile-joint-$P.md"
  done
  echo
  echo "Profiles of the 2-thread joint step: $PROFILE_DIR/profile-joint-{fp32,bf16}.md"
fi
