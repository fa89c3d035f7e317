# run.sh SCENE METHOD GT_PATH MAX_SCALE...: re-runs COLMAP's bundle adjuster (focal and k refined)
# on the seed-0 model of an eth_benchmark.sh run in /tmp/eth_time, once with all
# observations ("all") and once per MAX_SCALE with the observations of keypoints above
# that scale dropped (filter_obs.py), then model_analyzer against the ground truth.
set -euo pipefail
B=${BUILD:-build}/colmap_plugin/hddnet_colmap
scene=$1; method=$2; gt=$3; shift 3
w=/tmp/eth_time/$scene/$method; o=/tmp/finex/$scene-$method
rm -rf $o; mkdir -p $o/txt
colmap model_converter --input_path $w/sparse/0 --output_path $o/txt --output_type TXT > /dev/null
for s in "$@"; do
  d=$o/s$s; mkdir -p $d/ba
  if [[ $s == all ]]; then cp $o/txt/* $d/ && echo "all observations"; else python3 "$(dirname "$0")/filter_obs.py" $w/database.db $o/txt $d $s; fi
  colmap bundle_adjuster --input_path $d --output_path $d/ba --BundleAdjustment.refine_focal_length 1 --BundleAdjustment.refine_extra_params 1 > $d/ba.log 2>&1
  $B model_analyzer --path $d/ba --database_path $w/database.db --ground_truth_path $gt > $d/analysis.txt 2>&1 || { tail -5 $d/analysis.txt; }
  echo "$scene $method max_scale $s: $(grep -m1 'Median position error' $d/analysis.txt); $(grep -m1 'Median rotation error' $d/analysis.txt)"
done
