#!/usr/bin/env bash
# The ETH SfM local-feature benchmark protocol (Schönberger et al. 2017; HDD-Net paper,
# Table 3) on scene folders: extraction (top N keypoints), exhaustive matching,
# geometric verification (COLMAP's), colmap mapper, model_analyzer statistics, and -- when
# the scene has ground-truth cameras -- pose errors after a similarity alignment.
#
# Usage:
#   pipelines/eth_benchmark.sh --output_path OUT [--scenes "DIR1 DIR2"] [--methods "sift hddnet"]
#       [--build_path build] [--max_num_features 2048] [--max_image_size 1600]
#       [--model_path models/hddnet_default.hddnet] [--num_threads N]
#       [--allow_untrained_model 0|1]   (smoke runs only: the row is labelled UNTRAINED)
#       [--preset default|release|fast|sfm]  (HDD-Net extraction preset, docs/extraction.md)
#       [--matching_options "--HDDNetMatching.max_ratio 1 ..."]  (HDD-Net matcher options)
#       [--extraction_options "--HDDNetExtraction.nms_size 9 ..."]  (HDD-Net extractor options)
#       [--seeds K]   (matching (SIFT), verification and mapper K times on the same
#                      features, COLMAP's --random_seed 0 .. K-1: the table's row is seed
#                      0's, a second table gives the median and range over the K models)
#       [--intrinsics estimated|ground_truth]  (estimated: the protocol, one camera per image
#                      with COLMAP's ImageReader defaults, self-calibrated by the mapper;
#                      ground_truth: every method's cameras set to the scene's ground-truth
#                      intrinsics before verification, and the mapper keeps them fixed)
#       [--pairing exhaustive|sequential]  (which pairs every method matches: all of them, or
#                      each image with the next 10 in name order and those 2^k further on,
#                      COLMAP's sequential_matcher defaults, for video and walks)
#       [--mapper_options "--Mapper.init_min_num_inliers 30 ..."]  (every method's mapper: the
#                      documented way out when COLMAP's mapper finds no good initial pair)
#       [--resume 1|0]  (1: a rerun with the same options keeps the methods an earlier run
#                      completed, so a killed run's rerun ends with an uninterrupted report)
#
# A scene is a folder with images/ (or images directly) and optionally gt_dense_cameras/
# (Strecha *.camera files), sparse_gt/ (a COLMAP text model), one *_par.txt (Middlebury)
# or transforms.json (NeRF: instant-ngp, nerfstudio; its frames named by file name). Writes OUT/results.md, OUT/results.json and per scene and method
# OUT/<scene>/<method>/ (database, models, logs).
# Methods: sift = COLMAP 3.8 CPU SIFT with its defaults except max_num_features (and GPU off);
# sift_cut = the same, cut to its top max_num_features by scale (hddnet_colmap feature_cutter);
# hddnet = hddnet_colmap feature_extractor + exhaustive_matcher (COLMAP's verifier; with
# --pairing sequential both use their sequential_matcher);
# hddnet-<preset> (e.g. hddnet-sfm) = the same with that extraction preset instead of --preset.
# Both use the same camera handling (COLMAP's ImageReader defaults, or with --intrinsics
# ground_truth the scene's), mapper and analysis.
#
# Another table gives each method's wall time per stage (extraction, matching,
# verification, mapper), their total and its ratio to SIFT cut's in the same run.
# Every model the mapper makes is reported (images / points each) with the images left
# outside the largest one; a mapper that finds no initial pair says so in the status. A
# method that fails gets its row ("failed: <stage>") and the end of its log, and the others
# go on. The report is rewritten after every method and on every exit. Exit status 0 when
# any method completed, 1 (with the reasons) when none did.
set -euo pipefail

