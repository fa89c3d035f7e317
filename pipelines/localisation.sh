#!/usr/bin/env bash
# Visual localisation against a reference model of known poses (the HDD-Net paper's
# Aachen Day-Night experiment, Table 4), for HDD-Net and COLMAP SIFT in the same run:
# extraction (8000 keypoints, as the paper), pairs, matching with COLMAP's verification,
# triangulation of the reference model with its poses fixed, localisation of the queries,
# and -- when the queries' true poses are given -- evaluation.
#
# Usage, with the benchmark's files (Aachen Day-Night v1.0 layout):
#   pipelines/localisation.sh --output_path OUT --image_path DATA/images/images_upright
#       --reference_path DATA/3D-models/aachen_cvpr2018_db.nvm
#       --intrinsics_path DATA/3D-models/database_intrinsics.txt
#       --query_list_path DATA/queries/night_time_queries_with_intrinsics.txt
#       [--pairs_path DATA/image_pairs_to_match.txt] [--database_template DATA/database.db]
#       [--ground_truth_path QUERY_POSES]
# or with a multi-view dataset whose cameras are known (every k-th view a query):
#   pipelines/localisation.sh --output_path OUT --image_path ../shared/data/templeRing
#       --ground_truth_cameras ../shared/data/templeRing/templeR_par.txt [--query_every 3]
# Options: [--methods "sift hddnet"] [--max_num_features 8000] [--num_neighbors 20]
#       [--build_path build] [--model_path M] [--preset default] [--num_threads N]
#       [--max_error 12] [--scene NAME] [--allow_untrained_model 0|1]
#       [--extraction_options "--HDDNetExtraction.cross_level_radius 2 ..."]  (HDD-Net extractor)
#
# Pairs: --pairs_path (e.g. Aachen's image_pairs_to_match.txt) is matched as given;
# without it, reference pairs are the --num_neighbors most covisible images of an NVM
# reference model with points (Aachen's), else, like query pairs, the top --num_neighbors
# by VLAD of the HDD-Net descriptors (both methods match the same pairs). Methods: hddnet =
# hddnet_colmap extraction + matching + point_triangulator + the native localizer;
# sift = the workshop's path (colmap feature_extractor, matches_importer, point_triangulator,
# image_registrator with --Mapper.ba_refine_* 0); sift_native = SIFT's database and model
# localised by the native localizer (the same inputs as image_registrator: the time per
# query compares the two). Writes OUT/<scene>/results.md, OUT/<scene>/results.json and
# OUT/<scene>/<method>/ (database, models, poses, logs); <scene>: --scene, else the
# --image_path folder's name.
set -euo pipefail

OUT=""; IMAGES=""; REF=""; INTR=""; QUERIES=""; PAIRS=""; TEMPLATE=""; GT=""; GTCAMS=""
QEVERY=3; METHODS="sift hddnet"; MAXF=8000; NN=20; BUILD="build"; MODEL=""; PRESET=default
THREADS=$(nproc); MAXERR=12; SCENE=""; UNTRAINED=0; EXTOPTS=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --output_path) OUT="$2"; shift 2 ;;
    --image_path) IMAGES="$2"; shift 2 ;;
    --reference_path) REF="$2"; shift 2 ;;
    --intrinsics_path) INTR="$2"; shift 2 ;;
    --query_list_path) QUERIES="$2"; shift 2 ;;
    --pairs_path) PAIRS="$2"; shift 2 ;;
    --database_template) TEMPLATE="$2"; shift 2 ;;
    --ground_truth_path) GT="$2"; shift 2 ;;
    --ground_truth_cameras) GTCAMS="$2"; shift 2 ;;
    --query_every) QEVERY="$2"; shift 2 ;;
    --methods) METHODS="$2"; shift 2 ;;
    --max_num_features) MAXF="$2"; shift 2 ;;
    --num_neighbors) NN="$2"; shift 2 ;;
    --build_path) BUILD="$2"; shift 2 ;;
    --model_path) MODEL="$2"; shift 2 ;;
    --preset) PRESET="$2"; shift 2 ;;
    --num_threads) THREADS="$2"; shift 2 ;;
    --max_error) MAXERR="$2"; shift 2 ;;
    --scene) SCENE="$2"; shift 2 ;;
    --allow_untrained_model) UNTRAINED="$2"; shift 2 ;;
    --extraction_options) EXTOPTS="$2"; shift 2 ;;
    -h|--help) sed -n '2,33p' "$0"; exit 0 ;;
    *) echo "ERROR: unknown option $1 (see $0 -h)" >&2; exit 2 ;;
  esac
