#!/usr/bin/env bash
# Set-up + main job on a fresh machine: installs the Debian dependencies, builds
# (Release), renders a small synthetic scene (no dataset needed), extracts HDD-Net
# features from it into a COLMAP database, matches them, and reconstructs the scene
# with COLMAP's mapper.
# Usage: scripts/demo.sh [output-dir]   (default: ./demo)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-demo}"
bash scripts/install_deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release > /dev/null
cmake --build build -j"$(nproc)" --target hddnet_colmap
HC=build/colmap_plugin/hddnet_colmap

rm -rf "$OUT" && mkdir -p "$OUT"
"$HC" generate_scene --output_path "$OUT/scene" --num_images 8

MODEL_ARGS=()
TRAINED=1
if ! "$HC" model_info > /dev/null 2>&1; then
  # No trained default model in this checkout: say so loudly and use random weights,
  # which exercise the whole pipeline but give meaningless features.
  echo "WARNING: no trained default model (models/hddnet_default.hddnet); using an UNTRAINED one"
  "$HC" model_init --output_path "$OUT/untrained.hddnet"
  MODEL_ARGS=(--HDDNetExtraction.model_path "$OUT/untrained.hddnet" --HDDNetExtraction.allow_untrained_model 1)
  TRAINED=0
fi
"$HC" feature_extractor --database_path "$OUT/database.db" --image_path "$OUT/scene/images" \
  --ImageReader.single_camera 1 "${MODEL_ARGS[@]}"
echo
echo "COLMAP database: $OUT/database.db"
sqlite3 "$OUT/database.db" \
  "SELECT 'images: ' || COUNT(*) FROM images; SELECT 'cameras: ' || COUNT(*) FROM cameras;
   SELECT 'keypoints: ' || SUM(rows) FROM keypoints;
   SELECT 'descriptors: ' || COUNT(*) || ' images x ' || MAX(cols) || '-d float32' FROM descriptors;"
[ "$TRAINED" = 1 ] || exit 0  # random features cannot be matched meaningfully

echo
"$HC" exhaustive_matcher --database_path "$OUT/database.db"
"$HC" mapper --database_path "$OUT/database.db" --image_path "$OUT/scene/images" \
  --output_path "$OUT/sparse"  # prints the largest model's statistics