OUT=""; SCENES=""; METHODS="sift hddnet"; BUILD="build"; MAXF=2048; MAXSIZE=1600
MODEL=""; THREADS=$(nproc); UNTRAINED=0; PRESET=default; MATCHOPTS=""; EXTOPTS=""; SEEDS=1
INTRINSICS=estimated; MAPPEROPTS=""; RESUME=1; PAIRING=exhaustive
while [[ $# -gt 0 ]]; do
  case "$1" in
    --output_path) OUT="$2"; shift 2 ;;
    --scenes) SCENES="$2"; shift 2 ;;
    --methods) METHODS="$2"; shift 2 ;;
    --build_path) BUILD="$2"; shift 2 ;;
    --max_num_features) MAXF="$2"; shift 2 ;;
    --max_image_size) MAXSIZE="$2"; shift 2 ;;
    --model_path) MODEL="$2"; shift 2 ;;
    --num_threads) THREADS="$2"; shift 2 ;;
    --allow_untrained_model) UNTRAINED="$2"; shift 2 ;;
    --preset) PRESET="$2"; shift 2 ;;
    --matching_options) MATCHOPTS="$2"; shift 2 ;;
    --extraction_options) EXTOPTS="$2"; shift 2 ;;
    --seeds) SEEDS="$2"; shift 2 ;;
    --intrinsics) INTRINSICS="$2"; shift 2 ;;
    --mapper_options) MAPPEROPTS="$2"; shift 2 ;;
    --pairing) PAIRING="$2"; shift 2 ;;
    --resume) RESUME="$2"; shift 2 ;;
    -h|--help) awk 'NR > 1 && /^set -euo/ { exit } NR > 1' "$0"; exit 0 ;;  # the header
    *) echo "ERROR: unknown option $1 (see $0 -h)" >&2; exit 2 ;;
  esac
done
[[ -n "$OUT" && -n "$SCENES" ]] || { echo "ERROR: --output_path and --scenes are required" >&2; exit 2; }
[[ "$SEEDS" =~ ^[1-9][0-9]*$ ]] || { echo "ERROR: --seeds must be a whole number >= 1, got '$SEEDS'" >&2; exit 2; }
[[ "$PAIRING" == exhaustive || "$PAIRING" == sequential ]] \
  || { echo "ERROR: --pairing must be exhaustive or sequential, got '$PAIRING'" >&2; exit 2; }
[[ "$INTRINSICS" == estimated || "$INTRINSICS" == ground_truth ]] \
  || { echo "ERROR: --intrinsics must be estimated or ground_truth, got '$INTRINSICS'" >&2; exit 2; }
[[ "$RESUME" == 0 || "$RESUME" == 1 ]] || { echo "ERROR: --resume must be 0 or 1, got '$RESUME'" >&2; exit 2; }
for method in $METHODS; do
  [[ "$method" == sift || "$method" == sift_cut || "$method" == hddnet || "$method" == hddnet-* ]] \
    || { echo "ERROR: unknown method '$method' (sift, sift_cut, hddnet, hddnet-<preset>)" >&2; exit 2; }
done
for scene in $SCENES; do
  [[ -d "$scene" ]] || { echo "ERROR: scene folder '$scene' not found" >&2; exit 2; }
done
# The scenes' folder names (the report's rows and the output folders), once.
SNAMES=""; for scene in $SCENES; do SNAMES+="${SNAMES:+ }$(basename "$(cd "$scene" && pwd)")"; done
# With known intrinsics the mapper must not refine them (COLMAP refines focal length and
# distortion by default). On Strecha's scenes the protocol's camera (SIMPLE_RADIAL, the
# principal point at the image centre) cannot take the true one (fx != fy, the principal
# point 15 px off the centre), and its pose errors measure that as much as the features.
MAPOPTS=()
[[ "$INTRINSICS" == ground_truth ]] && MAPOPTS=(--Mapper.ba_refine_focal_length 0 \
  --Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0)
HDD="$BUILD/colmap_plugin/hddnet_colmap"
COLMAP="${HDDNET_COLMAP_EXECUTABLE:-colmap}"
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
[[ -n "$MODEL" ]] || MODEL="$ROOT/models/hddnet_default.hddnet"
command -v "$COLMAP" >/dev/null || { echo "ERROR: colmap not found" >&2; exit 1; }
command -v sqlite3 >/dev/null || { echo "ERROR: sqlite3 (Debian package sqlite3) not found" >&2; exit 1; }
[[ -x "$HDD" ]] || { echo "ERROR: $HDD not built (cmake --build $BUILD --target hddnet_colmap)" >&2; exit 1; }
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"