done
[[ -n "$OUT" && -n "$IMAGES" ]] || { echo "ERROR: --output_path and --image_path are required" >&2; exit 2; }
[[ -n "$GTCAMS" || ( -n "$REF" && -n "$QUERIES" ) ]] || {
  echo "ERROR: give --reference_path and --query_list_path (benchmark files) or --ground_truth_cameras" >&2; exit 2; }
HDD="$BUILD/colmap_plugin/hddnet_colmap"
COLMAP="${HDDNET_COLMAP_EXECUTABLE:-colmap}"
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
[[ -n "$MODEL" ]] || MODEL="$ROOT/models/hddnet_default.hddnet"
command -v "$COLMAP" >/dev/null || { echo "ERROR: colmap not found" >&2; exit 1; }
[[ -x "$HDD" ]] || { echo "ERROR: $HDD not built (cmake --build $BUILD --target hddnet_colmap)" >&2; exit 1; }
[[ -d "$IMAGES" ]] || { echo "ERROR: image folder $IMAGES does not exist" >&2; exit 1; }
IMAGES="$(cd "$IMAGES" && pwd)"
[[ -n "$SCENE" ]] || SCENE="$(basename "$IMAGES")"
mkdir -p "$OUT/$SCENE"
OUT="$(cd "$OUT" && pwd)"
W="$OUT/$SCENE"; LOG="$W/pipeline.log"; : > "$LOG"

# shellcheck source=common.sh
source "$(dirname "$0")/common.sh"

# A multi-view dataset becomes a benchmark in Aachen's layout first.
if [[ -n "$GTCAMS" ]]; then
  stage "$LOG" "$HDD" localization_split --ground_truth_path "$GTCAMS" --image_path "$IMAGES" \
    --output_path "$W/split" --query_every "$QEVERY"
  REF="$W/split/reference.nvm"; INTR="$W/split/database_intrinsics.txt"
  QUERIES="$W/split/queries_with_intrinsics.txt"; GT="$W/split/queries_ground_truth.txt"
fi
INTR_ARGS=(); [[ -n "$INTR" ]] && INTR_ARGS=(--intrinsics_path "$INTR")
# Reference names: the intrinsics list's, or the model's images.
if [[ -n "$INTR" ]]; then awk '!/^#/ && NF {print $1}' "$INTR" > "$W/references.txt"
else  # a COLMAP model folder: its images.txt (a binary model converted first)
  ref_txt="$REF"
  if [[ ! -f "$REF/images.txt" ]]; then
    ref_txt="$W/reference_txt"; mkdir -p "$ref_txt"
    stage "$LOG" "$COLMAP" model_converter --input_path "$REF" --output_path "$ref_txt" --output_type TXT
  fi
  awk '!/^#/ {n++; if (n % 2 == 1 && NF) print $10}' "$ref_txt/images.txt" > "$W/references.txt"
fi
awk '!/^#/ && NF {print $1}' "$QUERIES" > "$W/queries.txt"
cat "$W/references.txt" "$W/queries.txt" | sort -u > "$W/image_list.txt"
nref=$(wc -l < "$W/references.txt"); nq=$(wc -l < "$W/queries.txt")
echo "== $SCENE: $nref reference images, $nq queries"

# One database per method, from the benchmark's template when there is one (copied:
# the template is never written).
new_database() {
  rm -f "$1"
  if [[ -n "$TEMPLATE" ]]; then cp "$TEMPLATE" "$1"; fi
}
# Query poses of a COLMAP model (images.txt after model_converter) as a pose file.
model_poses() {
  awk 'NR == FNR { q[$1] = 1; next } !/^#/ { n++; if (n % 2 == 1 && ($10 in q)) print $10, $2, $3, $4, $5, $6, $7, $8 }' \
    "$W/queries.txt" "$1/images.txt" > "$2"
}
evaluate() {  # poses, reference model, json
  if [[ -n "$GT" ]]; then
    stage "$LOG" "$HDD" localization_evaluator --poses_path "$1" --ground_truth_path "$GT" \
      --reference_path "$2" --output_json "$3"
  fi
}

