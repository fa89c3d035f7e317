#!/usr/bin/env bash
# Runs pipelines/eth_benchmark.sh and pipelines/localisation.sh on synthetic scenes
# (hddnet_colmap generate_scene: exact cameras) with the shipped model and COLMAP SIFT,
# and checks their reports: every stage ok, every image registered, every query localised,
# poses close to the truth. Also: bad options and missing scenes fail with a message.
# About 9 minutes on 2 cores beside a training run and an ETH run (2026-12-20).
#   pipelines_test.sh <build dir> <source dir> <scratch dir> <colmap executable>
set -euo pipefail
BUILD="$1"; SRC="$2"; TMP="$3"; COLMAP="$4"
if [[ -z "$COLMAP" || ! -x "$COLMAP" ]]; then echo "colmap not found: skipped"; exit 77; fi
export HDDNET_COLMAP_EXECUTABLE="$COLMAP"
HDD="$BUILD/colmap_plugin/hddnet_colmap"
rm -rf "$TMP"; mkdir -p "$TMP"
fail() { echo "FAILED: $*" >&2; exit 1; }

# A report's (first) table row for one method: its cells, '|'-separated (first cell empty).
row() { grep -m1 "^| $2 | $3 |" "$1" || fail "no row '$2 | $3' in $1"; }
cell() { echo "$1" | awk -F'|' -v i="$2" '{gsub(/ /, "", $(i + 1)); print $(i + 1)}'; }

# ETH protocol: 8 views, SIFT cut to the same budget beside HDD-Net.
"$HDD" generate_scene --output_path "$TMP/scene" --num_images 8 > /dev/null
# Images linked in, as datasets often are: the driver follows the links.
mv "$TMP/scene/images" "$TMP/scene_images"; mkdir "$TMP/scene/images"
for f in "$TMP/scene_images"/*; do ln -s "$f" "$TMP/scene/images/"; done
bash "$SRC/pipelines/eth_benchmark.sh" --output_path "$TMP/eth" --scenes "$TMP/scene" \
  --methods "sift_cut hddnet hddnet-sfm" --build_path "$BUILD" --max_num_features 1024 \
  --max_image_size 640 --num_threads 1 --seeds 2 > "$TMP/eth.log" 2>&1 || { cat "$TMP/eth.log"; fail "eth_benchmark.sh"; }
for m in sift_cut hddnet hddnet-sfm; do
  r=$(row "$TMP/eth/results.md" scene "$m")
  [[ "$(cell "$r" 18)" == ok ]] || fail "eth $m: status '$(cell "$r" 18)'"
  [[ "$(cell "$r" 4)" == 8 ]] || fail "eth $m: registered $(cell "$r" 4) of 8 images"
  (( $(cell "$r" 5) >= 300 )) || fail "eth $m: only $(cell "$r" 5) points"
  # Median position error, % of the scene: a wrong model or alignment is far above 1.
  awk -v e="$(cell "$r" 12)" 'BEGIN { exit !(e + 0 < 1) }' || fail "eth $m: position error $(cell "$r" 12) %"
done
grep -q '"method": "hddnet", "status": "ok"' "$TMP/eth/results.json" || fail "results.json lacks the hddnet run"
# --seeds 2: a second verification and mapper run per method, summarised in its own table
# (registered, points, reprojection, position, rotation: "median (min - max)").
grep -q '^## Over 2 seeds' "$TMP/eth/results.md" || fail "no table over the seeds"
for m in sift_cut hddnet hddnet-sfm; do
  [[ -s "$TMP/eth/scene/$m/model_seed1.json" ]] || fail "eth $m: no model for seed 1"
  r=$(grep "^| scene | $m |" "$TMP/eth/results.md" | sed -n 2p)
  [[ -n "$r" ]] || fail "eth $m: no row over the seeds"
  [[ "$(cell "$r" 3)" == "8(8-8)" ]] || fail "eth $m: registered over seeds '$(cell "$r" 3)'"
  awk -v e="$(cell "$r" 6 | sed 's/(.*//')" 'BEGIN { exit !(e + 0 > 0 && e + 0 < 1) }' \
    || fail "eth $m: median position error over seeds '$(cell "$r" 6)'"