# shellcheck source=common.sh
source "$(dirname "$0")/common.sh"
field() { grep -m1 "^$2:" "$1" | sed "s/^$2: *//; s/px\$//; s/ .*//"; }
# Median position error (% of the scene) of a model_analyzer output, or nothing.
position_error() { grep -m1 '^Median position error' "$1" | sed 's/.*(\([0-9.e+-]*\) % .*/\1/'; }
# "median min max" of the numbers given (the mean of the middle two for an even count).
spread() {
  printf '%s\n' "$@" | grep -v '^$' | sort -g | awk '{ a[NR] = $1 }
    END { if (NR == 0) { print "- - -"; exit }
          m = NR % 2 ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2
          printf "%.4g %.4g %.4g\n", m, a[1], a[NR] }'
}
# Analyses the model the mapper log names as largest: LOG DATABASE ANALYSIS JSON.
analyse() {
  local best; best=$(grep -m1 '^Largest model: ' "$1" | sed 's/^Largest model: //')
  stage "$3" "$HDD" model_analyzer --path "$best" --database_path "$2" --output_json "$4" "${gtarg[@]}"
}
# The stages --seeds repeats: LOG DATABASE SEED (COLMAP's --random_seed; 0 is its default).
# COLMAP's matchers match and verify in one pass.
sift_match() {
  stage "$1" "$COLMAP" "${PAIRING}_matcher" --database_path "$2" --SiftMatching.use_gpu 0 \
    --SiftMatching.num_threads "$THREADS" --random_seed "$3"
}
# HDD-Net's matcher run again skips the matched pairs and runs COLMAP's verifier on them.
hddnet_verify() {
  # shellcheck disable=SC2086  # $MATCHOPTS: "--option value ..." pairs, split on purpose
  stage "$1" "$HDD" "${PAIRING}_matcher" --database_path "$2" --HDDNetMatching.num_threads "$THREADS" \
    --HDDNetMatching.verification_num_threads "$THREADS" --HDDNetMatching.random_seed "$3" $MATCHOPTS
}
# LOG DATABASE SEED OUTPUT_FOLDER
run_mapper() {
  # shellcheck disable=SC2086  # $MAPPEROPTS: "--option value ..." pairs, split on purpose
  stage "$1" "$HDD" mapper --database_path "$2" --image_path "$imgs" --output_path "$4" \
    --Mapper.num_threads "$THREADS" --random_seed "$3" "${MAPOPTS[@]}" $MAPPEROPTS
}
# Every model of a mapper run (hddnet_colmap mapper's "Model PATH: N registered images, P
# points" lines in LOG): "K: n1/p1, n2/p2" (images / points, folder order).
models_cell() {
  awk '/^Model .*: [0-9]+ registered images, [0-9]+ points$/ { n++; c = c (c ? ", " : "") $(NF - 4) "/" $(NF - 1) }
       END { if (n) printf "%d: %s", n, c }' "$1"
}
models_json() {
  awk '/^Model .*: [0-9]+ registered images, [0-9]+ points$/ { p = $2; sub(/:$/, "", p)
         c = c (c ? ", " : "") "{\"path\": \"" p "\", \"registered_images\": " $(NF - 4) ", \"points\": " $(NF - 1) "}" }
       END { printf "[%s]", c }' "$1"
}
# Why the mapper failed, for the status: COLMAP's own verdict where it gave one.
mapper_failure() {
  if grep -qi "no good initial image pair" "$1"; then echo "mapper (no good initial image pair)"
  else echo mapper; fi
}
# --intrinsics ground_truth: LOG DATABASE. Before verification, which then estimates
# essential matrices as it does for any camera with a known focal length.
known_intrinsics() {
  [[ "$INTRINSICS" == ground_truth ]] || return 0
  stage "$1" "$HDD" set_intrinsics --database_path "$2" --ground_truth_path "$gt" --image_path "$imgs"
}