ROWS=""; JSON=""
add_row() {  # method localiser t_ext t_match t_tri t_loc poses model eval_json status
  local method="$1" loc="$2" text="$3" tmatch="$4" ttri="$5" tloc="$6" poses="$7" model="$8" ej="$9" status="${10}"
  local localised="" pts="" within="" scaled="" medp="" medr="" perq=""
  if [[ -f "$poses" ]]; then
    if [[ "$loc" == native ]]; then localised=$(grep -c $'\tlocalized\t' "$poses.report.tsv" || true)
    else localised=$(wc -l < "$poses"); fi
    perq=$(awk -v t="$tloc" -v n="$nq" 'BEGIN { printf "%.0f", 1000 * t / n }')
  fi
  [[ -f "$model/analysis.log" ]] && pts=$(grep -m1 "^Points:" "$model/analysis.log" | awk '{print $2}')
  if [[ -f "$ej" ]]; then
    read -r within scaled medp medr < <(python3 - "$ej" <<'EOF'
import json, sys
e = json.load(open(sys.argv[1]))
f = lambda v: "-" if v is None else "%.1f" % v
w = " / ".join(f(t["percent"]) for t in e["within"])
s = " / ".join(f(t["percent"]) for t in e["within_scaled"]) or "-"
g = lambda v: "-" if v is None else "%.4g" % v
print(w.replace(" ", ""), s.replace(" ", ""), g(e["median_position_error"]), g(e["median_rotation_error_deg"]))
EOF
)
  fi
  ROWS+="| $SCENE | $method | $loc | $nq | ${localised:--} | ${within:--} | ${scaled:--} | ${medp:--} | ${medr:--} | ${pts:--} | ${text:--} | ${tmatch:--} | ${ttri:--} | ${tloc:--} | ${perq:--} | $status |"$'\n'
  JSON+="${JSON:+,$'\n'}  {\"scene\": \"$SCENE\", \"method\": \"$method\", \"localiser\": \"$loc\", \"queries\": $nq, \"localised\": ${localised:-null}, \"reference_points\": ${pts:-null}, \"seconds\": {\"extraction\": ${text:-null}, \"matching\": ${tmatch:-null}, \"triangulation\": ${ttri:-null}, \"localisation\": ${tloc:-null}}, \"status\": \"$status\", \"evaluation\": $( [[ -f "$ej" ]] && cat "$ej" || echo null )}"
}

triangulate() {  # db model_dir
  stage "$LOG" "$HDD" point_triangulator --database_path "$1" --image_path "$IMAGES" --reference_path "$REF" \
    "${INTR_ARGS[@]}" --output_path "$2"
  "$COLMAP" model_analyzer --path "$2" > "$2/analysis.log" 2>&1 || true
}

# The first query beside the reference image it shares the most verified inliers with
# (draw_matches), and its keypoints: what a user checking a failed query looks at first.
PICS=""
draw_pictures() {  # method db method_dir
  local q row n1 n2 ninl rel
  q=$(awk 'NF && $1 !~ /^#/ { print $1; exit }' "$QUERIES")
  [[ -n "$q" && -f "$2" ]] || return 0
  mkdir -p "$3/pictures"
  rel="${3#"$W"/}/pictures"
  PICS+="- $1:"
  row=$(sqlite3 -separator '|' "$2" "SELECT a.name, b.name, t.rows FROM two_view_geometries t JOIN images a ON a.image_id = t.pair_id / 2147483647 JOIN images b ON b.image_id = t.pair_id % 2147483647 WHERE a.name = '${q//\'/\'\'}' OR b.name = '${q//\'/\'\'}' ORDER BY t.rows DESC, t.pair_id LIMIT 1;" 2>/dev/null || true)
  if [[ -n "$row" ]]; then
    IFS='|' read -r n1 n2 ninl <<< "$row"
    "$HDD" draw_matches --database_path "$2" --image_path "$IMAGES" --image_name1 "$n1" --image_name2 "$n2" \
      --output_path "$3/pictures/query_matches.png" >> "$LOG" 2>&1 &&
      PICS+=" [query $q with its best reference ($n1 - $n2, $ninl inliers)]($rel/query_matches.png)"
  fi
  "$HDD" draw_keypoints --database_path "$2" --image_path "$IMAGES" --image_names "$q" \
    --output_path "$3/pictures/keypoints" >> "$LOG" 2>&1 &&
    PICS+=" [keypoints of $q]($rel/keypoints/$q.png)"
  PICS+=$'\n'
}

