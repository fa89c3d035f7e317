#!/usr/bin/env bash
# Experiment (issue 28): re-run COLMAP's bundle adjuster on a templeRing model from
# eth_benchmark.sh, changing one intrinsic at a time, to see which one carries the pose
# errors: "control" (nothing changed), "k0" (radial distortion set to 0 and fixed) and
# "truepp" (principal point set to the ground truth's, fixed at it). Prints model_analyzer's
# median position and rotation errors for each.
# Usage: run.sh METHOD_DIR TURNED_PAR WORK_DIR [BUILD]
#   METHOD_DIR: eth_benchmark.sh's <out>/templeRing/<method> (sparse/0, database.db)
#   TURNED_PAR: the *_par.txt written by pipelines/middlebury_turned_scene.py
set -euo pipefail
M="$1"; PAR="$2"; W="$3"; B="${4:-build}/colmap_plugin/hddnet_colmap"
rm -rf "$W"; mkdir -p "$W/txt"
colmap model_converter --input_path "$M/sparse/0" --output_path "$W/txt" --output_type TXT > /dev/null
for v in control k0 truepp; do
  mkdir -p "$W/$v" "$W/$v/ba"; cp "$W/txt/"* "$W/$v/"
  python3 - "$W/$v" "$PAR" "$v" <<'PY'
import sys
d, par, variant = sys.argv[1:4]
pp = {}
for line in open(par).read().split('\n')[1:]:
    f = line.split()
    if len(f) >= 10: pp[f[0]] = (float(f[3]), float(f[6]))
body = [l for l in open(d + '/images.txt').read().split('\n') if l and not l.startswith('#')]
camera_image = {body[k].split()[8]: body[k].split()[9] for k in range(0, len(body), 2)}
out = []
for line in open(d + '/cameras.txt').read().split('\n'):
    if line and not line.startswith('#'):
        f = line.split()  # ID SIMPLE_RADIAL W H f cx cy k
        if variant == 'k0': f[7] = '0'
        if variant == 'truepp': f[5], f[6] = map(repr, pp[camera_image[f[0]]])
        line = ' '.join(f)
    out.append(line)
open(d + '/cameras.txt', 'w').write('\n'.join(out))
PY
  extra=1; [[ $v == k0 ]] && extra=0
  colmap bundle_adjuster --input_path "$W/$v" --output_path "$W/$v/ba" \
    --BundleAdjustment.refine_focal_length 1 --BundleAdjustment.refine_extra_params $extra > "$W/$v/ba.log" 2>&1
  "$B" model_analyzer --path "$W/$v/ba" --database_path "$M/database.db" --ground_truth_path "$PAR" > "$W/$v/analysis.txt" 2>&1
  echo "$v: $(grep -m1 'Median position error' "$W/$v/analysis.txt"); $(grep -m1 'Median rotation error' "$W/$v/analysis.txt")"
done