# The report, from the methods' folders (row.md, seed_row.md, pictures.md, entry.json,
# failure.md): written after every method and on every exit.
write_report() {
  local sname method w any=0 seeds=0
  {
  echo "# ETH SfM benchmark protocol: results"
  echo
  echo "Command: \`pipelines/eth_benchmark.sh --output_path $OUT --scenes \"$SCENES\" --methods \"$METHODS\" --build_path $BUILD --max_num_features $MAXF --max_image_size $MAXSIZE --num_threads $THREADS --allow_untrained_model $UNTRAINED --preset $PRESET${MATCHOPTS:+ --matching_options \"$MATCHOPTS\"}${EXTOPTS:+ --extraction_options \"$EXTOPTS\"}$( [[ $SEEDS -gt 1 ]] && echo " --seeds $SEEDS")$( [[ $INTRINSICS != estimated ]] && echo " --intrinsics $INTRINSICS")${MAPPEROPTS:+ --mapper_options \"$MAPPEROPTS\"}$( [[ $PAIRING != exhaustive ]] && echo " --pairing $PAIRING")\`"
  echo
  echo "Date: $(date -u +%Y-%m-%dT%H:%M:%SZ); $("$COLMAP" help 2>/dev/null | head -1); hddnet model: $MODEL, preset $PRESET"
  echo
  echo "| scene | method | images | registered | sparse points | observations | track length | obs/image | reproj. error (px) | inlier pairs | inlier matches | median position error (% of scene) | median rotation error (deg) | extraction (s) | matching (s) | verification (s) | mapper (s) | status | models (images/points each) | images outside the largest model |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
  for sname in $SNAMES; do
    for method in $METHODS; do
      w="$OUT/$sname/$method"
      if [[ -s "$w/row.md" ]]; then cat "$w/row.md"
      else echo "| $sname | $method | - | - | - | - | - | - | - | - | - | - | - | - | - | - | - | $( [[ -d "$w" ]] && echo interrupted || echo "not run") | - | - |"; fi
      if [[ -s "$w/seed_row.md" ]]; then seeds=1; fi
      if [[ -s "$w/failure.md" ]]; then any=1; fi
    done
  done
  echo
  echo "Pose errors (when the scene has ground-truth cameras): the model is mapped onto the truth by a"
  echo "similarity (rotation: chordal mean of the camera orientations; scale and translation: least"
  echo "squares over the camera centres); position error as a percentage of the scene size (the largest"
  echo "distance between two ground-truth camera centres); ground truth that matches its image only turned"
  echo "by 180 degrees in the image plane is compared turned (analysis.txt names the images)."
  echo "Times are wall-clock seconds of each stage."
  echo "The row's statistics are the largest model's; every model the mapper made is in the models column."
  if [[ "$INTRINSICS" == ground_truth ]]; then
    echo
    echo "Intrinsics: the ground truth's (\`hddnet_colmap set_intrinsics --ground_truth_path\`), fixed in the"
    echo "mapper's bundle adjustment; not the protocol's self-calibration."
  fi
  if [[ $seeds == 1 ]]; then
    echo
    echo "## Over $SEEDS seeds (COLMAP --random_seed 0 .. $((SEEDS - 1)); the same features, SIFT matched again, every method verified and mapped again)"
    echo
    echo "Median (min - max) over the runs' largest models; the table above is seed 0's."
    echo
    echo "| scene | method | registered | sparse points | reproj. error (px) | median position error (% of scene) | median rotation error (deg) |"
    echo "|---|---|---|---|---|---|---|"
    for sname in $SNAMES; do
      for method in $METHODS; do if [[ -s "$OUT/$sname/$method/seed_row.md" ]]; then cat "$OUT/$sname/$method/seed_row.md"; fi; done; done
  fi
  if ls "$OUT"/*/*/time_row.md > /dev/null 2>&1; then
    echo
    echo "## Wall time of the SfM run per stage (seconds, seed 0's run)"
    echo
    echo "Extraction includes SIFT cut's feature_cutter; COLMAP's SIFT matcher verifies as it matches, so its"
    echo "verification is in matching. Total: the four stages. x SIFT cut: the total over SIFT cut's in the same run."
    echo
    echo "| scene | method | extraction | matching | verification | mapper | total | x SIFT cut |"
    echo "|---|---|---|---|---|---|---|---|"
    local ref tot ratio
    for sname in $SNAMES; do
      ref=$(cat "$OUT/$sname/sift_cut/total_seconds" 2>/dev/null || true)
      for method in $METHODS; do
        [[ -s "$OUT/$sname/$method/time_row.md" ]] || continue
        tot=$(cat "$OUT/$sname/$method/total_seconds" 2>/dev/null || true)
        ratio=$(awk -v a="$tot" -v b="$ref" 'BEGIN { if (a != "" && b != "" && b > 0) printf "%.2f", a / b; else printf "-" }')
        printf "%s %s |\n" "$(tr -d '\n' < "$OUT/$sname/$method/time_row.md")" "$ratio"
      done
    done
  fi
  if [[ $any == 1 ]]; then
    echo
    echo "## Failures"
    for sname in $SNAMES; do
      for method in $METHODS; do if [[ -s "$OUT/$sname/$method/failure.md" ]]; then echo; cat "$OUT/$sname/$method/failure.md"; fi; done; done
  fi
  if ls "$OUT"/*/*/pictures.md > /dev/null 2>&1; then
    echo
    echo "## Pictures"
    echo
    echo 'Verified inlier matches in one colour, the raw matches that failed verification in another'
    echo '(`hddnet_colmap draw_matches`); keypoints scaled by scale, coloured by score (`draw_keypoints`).'
    echo
    for sname in $SNAMES; do
      for method in $METHODS; do if [[ -s "$OUT/$sname/$method/pictures.md" ]]; then cat "$OUT/$sname/$method/pictures.md"; fi; done; done
  fi
  } > "$OUT/results.md.tmp"
  mv -f "$OUT/results.md.tmp" "$OUT/results.md"
  local entries=()
  for sname in $SNAMES; do
    for method in $METHODS; do entries+=("$OUT/$sname/$method/entry.json"); done
  done
  json_array "$OUT/results.json" "${entries[@]}"
}
report_on_exit

