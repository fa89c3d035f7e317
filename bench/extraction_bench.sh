#!/usr/bin/env bash
# Extraction speed and peak memory of hddnet_colmap feature_extractor against COLMAP's
# own CPU SIFT feature_extractor on the same images, in the same run.
# Usage: bench/extraction_bench.sh [build-dir] [images-per-size] [model-file]
# Without a model file it uses the default model, or an untrained one (same speed).
# Writes a Markdown table to stdout.
set -euo pipefail
BUILD="${1:-build}"
N="${2:-4}"
MODEL="${3:-}"
HC="$BUILD/colmap_plugin/hddnet_colmap"
THREADS="${THREADS:-2}"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
if [ -z "$MODEL" ]; then
  MODEL="$WORK/untrained.hddnet"
  "$HC" model_init --output_path "$MODEL" > /dev/null
fi
TIME() { /usr/bin/time -f "%e %M" -o "$WORK/time" "$@" > "$WORK/log" 2>&1 || { cat "$WORK/log"; exit 1; }; cat "$WORK/time"; }

echo "| image size | method | s / image | peak RSS (MB) | time vs COLMAP SIFT |"
echo "|---|---|---|---|---|"
for SIZE in 640x480 1600x1200; do
  W="${SIZE%x*}"; H="${SIZE#*x}"
  "$HC" generate_scene --output_path "$WORK/$SIZE" --num_images "$N" --width "$W" --height "$H" > /dev/null
  read -r SIFT_S SIFT_KB < <(TIME colmap feature_extractor --database_path "$WORK/$SIZE/sift.db" \
      --image_path "$WORK/$SIZE/images" --SiftExtraction.use_gpu 0 \
      --SiftExtraction.num_threads "$THREADS")
  SIFT_PER=$(echo "$SIFT_S / $N" | bc -l)
  printf "| %s | colmap SIFT (CPU, %s threads) | %.3f | %d | 1.00 |\n" "$SIZE" "$THREADS" "$SIFT_PER" $((SIFT_KB / 1024))
  for MODE in multi single; do
    EXTRA=()
    [ "$MODE" = single ] && EXTRA=(--HDDNetExtraction.single_scale 1)
    read -r S KB < <(TIME "$HC" feature_extractor --database_path "$WORK/$SIZE/hddnet_$MODE.db" \
        --image_path "$WORK/$SIZE/images" --HDDNetExtraction.model_path "$MODEL" \
        --HDDNetExtraction.allow_untrained_model 1 --HDDNetExtraction.num_threads "$THREADS" \
        "${EXTRA[@]}")
    PER=$(echo "$S / $N" | bc -l)
    printf "| %s | hddnet %s-scale | %.3f | %d | %.2f |\n" "$SIZE" "$MODE" "$PER" $((KB / 1024)) "$(echo "$S / $SIFT_S" | bc -l)"
  done
done
echo
echo "$N images per size (synthetic scenes from 'hddnet_colmap generate_scene'), $THREADS threads, times include start-up, image reading and database writes; $(nproc) cores, $(date -u +%Y-%m-%d)."
