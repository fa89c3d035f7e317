#!/usr/bin/env bash
# Training step cost of hddnet_train on this CPU: batch 8 pairs at 192x192, the two
# schedules the shipped model uses (stage 1: detector only, M-SIP; stage 2/3: joint
# detector + release descriptor, L_M-SIP + 0.4 L_MS-Trip and HardNet), on 1 and 2 threads.
# Data: a generated scene (no dataset needed); a step's cost does not depend on content.
# Usage: bench/training_bench.sh [build-dir] [steps]   -> Markdown table on stdout.
set -euo pipefail
BUILD="${1:-build}"
STEPS="${2:-12}"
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

echo "| schedule | config | threads | median s / step | steps / h | images / s |"
echo "|---|---|---|---|---|---|"
for CFG in detector_release hddnet_release; do
  for T in 1 2; do
    OUTD="$WORK/run_${CFG}_$T"
    "$TRAIN" --config "$ROOT/train/configs/$CFG.toml" --data_dir "$WORK/scene/images" \
        --output_dir "$OUTD" --train.max_steps="$STEPS" --train.log_every=1 \
        --train.checkpoint_every=0 --validation.every=0 --train.num_threads="$T" \
        --train.max_seconds=0 > "$WORK/log" 2>&1 || { cat "$WORK/log"; exit 1; }
    S=$(median_step "$OUTD/log.csv")
    SCHED=$([ "$CFG" = detector_release ] && echo "detector (M-SIP)" || echo "joint (M-SIP + MS-Trip, HardNet)")
    awk -v s="$S" -v sc="$SCHED" -v c="$CFG" -v t="$T" \
        'BEGIN { printf "| %s | %s.toml | %s | %.2f | %.0f | %.1f |\n", sc, c, t, s, 3600 / s, 16 / s }'
  done
done