# What the results depend on: a rerun with the same options keeps the finished methods.
check_resume "$OUT" "scenes=$SCENES maxf=$MAXF maxsize=$MAXSIZE model=$MODEL $(model_stamp "$MODEL") untrained=$UNTRAINED preset=$PRESET matching=$MATCHOPTS extraction=$EXTOPTS seeds=$SEEDS intrinsics=$INTRINSICS mapper=$MAPPEROPTS colmap=$COLMAP$( [[ $PAIRING != exhaustive ]] && echo " pairing=$PAIRING")"

for scene in $SCENES; do
  scene="$(cd "$scene" && pwd)"; sname="$(basename "$scene")"
  imgs="$scene/images"; [[ -d "$imgs" ]] || imgs="$scene"
  gt=""
  [[ -d "$scene/gt_dense_cameras" ]] && gt="$scene/gt_dense_cameras"
  [[ -z "$gt" && -d "$scene/sparse_gt" ]] && gt="$scene/sparse_gt"
  # Middlebury's multi-view scenes: one <scene>_par.txt beside the images.
  if [[ -z "$gt" ]]; then
    pars=("$scene"/*_par.txt)
    [[ ${#pars[@]} == 1 && -f "${pars[0]}" ]] && gt="${pars[0]}"
  fi
  [[ -z "$gt" && -f "$scene/transforms.json" ]] && gt="$scene/transforms.json"
  [[ -n "$gt" || "$INTRINSICS" == estimated ]] || {
    echo "ERROR: --intrinsics ground_truth: scene '$scene' has no gt_dense_cameras/, sparse_gt/, *_par.txt or transforms.json" >&2; exit 2; }
  for method in $METHODS; do
    w="$OUT/$sname/$method"
    if [[ "$RESUME" == 1 && -f "$w/finished" ]] && grep -q '| ok |' "$w/row.md" 2>/dev/null; then
      echo "== $sname / $method: completed by an earlier run with the same options (kept; --resume 0 redoes it)"
      continue
    fi
    ROWS=""; JSON_ENTRIES=""; PICS=""; SEED_ROWS=""; TIME_ROWS=""
    rm -rf "$w"; mkdir -p "$w/sparse"
    log="$w/pipeline.log"; db="$w/database.db"
    # -L: links are followed, since datasets are often linked in.
    (cd "$imgs" && find -L . -maxdepth 1 -type f \( -iname '*.jpg' -o -iname '*.jpeg' -o -iname '*.png' -o -iname '*.ppm' -o -iname '*.pgm' -o -iname '*.tif' -o -iname '*.bmp' \) | sed 's|^\./||' | sort) > "$w/image_list.txt"
    nimg=$(wc -l < "$w/image_list.txt")
    status="ok"; t_ext=""; t_match=""; t_ver=""; t_map=""
    kind="$method"; mpreset="$PRESET"  # hddnet-<preset>: HDD-Net with that preset
    if [[ "$method" == hddnet-* ]]; then kind=hddnet; mpreset="${method#hddnet-}"; fi
    echo "== $sname / $method ($nimg images)"
    if [[ "$kind" == "hddnet" && ! -f "$MODEL" ]]; then
      status="skipped: no trained model at $MODEL"
      echo "   $status"
    else
      t0=$(now)
      if [[ "$method" == "sift" || "$method" == "sift_cut" ]]; then
        stage "$log" "$COLMAP" feature_extractor --database_path "$db" --image_path "$imgs" \
          --image_list_path "$w/image_list.txt" --SiftExtraction.use_gpu 0 \
          --SiftExtraction.num_threads "$THREADS" --SiftExtraction.max_num_features "$MAXF" || status="failed: extraction"
        # Equal keypoint counts (the paper's protocol): COLMAP returns up to ~1.6x N.
        [[ "$method" == sift_cut && "$status" == ok ]] && { stage "$log" "$HDD" feature_cutter \
          --database_path "$db" --max_num_features "$MAXF" || status="failed: feature_cutter"; }
        t1=$(now); t_ext=$(elapsed "$t0" "$t1")
        [[ "$status" == ok ]] && { known_intrinsics "$log" "$db" || status="failed: set_intrinsics"; }
        # Matching and verification in one pass: timed as matching.
        [[ "$status" == ok ]] && { sift_match "$log" "$db" 0 || status="failed: matching"; }
        t2=$(now); t_match=$(elapsed "$t1" "$t2"); t_ver="(in matching)"
      elif [[ "$kind" == "hddnet" ]]; then
        # shellcheck disable=SC2086  # $EXTOPTS: "--option value ..." pairs, split on purpose
        stage "$log" "$HDD" feature_extractor --database_path "$db" --image_path "$imgs" \
          --image_list_path "$w/image_list.txt" --HDDNetExtraction.model_path "$MODEL" \
          --HDDNetExtraction.max_num_features "$MAXF" --HDDNetExtraction.max_image_size "$MAXSIZE" \
          --HDDNetExtraction.num_threads "$THREADS" --HDDNetExtraction.allow_untrained_model "$UNTRAINED" \
          --HDDNetExtraction.preset "$mpreset" $EXTOPTS \
          || status="failed: extraction"
        t1=$(now); t_ext=$(elapsed "$t0" "$t1")
        [[ "$status" == ok ]] && { known_intrinsics "$log" "$db" || status="failed: set_intrinsics"; }
        # Word-split on purpose: "--option value ..." pairs.
        # shellcheck disable=SC2086
        [[ "$status" == ok ]] && { stage "$log" "$HDD" "${PAIRING}_matcher" --database_path "$db" \
          --HDDNetMatching.num_threads "$THREADS" --skip_geometric_verification 1 $MATCHOPTS \
          || status="failed: matching"; }
        t2=$(now); t_match=$(elapsed "$t1" "$t2")
        [[ "$status" == ok ]] && { hddnet_verify "$log" "$db" 0 || status="failed: verification"; }
        t3=$(now); t_ver=$(elapsed "$t2" "$t3"); t2="$t3"
      else
        echo "ERROR: unknown method $method" >&2; exit 2
      fi
      if [[ "$status" == ok ]]; then
        run_mapper "$log" "$db" 0 "$w/sparse" || status="failed: $(mapper_failure "$log")"
        t4=$(now); t_map=$(elapsed "$t2" "$t4")
      fi
      gtarg=(); [[ -n "$gt" ]] && gtarg=(--ground_truth_path "$gt")
      if [[ "$status" == ok ]]; then
        analyse "$log" "$db" "$w/analysis.txt" "$w/model.json" || status="failed: model_analyzer"
      fi
      # The other seeds: the same features in a copy of the database, matched (SIFT: COLMAP's
      # CPU matcher gave other raw matches for the same features between runs; HDD-Net's
      # brute-force matches repeat, so they are kept) and verified anew (RANSAC's draws),
      # then mapped. One model alone cannot rank two methods whose errors differ by less
      # than their spread.
      for ((k = 1; k < SEEDS; ++k)); do
        [[ "$status" == ok ]] || break
        sdb="$w/database_seed$k.db"; slog="$w/pipeline_seed$k.log"
        clear="DELETE FROM two_view_geometries;"; [[ "$kind" == hddnet ]] || clear+=" DELETE FROM matches;"
        sqlite3 "$db" ".backup '$sdb'" && sqlite3 "$sdb" "$clear" \
          || { status="failed: database copy (seed $k)"; break; }
        if [[ "$kind" == hddnet ]]; then
          hddnet_verify "$slog" "$sdb" "$k" || { status="failed: verification (seed $k)"; break; }
        else
          sift_match "$slog" "$sdb" "$k" || { status="failed: verification (seed $k)"; break; }
        fi
        run_mapper "$slog" "$sdb" "$k" "$w/sparse_seed$k" || { status="failed: $(mapper_failure "$slog") (seed $k)"; break; }
        analyse "$slog" "$sdb" "$w/analysis_seed$k.txt" "$w/model_seed$k.json" \
          || status="failed: model_analyzer (seed $k)"
      done
    fi
    # The log's end before the pictures below add to it: what a failed stage printed.
    fail_tail=""; [[ -f "$log" ]] && fail_tail=$(tail -n 15 "$log")
    reg=""; pts=""; obs=""; tl=""; opi=""; rep=""; perr=""; rerr=""; ipairs=""; imatches=""
    if [[ -f "$db" ]]; then
      ipairs=$(sqlite3 "$db" "SELECT count(*) FROM two_view_geometries WHERE rows > 0;" 2>/dev/null || echo "")
      imatches=$(sqlite3 "$db" "SELECT coalesce(sum(rows), 0) FROM two_view_geometries WHERE rows > 0;" 2>/dev/null || echo "")
    fi
    if [[ "$status" == ok ]]; then
      a="$w/analysis.txt"
      reg=$(field "$a" "Registered images"); pts=$(field "$a" "Points"); obs=$(field "$a" "Observations")
      tl=$(field "$a" "Mean track length"); opi=$(field "$a" "Mean observations per image")
      rep=$(field "$a" "Mean reprojection error")
      if grep -q '^Median position error' "$a"; then
        perr=$(position_error "$a")
        rerr=$(field "$a" "Median rotation error")
      fi
    fi
    # Pictures a user checking a reconstruction looks at first: the pairs with the most and
    # the fewest verified inliers (draw_matches), and the first image's keypoints.
    if [[ -f "$db" && -n "$ipairs" ]]; then
      mkdir -p "$w/pictures"
      PICS+="- $sname / $method:"
      for order in DESC ASC; do
        row=$(sqlite3 -separator '|' "$db" "SELECT a.name, b.name, t.rows FROM two_view_geometries t JOIN images a ON a.image_id = t.pair_id / 2147483647 JOIN images b ON b.image_id = t.pair_id % 2147483647 ORDER BY t.rows $order, t.pair_id LIMIT 1;" 2>/dev/null || true)
        [[ -n "$row" ]] || continue
        IFS='|' read -r n1 n2 ninl <<< "$row"
        tag=$([[ $order == DESC ]] && echo most || echo fewest)
        if "$HDD" draw_matches --database_path "$db" --image_path "$imgs" --image_name1 "$n1" \
             --image_name2 "$n2" --output_path "$w/pictures/matches_$tag.png" >> "$log" 2>&1; then
          PICS+=" [$tag inliers: $n1 - $n2 ($ninl)]($sname/$method/pictures/matches_$tag.png)"
        fi
      done
      first=$(head -1 "$w/image_list.txt")
      if "$HDD" draw_keypoints --database_path "$db" --image_path "$imgs" --image_names "$first" \
           --output_path "$w/pictures/keypoints" >> "$log" 2>&1; then
        PICS+=" [keypoints of $first]($sname/$method/pictures/keypoints/$first.png)"
      fi
      PICS+=$'\n'
    fi
    label="$method"; [[ "$kind" == hddnet && "$UNTRAINED" == 1 ]] && label="$method (UNTRAINED model: smoke run)"
    models=""; outside=""
    if [[ -f "$log" ]]; then
      models=$(models_cell "$log")
      grep -q "^COLMAP's mapper found no good initial image pair" "$log" && models+="; no initial pair for the rest"
    fi
    [[ -n "$reg" ]] && outside=$((nimg - reg))
    # The whole SfM run's wall time, when every stage ran (issue 31: against SIFT's).
    t_total=""
    [[ "$status" == ok && -n "$t_map" ]] && t_total=$(awk -v a="$t_ext" -v b="$t_match" -v c="$t_ver" -v d="$t_map" \
      'BEGIN { printf "%.1f", a + b + (c ~ /^[0-9.]+$/ ? c : 0) + d }')
    printf "%s" "$t_total" > "$w/total_seconds"
    TIME_ROWS+="| $sname | $method | ${t_ext:--} | ${t_match:--} | ${t_ver:--} | ${t_map:--} | ${t_total:--} |"$'\n'
    ROWS+="| $sname | $label | $nimg | ${reg:--} | ${pts:--} | ${obs:--} | ${tl:--} | ${opi:--} | ${rep:--} | ${ipairs:--} | ${imatches:--} | ${perr:--} | ${rerr:--} | ${t_ext:--} | ${t_match:--} | ${t_ver:--} | ${t_map:--} | $status | ${models:--} | ${outside:--} |"$'\n'
    seeds_json=""
    if [[ "$SEEDS" -gt 1 && "$status" == ok ]]; then
      s_reg=(); s_pts=(); s_rep=(); s_perr=(); s_rerr=()
      for ((k = 0; k < SEEDS; ++k)); do
        a="$w/analysis_seed$k.txt"; j="$w/model_seed$k.json"
        [[ $k == 0 ]] && { a="$w/analysis.txt"; j="$w/model.json"; }
        s_reg+=("$(field "$a" "Registered images" || true)"); s_pts+=("$(field "$a" "Points" || true)")
        s_rep+=("$(field "$a" "Mean reprojection error" || true)")
        s_perr+=("$(position_error "$a" || true)"); s_rerr+=("$(field "$a" "Median rotation error" || true)")
        seeds_json+="${seeds_json:+, }{\"random_seed\": $k, \"model\": $(cat "$j")}"
      done
      row="| $sname | $method |"
      for v in "${s_reg[*]}" "${s_pts[*]}" "${s_rep[*]}" "${s_perr[*]}" "${s_rerr[*]}"; do
        # shellcheck disable=SC2086  # the values, split on purpose
        read -r med lo hi <<< "$(spread $v)"; row+=" $med ($lo - $hi) |"
      done
      SEED_ROWS+="$row"$'\n'
    fi
    model_json="null"; [[ -f "$w/model.json" ]] && model_json=$(cat "$w/model.json")
    entry="{\"scene\": \"$sname\", \"method\": \"$method\", \"status\": \"$status\", \"images\": $nimg,"
    entry+=" \"intrinsics\": \"$INTRINSICS\","
    entry+=" \"pairing\": \"$PAIRING\","
    entry+=" \"inlier_pairs\": ${ipairs:-null}, \"inlier_matches\": ${imatches:-null},"
    entry+=" \"seconds\": {\"extraction\": ${t_ext:-null}, \"matching\": ${t_match:-null}, \"verification\": $( [[ "$t_ver" =~ ^[0-9.]+$ ]] && echo "$t_ver" || echo null ), \"mapper\": ${t_map:-null}, \"total\": ${t_total:-null}},"
    entry+=" \"models\": $( [[ -f "$log" ]] && models_json "$log" || echo "[]" ), \"images_outside_largest\": ${outside:-null},"
    entry+=" \"model\": $model_json"
    [[ -n "$seeds_json" ]] && entry+=", \"mapper_seeds\": [$seeds_json]"
    entry+="}"
    JSON_ENTRIES+="${JSON_ENTRIES:+,$'\n'}$entry"
    printf "%s" "$ROWS" > "$w/row.md"; printf "%s" "$SEED_ROWS" > "$w/seed_row.md"
    printf "%s" "$TIME_ROWS" > "$w/time_row.md"
    printf "%s" "$PICS" > "$w/pictures.md"; printf "%s" "$JSON_ENTRIES" > "$w/entry.json"
    if [[ "$status" != ok && "$status" != skipped* ]]; then
      failure_section "$sname / $label: $status" "$sname/$method/pipeline.log" "$fail_tail" > "$w/failure.md"
    fi
    touch "$w/finished"
    write_report
  done
done

trap - EXIT
write_report
cat "$OUT/results.md"
# Exit status: 0 when any method completed; otherwise 1 and each method's status.
completed=0; reasons=""
for sname in $SNAMES; do
  for method in $METHODS; do
    if grep -q '| ok |' "$OUT/$sname/$method/row.md" 2>/dev/null; then completed=1
    else reasons+="${reasons:+; }$sname / $method: $(awk -F'|' '{ gsub(/^ +| +$/, "", $19); print $19; exit }' "$OUT/$sname/$method/row.md" 2>/dev/null)"; fi
  done
done
if [[ $completed == 0 ]]; then echo "ERROR: no method completed ($reasons)" >&2; exit 1; fi
