#!/usr/bin/env bash
# The self-calibration, image by image: for every scene and method of an eth_benchmark.sh
# output folder (run with ground truth, so model_analyzer printed each image's camera),
# the estimated focal length and first distortion parameter against the ground truth's,
# and which images carry the pose errors. Issue: why are self-calibrated pose errors
# above SIFT's when the keypoints are better localised (README, "Known limitations")?
#
# Usage: pipelines/per_image_cameras.sh OUT [--true_focal F]  > table.md
#   OUT: an eth_benchmark.sh --output_path; reads OUT/<scene>/<method>/analysis*.txt
#        (seed 0's and --seeds K's), as written by hddnet_colmap model_analyzer.
#   --true_focal F: the ground truth's focal length in pixels (shown beside the estimates).
# Prints Markdown: per scene, method and seed the focal length's median, spread and range,
# k's median, the median position / rotation error; then seed 0's per-image rows.
set -euo pipefail
OUT="${1:-}"; shift || true
TRUE_F=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --true_focal) TRUE_F="$2"; shift 2 ;;
    -h|--help) awk 'NR > 1 && /^set -euo/ { exit } NR > 1' "$0"; exit 0 ;;
    *) echo "ERROR: unknown option $1 (see $0 -h)" >&2; exit 2 ;;
  esac
done
[[ -n "$OUT" && -d "$OUT" ]] || { echo "ERROR: give an eth_benchmark.sh output folder (see $0 -h)" >&2; exit 2; }

# One analysis file's per-image lines as "name f k obs pos rot" (pos/rot empty without
# ground truth for the image).
rows() {
  awk '/^Per image \(camera model params/ { on = 1; next }
       on && /^  [^ ]/ {
         sub(/^  /, ""); split($0, part, "; ");
         name = part[1]; sub(/:.*/, "", name);
         n = split(part[1], cam, " ");  # name: MODEL f cx cy k ...
         f = cam[3]; k = (n >= 6 ? cam[6] : "");
         split(part[3], err, ", ");
         print name, f, k, part[2], err[1], err[2]; next }
       on { on = 0 }' "$1"
}

stats() {  # reads "f k obs pos rot" rows: median f, sd f, min f, max f, median k, med pos, med rot
  sort -n -k1 | awk '{ f[NR] = $1; k[NR] = $2; p[NR] = $4; r[NR] = $5; s += $1; s2 += $1 * $1 }
    function med(a, n,   i, j, t, b) { for (i = 1; i <= n; ++i) b[i] = a[i];
      for (i = 2; i <= n; ++i) { t = b[i]; for (j = i - 1; j >= 1 && b[j] > t; --j) b[j + 1] = b[j]; b[j + 1] = t }
      return n % 2 ? b[(n + 1) / 2] : (b[n / 2] + b[n / 2 + 1]) / 2 }
    END { if (NR == 0) exit; m = s / NR; sd = sqrt(s2 / NR - m * m);
      printf "%.1f | %.1f | %.1f - %.1f | %.4f | %.5f | %.3f", med(f, NR), sd, f[1], f[NR], med(k, NR), med(p, NR), med(r, NR) }'
}

echo "# Self-calibrated cameras per image: \`$OUT\`"
echo
echo "Command: \`pipelines/per_image_cameras.sh $OUT${TRUE_F:+ --true_focal $TRUE_F}\`${TRUE_F:+ (ground-truth focal length $TRUE_F px)}"
echo
echo "| scene | method | seed | images | focal median (px) | focal sd | focal range | k median | position error median (scene units) | rotation error median (deg) |"
echo "|---|---|---|---|---|---|---|---|---|---|"
for scene_dir in "$OUT"/*/; do
  scene=$(basename "$scene_dir")
  for method_dir in "$scene_dir"*/; do
    method=$(basename "$method_dir")
    for a in "$method_dir"analysis.txt "$method_dir"analysis_seed*.txt; do
      [[ -f "$a" ]] || continue
      seed=0; [[ "$a" =~ analysis_seed([0-9]+)\.txt$ ]] && seed="${BASH_REMATCH[1]}"
      n=$(rows "$a" | wc -l)
      [[ "$n" -gt 0 ]] || continue
      echo "| $scene | $method | $seed | $n | $(rows "$a" | awk '{ print $2, $3, $4, $5, $6 }' | stats) |"
    done
  done
done
echo
echo "Seed 0 per image (focal length, k, observations, position error, rotation error):"
for scene_dir in "$OUT"/*/; do
  scene=$(basename "$scene_dir")
  for method_dir in "$scene_dir"*/; do
    a="${method_dir}analysis.txt"
    [[ -f "$a" ]] && [[ $(rows "$a" | wc -l) -gt 0 ]] || continue
    echo
    echo "$scene / $(basename "$method_dir"):"
    echo
    echo "| image | focal (px) | k | observations | position error | rotation error (deg) |"
    echo "|---|---|---|---|---|---|"
    rows "$a" | awk '{ printf "| %s | %s | %s | %s | %s | %s |\n", $1, $2, $3, $4, $5, $6 }'
  done
done
