#!/usr/bin/env bash
# Extraction speed and peak memory of hddnet_colmap feature_extractor's presets against
# COLMAP's own CPU SIFT feature_extractor on the same images, in the same run, alternating.
# Usage: bench/extraction_bench.sh [build-dir] [images] [model-file] [rounds] [image-folder]
#   images:       images per run (default 4); generated scenes unless image-folder is given
#   model-file:   default: the shipped model, or an untrained one (same speed) without it
#   image-folder: real images to use instead (the first `images` files, as they are)
# Environment: THREADS (2), SIZES ("1600x1200"), PRESETS ("default fast release"; an entry
# may change options of its preset: "fast,max_image_size=896,strip_pixels=262144"),
# FEATURES (2048), ISAS ("native avx2": each HDD-Net preset once per instruction-set cap,
# HDDNET_MAX_ISA, which also caps LibTorch and oneDNN: on this machine, an AVX2 machine's
# code path; "native" = no cap). Whole process under /usr/bin/time: start-up, reading and
# database writes included. Writes a Markdown table to stdout; every round is one row per
# method.
set -euo pipefail
BUILD="${1:-build}"
N="${2:-4}"
MODEL="${3:-}"
ROUNDS="${4:-2}"
FOLDER="${5:-}"
HC="$BUILD/colmap_plugin/hddnet_colmap"
THREADS="${THREADS:-2}"
SIZES="${SIZES:-1600x1200}"
PRESETS="${PRESETS:-default fast release}"
FEATURES="${FEATURES:-2048}"
ISAS="${ISAS:-native avx2}"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
# shellcheck source=bench/common.sh
source "$(dirname "$0")/common.sh"
bench_model_args

echo "| image size | round | method | ISA cap | s / image | peak RSS (MB) | time vs COLMAP SIFT |"
echo "|---|---|---|---|---|---|---|"
for SIZE in $SIZES; do
  W="${SIZE%x*}"; H="${SIZE#*x}"
  IMAGES="$WORK/$SIZE/images"
  bench_images "$IMAGES" "$N" "$FOLDER" "$W" "$H"
  [ -z "$FOLDER" ] || SIZE="$(basename "$FOLDER")"
  for ROUND in $(seq 1 "$ROUNDS"); do
    rm -f "$WORK"/*.db
    read -r SIFT_S SIFT_KB < <(TIME colmap feature_extractor --database_path "$WORK/sift.db" \
        --image_path "$IMAGES" --SiftExtraction.use_gpu 0 \
        --SiftExtraction.num_threads "$THREADS" --SiftExtraction.max_num_features "$FEATURES")
    printf "| %s | %d | COLMAP SIFT (CPU) | - | %.2f | %d | 1.00 |\n" "$SIZE" "$ROUND" \
        "$(echo "$SIFT_S / $N" | bc -l)" $((SIFT_KB / 1024))
    for ISA in $ISAS; do
    for SPEC in $PRESETS; do
      # SPEC: a preset, then options of it to change: "fast,max_image_size=896".
      IFS=, read -r -a PARTS <<< "$SPEC"
      PRESET="${PARTS[0]}"; EXTRA=()
      for KV in "${PARTS[@]:1}"; do EXTRA+=(--HDDNetExtraction."${KV%%=*}" "${KV#*=}"); done
      CAP=(); [ "$ISA" = native ] || CAP=(env HDDNET_MAX_ISA="$ISA")
      read -r S KB < <(TIME "${CAP[@]}" "$HC" feature_extractor --database_path "$WORK/hddnet_${ISA}_$SPEC.db" \
          --image_path "$IMAGES" "${MODEL_ARGS[@]}" --HDDNetExtraction.preset "$PRESET" \
          --HDDNetExtraction.num_threads "$THREADS" --HDDNetExtraction.max_num_features "$FEATURES" \
          "${EXTRA[@]}")
      printf "| %s | %d | hddnet, preset %s | %s | %.2f | %d | %.2f |\n" "$SIZE" "$ROUND" "$SPEC" \
          "$ISA" "$(echo "$S / $N" | bc -l)" $((KB / 1024)) "$(echo "$S / $SIFT_S" | bc -l)"
    done
    done
  done
done
echo
echo "$N images per run, $THREADS threads, $FEATURES keypoints (COLMAP: --SiftExtraction.max_num_features $FEATURES); whole process (start-up, reading, database writes); $(nproc) cores, $(date -u '+%Y-%m-%d %H:%M') UTC."
echo "Per stage and per operator, warm: build/bench/hddnet_extraction_profile --image FILE [--HDDNetExtraction.preset P]."