HDB="$W/hddnet/database.db"; SDB="$W/sift/database.db"
if [[ " $METHODS " == *" hddnet "* ]]; then
  m="$W/hddnet"; rm -rf "$m"; mkdir -p "$m"; status=ok
  if [[ ! -f "$MODEL" ]]; then status="skipped: no trained model at $MODEL"; echo "   $status"
  else
    new_database "$HDB"
    label=""; [[ "$UNTRAINED" == 1 ]] && label=" (UNTRAINED)"
    t0=$(now)
    # shellcheck disable=SC2086  # $EXTOPTS: "--option value ..." pairs, split on purpose
    stage "$LOG" "$HDD" feature_extractor --database_path "$HDB" --image_path "$IMAGES" \
      --image_list_path "$W/image_list.txt" --HDDNetExtraction.model_path "$MODEL" \
      --HDDNetExtraction.preset "$PRESET" $EXTOPTS --HDDNetExtraction.max_num_features "$MAXF" \
      --HDDNetExtraction.num_threads "$THREADS" --HDDNetExtraction.allow_untrained_model "$UNTRAINED"
    t1=$(now)
    if [[ -n "$PAIRS" ]]; then cp "$PAIRS" "$W/pairs.txt"
    else
      # Reference pairs: covisibility in the reference model where it has points (Aachen's
      # NVM, as hloc's covis pairs), else retrieval.
      rm -f "$W/pairs_reference.txt"
      if [[ "$REF" == *.nvm ]]; then
        stage "$LOG" "$HDD" pairs_from_covisibility --model_path "$REF" \
          --output_path "$W/pairs_reference.txt" --num_matched "$NN"
      fi
      if [[ ! -s "$W/pairs_reference.txt" ]]; then
        stage "$LOG" "$HDD" pairs_from_retrieval --database_path "$HDB" --query_list_path "$W/references.txt" \
          --reference_list_path "$W/references.txt" --output_path "$W/pairs_reference.txt" \
          --RetrievalMatching.num_neighbors "$NN"
      fi
      stage "$LOG" "$HDD" pairs_from_retrieval --database_path "$HDB" --query_list_path "$W/queries.txt" \
        --reference_list_path "$W/references.txt" --output_path "$W/pairs_query.txt" \
        --RetrievalMatching.num_neighbors "$NN"
      cat "$W/pairs_reference.txt" "$W/pairs_query.txt" > "$W/pairs.txt"
    fi
    stage "$LOG" "$HDD" matches_importer --database_path "$HDB" --match_list_path "$W/pairs.txt" \
      --HDDNetMatching.num_threads "$THREADS"
    t2=$(now)
    triangulate "$HDB" "$m/reference_model"
    t3=$(now)
    stage "$LOG" "$HDD" localizer --database_path "$HDB" --reference_path "$m/reference_model" \
      --query_list_path "$QUERIES" --pairs_path "$W/pairs.txt" --output_path "$m/poses.txt" \
      --Localizer.num_threads "$THREADS" --Localizer.max_error "$MAXERR"
    t4=$(now)
    evaluate "$m/poses.txt" "$m/reference_model" "$m/evaluation.json"
    draw_pictures "hddnet$label" "$HDB" "$m"
    add_row "hddnet$label" native "$(elapsed $t0 $t1)" "$(elapsed $t1 $t2)" "$(elapsed $t2 $t3)" \
      "$(elapsed $t3 $t4)" "$m/poses.txt" "$m/reference_model" "$m/evaluation.json" "$status"
  fi
fi

