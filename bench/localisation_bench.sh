#!/usr/bin/env bash
# Time per query of the native localiser (hddnet_colmap localizer) against
# `colmap image_registrator` on the same inputs -- a SIFT database and its triangulated
# reference model, as pipelines/localisation.sh leaves them in OUT/<scene>/sift/ -- in the
# same run, alternating, best of ROUNDS. Pause any training first (kill -STOP) and say so.
# Usage: bench/localisation_bench.sh SCENE_DIR [build-dir] [rounds] [threads]
set -euo pipefail
W="${1:?usage: $0 SCENE_DIR [build-dir] [rounds] [threads]}"; BUILD="${2:-build}"
ROUNDS="${3:-3}"; THREADS="${4:-2}"
HDD="$BUILD/colmap_plugin/hddnet_colmap"; COLMAP="${HDDNET_COLMAP_EXECUTABLE:-colmap}"
S="$W/sift"; Q="$W/split/queries_with_intrinsics.txt"; [[ -f "$Q" ]] || Q="$W/queries_with_intrinsics.txt"
for f in "$S/database.db" "$S/reference_model/points3D.bin" "$W/pairs.txt" "$Q"; do
  [[ -e "$f" ]] || { echo "ERROR: $f missing (run pipelines/localisation.sh first)" >&2; exit 1; }
done
nq=$(grep -cv '^#' "$Q")
T=$(mktemp -d); trap 'rm -rf "$T"' EXIT
# A copy: the runs never touch the pipeline's database.
cp "$S/database.db" "$T/db.db"
best() { sort -g | head -1; }
native=(); colmap=()
for r in $(seq "$ROUNDS"); do
  t0=$(date +%s.%N)
  "$HDD" localizer --database_path "$T/db.db" --reference_path "$S/reference_model" \
    --query_list_path "$Q" --pairs_path "$W/pairs.txt" --output_path "$T/poses.txt" \
    --Localizer.num_threads "$THREADS" --Localizer.match_source verified > "$T/native.log" 2>&1
  t1=$(date +%s.%N)
  rm -rf "$T/final"; mkdir -p "$T/final"
  "$COLMAP" image_registrator --database_path "$T/db.db" --input_path "$S/reference_model" \
    --output_path "$T/final" --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 \
    --Mapper.ba_refine_extra_params 0 --Mapper.num_threads "$THREADS" > "$T/colmap.log" 2>&1
  t2=$(date +%s.%N)
  native+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }')")
  colmap+=("$(awk -v a="$t1" -v b="$t2" 'BEGIN { print b - a }')")
done
bn=$(printf '%s\n' "${native[@]}" | best); bc=$(printf '%s\n' "${colmap[@]}" | best)
echo "scene: $(basename "$W"), $nq queries, $THREADS threads, best of $ROUNDS (whole process)"
echo "native localizer:     ${native[*]} s -> $(awk -v t="$bn" -v n="$nq" 'BEGIN { printf "%.1f ms/query", 1000 * t / n }')"
echo "colmap image_registrator: ${colmap[*]} s -> $(awk -v t="$bc" -v n="$nq" 'BEGIN { printf "%.1f ms/query", 1000 * t / n }')"
echo "ratio native / colmap: $(awk -v a="$bn" -v b="$bc" 'BEGIN { printf "%.2f", a / b }')"
grep -m1 "^Localised" "$T/native.log" || true
