#!/usr/bin/env bash
# Where a templeRing model's points lie: the model is aligned to the ground-truth camera
# centres (colmap model_aligner, robust, 1 cm), and its points are counted against the
# temple's bounding box from Middlebury's README (points more than 1 cm outside it are
# not on the temple), with the observations of those points by keypoint scale.
# Usage: run.sh PAR_FILE MODEL_DIR DATABASE WORK_DIR   (prints a summary)
set -euo pipefail
PAR="$1"; MODEL="$2"; DB="$3"; W="$4"
HERE="$(cd "$(dirname "$0")" && pwd)"
mkdir -p "$W"
python3 "$HERE/off_object.py" centres "$PAR" > "$W/ref.txt"
colmap model_aligner --input_path "$MODEL" --output_path "$W" --ref_images_path "$W/ref.txt" \
  --ref_is_gps 0 --robust_alignment 1 --robust_alignment_max_error 0.01 > "$W/aligner.log" 2>&1
colmap model_converter --input_path "$W" --output_path "$W" --output_type TXT >> "$W/aligner.log" 2>&1
python3 "$HERE/off_object.py" count "$W" "$DB"