if [[ " $METHODS " == *" sift "* ]]; then
  m="$W/sift"; rm -rf "$m"; mkdir -p "$m"
  new_database "$SDB"
  t0=$(now)
  stage "$LOG" "$COLMAP" feature_extractor --database_path "$SDB" --image_path "$IMAGES" \
    --image_list_path "$W/image_list.txt" --SiftExtraction.use_gpu 0 \
    --SiftExtraction.max_num_features "$MAXF" --SiftExtraction.num_threads "$THREADS"
  t1=$(now)
  if [[ ! -f "$W/pairs.txt" ]]; then  # no benchmark list and no HDD-Net run: all pairs
    awk 'NR == FNR { r[++n] = $1; next } { for (i = 1; i <= n; ++i) if (r[i] != $1) print $1, r[i] }' \
      "$W/references.txt" <(cat "$W/references.txt" "$W/queries.txt") |
      awk '{ k = ($1 < $2) ? $1 " " $2 : $2 " " $1; if (!(k in s)) { s[k] = 1; print } }' > "$W/pairs.txt"
  fi
  # The queries' intrinsics are known: image_registrator must not estimate a focal length.
  stage "$LOG" "$HDD" set_intrinsics --database_path "$SDB" --intrinsics_path "$QUERIES"
  stage "$LOG" "$COLMAP" matches_importer --database_path "$SDB" --match_list_path "$W/pairs.txt" \
    --match_type pairs --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$THREADS"
  t2=$(now)
  triangulate "$SDB" "$m/reference_model"
  t3=$(now)
  mkdir -p "$m/final" "$m/final_txt"
  stage "$LOG" "$COLMAP" image_registrator --database_path "$SDB" --input_path "$m/reference_model" \
    --output_path "$m/final" --Mapper.ba_refine_focal_length 0 \
    --Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0 \
    --Mapper.abs_pose_max_error "$MAXERR" --Mapper.num_threads "$THREADS"
  t4=$(now)
  stage "$LOG" "$COLMAP" model_converter --input_path "$m/final" --output_path "$m/final_txt" --output_type TXT
  model_poses "$m/final_txt" "$m/poses.txt"
  evaluate "$m/poses.txt" "$m/reference_model" "$m/evaluation.json"
  draw_pictures sift "$SDB" "$m"
  add_row sift image_registrator "$(elapsed $t0 $t1)" "$(elapsed $t1 $t2)" "$(elapsed $t2 $t3)" \
    "$(elapsed $t3 $t4)" "$m/poses.txt" "$m/reference_model" "$m/evaluation.json" ok
  # The same database and model, localised natively: the localiser benchmark.
  t3=$(now)
  stage "$LOG" "$HDD" localizer --database_path "$SDB" --reference_path "$m/reference_model" \
    --query_list_path "$QUERIES" --pairs_path "$W/pairs.txt" --output_path "$m/poses_native.txt" \
    --Localizer.num_threads "$THREADS" --Localizer.max_error "$MAXERR" --Localizer.match_source verified
  t4=$(now)
  evaluate "$m/poses_native.txt" "$m/reference_model" "$m/evaluation_native.json"
  add_row sift native "" "" "" "$(elapsed $t3 $t4)" "$m/poses_native.txt" "$m/reference_model" \
    "$m/evaluation_native.json" ok
fi

{
  echo "# Visual localisation: results"
  echo
  echo "Date: $(date -u +%Y-%m-%dT%H:%M:%SZ); $("$COLMAP" help 2>/dev/null | head -1); hddnet model: $MODEL, preset $PRESET${EXTOPTS:+, extraction options \"$EXTOPTS\"}; $MAXF keypoints; $THREADS threads; RANSAC threshold $MAXERR px"
  echo
  echo "| scene | method | localiser | queries | localised | % within (0.5, 2°) / (1, 5°) / (5, 10°) | % within scaled (0.5 %, 2°) / (1 %, 5°) / (5 %, 10°) | median position error | median rotation error (°) | reference points | extraction (s) | matching (s) | triangulation (s) | localisation (s) | per query (ms) | status |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
  printf "%s" "$ROWS"
  echo
  echo "Thresholds in ground-truth units (metres for Aachen and Strecha); scaled thresholds are fractions"
  echo "of the reference model's median camera-to-point distance. A query without a pose counts as a"
  echo "failure. The native localiser gives every query a pose (a fallback is the best-matching reference"
  echo "image's pose); image_registrator drops the queries it cannot register. Times are wall-clock seconds."
  if [[ -n "$PICS" ]]; then
    echo
    echo "## Pictures"
    echo
    echo "Verified inlier matches in one colour, raw matches that failed verification in another."
    echo
    printf "%s" "$PICS"
  fi
} > "$W/results.md"
printf '[\n%s\n]\n' "$JSON" > "$W/results.json"
cat "$W/results.md"