done
[[ $(grep -c '"random_seed": ' "$TMP/eth/results.json") == 6 ]] || fail "results.json lacks the seeds' models"
# The whole run's wall time per stage, side by side: every stage of each method, the total
# their sum, SIFT cut's ratio 1.
grep -q '^## Wall time of the SfM run per stage' "$TMP/eth/results.md" || fail "no wall-time table"
for m in sift_cut hddnet hddnet-sfm; do
  r=$(grep "^| scene | $m |" "$TMP/eth/results.md" | sed -n 3p)
  awk -v e="$(cell "$r" 3)" -v x="$(cell "$r" 4)" -v v="$(cell "$r" 5)" -v p="$(cell "$r" 6)" \
    -v t="$(cell "$r" 7)" 'BEGIN { s = e + x + (v ~ /^[0-9.]+$/ ? v : 0) + p
      exit !(e > 0 && p > 0 && t - s < 0.051 && s - t < 0.051) }' || fail "eth $m: wall-time row '$r'"
  [[ $m != sift_cut || "$(cell "$r" 8)" == 1.00 ]] || fail "eth sift_cut: ratio '$(cell "$r" 8)'"
done
grep -q '"total": [0-9]' "$TMP/eth/results.json" || fail "results.json lacks the total wall time"
[[ -s "$TMP/eth/scene/hddnet/pictures/matches_most.png" ]] || fail "no match picture"

