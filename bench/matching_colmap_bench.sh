#!/usr/bin/env bash
# Exhaustive matching against COLMAP's: hddnet_colmap exhaustive_matcher (HDD-Net's matcher,
# then COLMAP's geometric verifier) against COLMAP's CPU SIFT exhaustive_matcher (matching
# and verification in one pass), on the same images, in the same run. SIFT is timed cut to
# the same keypoint count (hddnet_colmap feature_cutter) and as COLMAP returns it (up to
# ~1.6x). Extraction is not timed (bench/extraction_bench.sh times it).
# Usage: bench/matching_colmap_bench.sh [build-dir] [images (100)] [image-folder]
# Environment: THREADS (2), FEATURES (2048), SIZE (1600x1200, generated scenes), PRESET
# (fast: the extraction preset; every preset gives 128-d descriptors, so the matching cost
# is the same). Writes a Markdown table to stdout.
set -euo pipefail
BUILD="${1:-build}"
N="${2:-100}"
FOLDER="${3:-}"
HC="$BUILD/colmap_plugin/hddnet_colmap"
THREADS="${THREADS:-2}"
FEATURES="${FEATURES:-2048}"
SIZE="${SIZE:-1600x1200}"
PRESET="${PRESET:-fast}"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
# shellcheck source=bench/common.sh
source "$(dirname "$0")/common.sh"
MODEL=""
bench_model_args
RUN() { "$@" > "$WORK/log" 2>&1 || { cat "$WORK/log"; exit 1; }; }
COUNT() { sqlite3 "$1" "$2"; }

IMAGES="$WORK/scene/images"
bench_images "$IMAGES" "$N" "$FOLDER" "${SIZE%x*}" "${SIZE#*x}"
N=$(find "$IMAGES" -maxdepth 1 -type f | wc -l)
PAIRS=$((N * (N - 1) / 2))
RUN colmap feature_extractor --database_path "$WORK/sift.db" --image_path "$IMAGES" \
  --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads "$THREADS" \
  --SiftExtraction.max_num_features "$FEATURES"
cp "$WORK/sift.db" "$WORK/sift_cut.db"
RUN "$HC" feature_cutter --database_path "$WORK/sift_cut.db" --max_num_features "$FEATURES"
RUN "$HC" feature_extractor --database_path "$WORK/hddnet.db" --image_path "$IMAGES" \
  "${MODEL_ARGS[@]}" --HDDNetExtraction.preset "$PRESET" --HDDNetExtraction.num_threads "$THREADS" \
  --HDDNetExtraction.max_num_features "$FEATURES"

echo "| method | keypoints / image (mean) | wall time (s) | ms / pair | peak RSS (MB) | verified pairs | time vs SIFT cut |"
echo "|---|---|---|---|---|---|---|"
row() {  # label db seconds kb sift_cut_seconds
  printf "| %s | %.0f | %.1f | %.1f | %d | %s | %s |\n" "$1" \
    "$(COUNT "$2" 'SELECT AVG(rows) FROM keypoints')" "$3" "$(echo "1000 * $3 / $PAIRS" | bc -l)" \
    $(($4 / 1024)) "$(COUNT "$2" 'SELECT COUNT(*) FROM two_view_geometries WHERE rows > 0')" "$5"
}
read -r CUT_S CUT_KB < <(TIME colmap exhaustive_matcher --database_path "$WORK/sift_cut.db" \
  --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$THREADS")
row "COLMAP SIFT, cut to $FEATURES" "$WORK/sift_cut.db" "$CUT_S" "$CUT_KB" 1.00
read -r S KB < <(TIME colmap exhaustive_matcher --database_path "$WORK/sift.db" \
  --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$THREADS")
row "COLMAP SIFT (uncut)" "$WORK/sift.db" "$S" "$KB" "$(printf %.2f "$(echo "$S / $CUT_S" | bc -l)")"
read -r S KB < <(TIME "$HC" exhaustive_matcher --database_path "$WORK/hddnet.db" \
  --HDDNetMatching.num_threads "$THREADS")
row "HDD-Net (preset $PRESET) + COLMAP's verifier" "$WORK/hddnet.db" "$S" "$KB" \
  "$(printf %.2f "$(echo "$S / $CUT_S" | bc -l)")"
echo
echo "$N images ($SIZE$( [ -n "$FOLDER" ] && echo ", $FOLDER")), $PAIRS pairs, exhaustive, $THREADS threads, whole process; $(nproc) cores, $(date -u '+%Y-%m-%d %H:%M') UTC."