# Every model is reported: one model of all 8 views, none outside it.
for m in sift_cut hddnet hddnet-sfm; do
  r=$(row "$TMP/eth/results.md" scene "$m")
  [[ "$(cell "$r" 19)" == 1:8/* && "$(cell "$r" 20)" == 0 ]] || fail "eth $m: models '$(cell "$r" 19)', outside '$(cell "$r" 20)'"
done
python3 -c 'import json, sys; r = json.load(open(sys.argv[1])); assert all(len(e["models"]) == 1 and e["models"][0]["registered_images"] == 8 and e["images_outside_largest"] == 0 for e in r), r' \
  "$TMP/eth/results.json" || fail "results.json lacks the models"

# A method that fails (SIFT's matcher, through a colmap wrapper that fails one command on
# demand) gets its row and log; the other completes; the same command again keeps the
# completed method and redoes the failed one.
printf '%s\n' '#!/usr/bin/env bash' \
  'if [[ "$1" == "${FAIL_COLMAP_COMMAND:-}" ]]; then echo "simulated failure of colmap $1" >&2; exit 1; fi' \
  "exec \"$COLMAP\" \"\$@\"" > "$TMP/colmap_failing"
chmod +x "$TMP/colmap_failing"
eth_args=(--output_path "$TMP/eth_fail" --scenes "$TMP/scene" --methods "sift_cut hddnet"
          --build_path "$BUILD" --max_num_features 1024 --max_image_size 640 --num_threads 1)
HDDNET_COLMAP_EXECUTABLE="$TMP/colmap_failing" FAIL_COLMAP_COMMAND=exhaustive_matcher \
  bash "$SRC/pipelines/eth_benchmark.sh" "${eth_args[@]}" > "$TMP/eth_fail.log" 2>&1 \
  || { cat "$TMP/eth_fail.log"; fail "eth: a failed method made the run fail"; }
[[ "$(cell "$(row "$TMP/eth_fail/results.md" scene sift_cut)" 18)" == failed:matching ]] || fail "eth_fail: sift_cut status"
[[ "$(cell "$(row "$TMP/eth_fail/results.md" scene hddnet)" 18)" == ok ]] || fail "eth_fail: hddnet status"
grep -q "simulated failure of colmap exhaustive_matcher" "$TMP/eth_fail/results.md" || fail "eth_fail: no log tail"
hrow=$(row "$TMP/eth_fail/results.md" scene hddnet)
HDDNET_COLMAP_EXECUTABLE="$TMP/colmap_failing" bash "$SRC/pipelines/eth_benchmark.sh" "${eth_args[@]}" \
  > "$TMP/eth_fail2.log" 2>&1 || { cat "$TMP/eth_fail2.log"; fail "eth: rerun"; }
grep -q "scene / hddnet: completed by an earlier run" "$TMP/eth_fail2.log" || fail "eth rerun did not keep hddnet"
[[ "$(row "$TMP/eth_fail/results.md" scene hddnet)" == "$hrow" ]] || fail "eth rerun changed the kept row"
[[ "$(cell "$(row "$TMP/eth_fail/results.md" scene sift_cut)" 18)" == ok ]] || fail "eth rerun: sift_cut not redone"
if grep -q "## Failures" "$TMP/eth_fail/results.md"; then fail "eth rerun: a failure is still listed"; fi
# COLMAP's mapper gives up (48 keypoints: no pair has the inliers to start a model): the
# status says why, the report is written, and with nothing completed the exit is non-zero.
if bash "$SRC/pipelines/eth_benchmark.sh" --output_path "$TMP/eth_nopair" --scenes "$TMP/scene" \
     --methods hddnet --build_path "$BUILD" --max_num_features 48 --max_image_size 640 \
     --num_threads 1 > "$TMP/eth_nopair.log" 2>&1; then fail "eth: no model, yet exit 0"; fi
[[ "$(cell "$(row "$TMP/eth_nopair/results.md" scene hddnet)" 18)" == "failed:mapper(nogoodinitialimagepair)" ]] \
  || { cat "$TMP/eth_nopair/results.md"; fail "eth_nopair: status"; }
grep -qF "ERROR: no method completed (scene / hddnet: failed: mapper (no good initial image pair))" "$TMP/eth_nopair.log" \
  || { cat "$TMP/eth_nopair.log"; fail "eth_nopair: no reason"; }

# --intrinsics ground_truth: every method's cameras are the truth's (sparse_gt/, PINHOLE),
# marked known before verification, and the mapper keeps them (it refines them otherwise).
bash "$SRC/pipelines/eth_benchmark.sh" --output_path "$TMP/eth_gt" --scenes "$TMP/scene" \
  --methods "sift_cut hddnet" --build_path "$BUILD" --max_num_features 1024 \
  --max_image_size 640 --num_threads 1 --intrinsics ground_truth > "$TMP/eth_gt.log" 2>&1 \
  || { cat "$TMP/eth_gt.log"; fail "eth_benchmark.sh --intrinsics ground_truth"; }
truth=$(awk '!/^#/ { $1 = ""; print substr($0, 2) }' "$TMP/scene/sparse_gt/cameras.txt")
for m in sift_cut hddnet; do
  r=$(row "$TMP/eth_gt/results.md" scene "$m")
  [[ "$(cell "$r" 18)" == ok && "$(cell "$r" 4)" == 8 ]] || fail "eth_gt $m: '$r'"
  [[ $(sqlite3 "$TMP/eth_gt/scene/$m/database.db" \
       "SELECT count(*) FROM cameras WHERE model = 1 AND prior_focal_length = 1") == 8 ]] \
    || fail "eth_gt $m: the database's cameras are not the known PINHOLE ones"
  mkdir -p "$TMP/eth_gt/$m.txt"
  "$COLMAP" model_converter --input_path "$TMP/eth_gt/scene/$m/sparse/0" \
    --output_path "$TMP/eth_gt/$m.txt" --output_type TXT > /dev/null 2>&1 || fail "eth_gt $m: model_converter"
  model=$(awk '!/^#/ { $1 = ""; print substr($0, 2) }' "$TMP/eth_gt/$m.txt/cameras.txt" | sort -u)
  [[ "$model" == "$truth" ]] || fail "eth_gt $m: the model's cameras '$model' are not the truth's '$truth'"
done
grep -q '"intrinsics": "ground_truth"' "$TMP/eth_gt/results.json" || fail "results.json does not say the intrinsics"
mkdir -p "$TMP/nogt"; cp -r "$TMP/scene/images" "$TMP/nogt/"
if bash "$SRC/pipelines/eth_benchmark.sh" --output_path "$TMP/bad_gt" --scenes "$TMP/nogt" \
     --build_path "$BUILD" --intrinsics ground_truth > "$TMP/bad_gt.log" 2>&1; then
  fail "--intrinsics ground_truth was accepted for a scene without ground truth"; fi
grep -q "nogt' has no gt_dense_cameras" "$TMP/bad_gt.log" || { cat "$TMP/bad_gt.log"; fail "the error does not name the scene"; }

# --pairing sequential: every method matches with its sequential_matcher (SIFT: COLMAP's).
bash "$SRC/pipelines/eth_benchmark.sh" --output_path "$TMP/eth_seq" --scenes "$TMP/scene" \
  --methods "sift_cut hddnet" --build_path "$BUILD" --max_num_features 1024 \
  --max_image_size 640 --num_threads 1 --pairing sequential > "$TMP/eth_seq.log" 2>&1 \
  || { cat "$TMP/eth_seq.log"; fail "eth_benchmark.sh --pairing sequential"; }
for m in sift_cut hddnet; do
  r=$(row "$TMP/eth_seq/results.md" scene "$m")
  [[ "$(cell "$r" 18)" == ok && "$(cell "$r" 4)" == 8 ]] || fail "eth_seq $m: '$r'"
  grep -q '^\$ .*sequential_matcher --database_path' "$TMP/eth_seq/scene/$m/pipeline.log" \
    || fail "eth_seq $m: no sequential_matcher in its log"
  if grep -q '^\$ .*exhaustive_matcher' "$TMP/eth_seq/scene/$m/pipeline.log"; then
    fail "eth_seq $m: an exhaustive matcher ran"; fi
done
[[ $(grep -c '"pairing": "sequential"' "$TMP/eth_seq/results.json") == 2 ]] || fail "results.json does not say the pairing"
grep -q -- "--pairing sequential" "$TMP/eth_seq/results.md" || fail "the report's command lacks --pairing"
if bash "$SRC/pipelines/eth_benchmark.sh" --output_path "$TMP/eth_badpair" --scenes "$TMP/scene" \
     --build_path "$BUILD" --pairing spatial > "$TMP/eth_badpair.log" 2>&1; then
  fail "--pairing spatial was accepted"; fi
grep -q "pairing must be exhaustive or sequential" "$TMP/eth_badpair.log" || fail "no message for a bad --pairing"

# Localisation: 12 views, every 3rd a query, the truth as a Middlebury-style parameter file
# (count, then NAME K(9) R(9) t(3)), converted from generate_scene's cameras.txt.
"$HDD" generate_scene --output_path "$TMP/ring" --num_images 12 --seed 3 > /dev/null
awk '!/^#/ { n++; l[n] = $0 } END { print n; for (i = 1; i <= n; i++) { split(l[i], a, " ");
       printf "%s %s 0 %s 0 %s %s 0 0 1", a[1], a[2], a[4], a[3], a[5];
       for (j = 6; j <= 17; j++) printf " %s", a[j]; printf "\n" } }' \
  "$TMP/ring/cameras.txt" > "$TMP/ring/par.txt"
bash "$SRC/pipelines/localisation.sh" --output_path "$TMP/loc" --image_path "$TMP/ring/images" \
  --ground_truth_cameras "$TMP/ring/par.txt" --max_num_features 1024 --num_threads 1 \
  --build_path "$BUILD" --scene ring > "$TMP/loc.log" 2>&1 || { cat "$TMP/loc.log"; fail "localisation.sh"; }
for m in "hddnet | native" "sift | image_registrator"; do
  r=$(row "$TMP/loc/ring/results.md" ring "$m")
  [[ "$(cell "$r" 16)" == ok ]] || fail "localisation $m: status '$(cell "$r" 16)'"
  [[ "$(cell "$r" 4)" == 4 && "$(cell "$r" 5)" == 4 ]] || fail "localisation $m: $(cell "$r" 5) of $(cell "$r" 4) queries"
  # All within (1 %, 5 deg) of the scene's scale.
  [[ "$(cell "$r" 7 | cut -d/ -f2)" == 100.0 ]] || fail "localisation $m: scaled recall $(cell "$r" 7)"
done

# Killed mid-run (HDD-Net finished, SIFT running) and rerun with the same command: the report
# written after HDD-Net survives the kill, the rerun keeps HDD-Net's row as it was, redoes
# SIFT and ends with the rows of the uninterrupted run above (pose errors and SIFT's point
# count vary between runs of COLMAP's triangulation: the stable cells are compared).
loc_args=(--image_path "$TMP/ring/images" --ground_truth_cameras "$TMP/ring/par.txt"
          --max_num_features 1024 --num_threads 1 --build_path "$BUILD" --scene ring)
setsid bash "$SRC/pipelines/localisation.sh" --output_path "$TMP/loc_kill" "${loc_args[@]}" \
  > "$TMP/loc_kill.log" 2>&1 &
pid=$!
for _ in $(seq 1200); do
  [[ -f "$TMP/loc_kill/ring/hddnet/finished" && -s "$TMP/loc_kill/ring/sift/pipeline.log" ]] && break
  sleep 0.25
done
sleep 1
kill -9 -- "-$pid" 2> /dev/null || fail "the run ended before the kill"
wait "$pid" 2> /dev/null || true
[[ -f "$TMP/loc_kill/ring/results.md" ]] || fail "no report after the kill"
kept=$(row "$TMP/loc_kill/ring/results.md" ring "hddnet | native")
[[ "$(cell "$kept" 16)" == ok ]] || fail "killed run: hddnet row '$kept'"
[[ "$(cell "$(row "$TMP/loc_kill/ring/results.md" ring "sift | native")" 16)" != ok ]] \
  || fail "killed run: a sift row says ok"
bash "$SRC/pipelines/localisation.sh" --output_path "$TMP/loc_kill" "${loc_args[@]}" \
  > "$TMP/loc_rerun.log" 2>&1 || { cat "$TMP/loc_rerun.log"; fail "rerun after the kill"; }
grep -q "hddnet: completed by an earlier run" "$TMP/loc_rerun.log" || fail "the rerun did not keep hddnet"
[[ "$(row "$TMP/loc_kill/ring/results.md" ring "hddnet | native")" == "$kept" ]] \
  || fail "the rerun changed the kept hddnet row"
stable() { grep '^| ring |' "$1" | awk -F'|' '{ print $2 "|" $3 "|" $4 "|" $5 "|" $6 "|" $7 "|" $8 "|" $17 }'; }
[[ "$(stable "$TMP/loc_kill/ring/results.md")" == "$(stable "$TMP/loc/ring/results.md")" ]] || {
  stable "$TMP/loc_kill/ring/results.md"; stable "$TMP/loc/ring/results.md"; fail "rerun != uninterrupted run"; }

# Partial data (generate_scene): reference view 1 and query view 8 from other scenes (they
# match nothing), query view 5 a constant grey (no keypoints). The colmap wrapper above
# fails SIFT at image_registrator; HDD-Net completes.
"$HDD" generate_scene --output_path "$TMP/partial" --num_images 12 --seed 3 \
  --constant_images 5 --unrelated_images 1,8 > /dev/null
cp "$TMP/ring/par.txt" "$TMP/partial/par.txt"  # the same cameras
part_args=(--output_path "$TMP/loc_partial" --image_path "$TMP/partial/images"
           --ground_truth_cameras "$TMP/partial/par.txt" --max_num_features 1024 --num_threads 1
           --build_path "$BUILD" --scene partial)
HDDNET_COLMAP_EXECUTABLE="$TMP/colmap_failing" FAIL_COLMAP_COMMAND=image_registrator \
  bash "$SRC/pipelines/localisation.sh" "${part_args[@]}" > "$TMP/loc_partial.log" 2>&1 \
  || { cat "$TMP/loc_partial.log"; fail "a failed method made the run fail"; }
rep="$TMP/loc_partial/partial/results.md"
r=$(row "$rep" partial "hddnet | native")
[[ "$(cell "$r" 16)" == ok && "$(cell "$r" 5)" == 2 ]] || fail "partial hddnet: '$r'"
[[ "$(cell "$r" 7 | cut -d/ -f2)" == 50.0 ]] || fail "partial hddnet: scaled recall $(cell "$r" 7)"
for loc in image_registrator native; do
  [[ "$(cell "$(row "$rep" partial "sift | $loc")" 16)" == failed:image_registrator ]] \
    || fail "partial sift $loc: '$(row "$rep" partial "sift | $loc")'"
done
grep -q "simulated failure of colmap image_registrator" "$rep" || fail "the report lacks the failed stage's log"
grep -qF -- "- hddnet: images without keypoints: 1 (image_005.jpg); reference images without 2D points: 1 (image_001.jpg)" "$rep" \
  || { cat "$rep"; fail "partial hddnet: counts"; }
grep -qF "skipped by the native localiser: 1 paired reference image(s) (image_001.jpg)" "$rep" || fail "no skipped reference"
grep -qF "not localised by the native localiser: 2 (image_005.jpg (no keypoints in the database); image_008.jpg" "$rep" \
  || fail "the unlocalised queries are not named"
python3 -c 'import json, sys; r = json.load(open(sys.argv[1])); assert [e["status"] for e in r] == ["ok", "failed: image_registrator", "failed: image_registrator"], r; p = r[0]["partial_data"]; assert p["images_without_keypoints"] == 1 and p["references_skipped_by_localiser"] == 1, p' \
  "$TMP/loc_partial/partial/results.json" || fail "results.json of the partial run"
# The same command again, colmap working: HDD-Net kept, SIFT completes; its native localiser
# skips the reference image without 2D points (the failure issue 30 reported).
HDDNET_COLMAP_EXECUTABLE="$TMP/colmap_failing" bash "$SRC/pipelines/localisation.sh" "${part_args[@]}" \
  > "$TMP/loc_partial2.log" 2>&1 || { cat "$TMP/loc_partial2.log"; fail "partial rerun"; }
grep -q "hddnet: completed by an earlier run" "$TMP/loc_partial2.log" || fail "partial rerun did not keep hddnet"
for loc in image_registrator native; do
  r=$(row "$rep" partial "sift | $loc")
  [[ "$(cell "$r" 16)" == ok && "$(cell "$r" 5)" == 2 ]] || fail "partial sift $loc after the rerun: '$r'"
done
grep -qF -- "- sift: images without keypoints: 1 (image_005.jpg); reference images without 2D points: 1 (image_001.jpg)" "$rep" \
  || { cat "$rep"; fail "partial sift: counts"; }
if grep -q "## Failures" "$rep"; then fail "the rerun's report still lists a failure"; fi
# Nothing completes: non-zero, the reasons, and still a report.
if HDDNET_COLMAP_EXECUTABLE="$TMP/colmap_failing" FAIL_COLMAP_COMMAND=feature_extractor \
     bash "$SRC/pipelines/localisation.sh" "${part_args[@]}" --output_path "$TMP/loc_none" \
     --model_path "$TMP/no_model.hddnet" > "$TMP/loc_none.log" 2>&1; then
  fail "a run where no method completed exited 0"; fi
grep -qF "ERROR: no method completed (hddnet: skipped: no trained model at $TMP/no_model.hddnet; sift: failed: extraction)" \
  "$TMP/loc_none.log" || { cat "$TMP/loc_none.log"; fail "no reasons"; }
[[ "$(cell "$(row "$TMP/loc_none/partial/results.md" partial "sift | native")" 16)" == failed:extraction ]] \
  || fail "no report when nothing completed"

# -h prints each driver's whole header comment (everything above its `set -e`).
for script in pipelines/eth_benchmark.sh pipelines/localisation.sh scripts/fuzz.sh scripts/slurm/sharded_pipeline.sh; do
  n=$(grep -n -m1 '^set -e' "$SRC/$script" | cut -d: -f1)
  [[ "$(bash "$SRC/$script" -h)" == "$(sed -n "2,$((n - 1))p" "$SRC/$script")" ]] || fail "$script -h is not its header"
done

# Bad input: a non-zero exit and a message that names it.
if bash "$SRC/pipelines/eth_benchmark.sh" --output_path "$TMP/bad" --scenes "$TMP/no-such-scene" \
     --build_path "$BUILD" > "$TMP/bad.log" 2>&1; then fail "a missing scene was accepted"; fi
grep -q "no-such-scene" "$TMP/bad.log" || { cat "$TMP/bad.log"; fail "the error does not name the scene"; }
if bash "$SRC/pipelines/localisation.sh" --output_path "$TMP/bad2" --no_such_option 1 > "$TMP/bad2.log" 2>&1; then
  fail "an unknown option was accepted"; fi
grep -q "unknown option --no_such_option" "$TMP/bad2.log" || { cat "$TMP/bad2.log"; fail "unknown option not named"; }
echo "pipelines: ok"
