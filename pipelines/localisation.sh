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
#       [--max_error 12] [--scene NAME] [--allow_untrained_model 0|1] [--resume 1|0]
#       [--extraction_options "--HDDNetExtraction.cross_level_radius 2 ..."]  (HDD-Net extractor)
#
# Pairs: --pairs_path (e.g. Aachen's image_pairs_to_match.txt) is matched as given;
# without it, reference pairs are the --num_neighbors most covisible images of an NVM
# reference model with points (Aachen's), else, like query pairs, the top --num_neighbors
# by VLAD of the HDD-Net descriptors (both methods match the same pairs). Methods: hddnet =
# hddnet_colmap extraction + matching + point_triangulator + the native localizer;
# sift = the workshop's path (colmap feature_extractor, matches_importer, point_triangulator,
# image_registrator with --Mapper.ba_refine_* 0), and in a second row SIFT's database and
# model localised by the native localizer (the same inputs as image_registrator: the time
# per query compares the two). Writes OUT/<scene>/results.md, OUT/<scene>/results.json and
# OUT/<scene>/<method>/ (database, models, poses, logs); <scene>: --scene, else the
# --image_path folder's name.
#
# Partial data is reported, not fatal: images without keypoints, pairs without verified
# matches, reference images the triangulator left without 2D points (the native localiser
# skips them) and queries not localised are counted and named per method. A method whose
# stage fails gets its rows with "failed: <stage>" and the end of its log; the other methods
# go on. The report is rewritten after every method and on every exit (an error, Ctrl-C,
# SIGTERM). Exit status 0 when any method completed, 1 (with the reasons) when none did.
# Resume: a rerun with the same options keeps the methods an earlier run completed (their
# rows as they were) and redoes the rest, so a killed run's rerun ends with the report of an
# uninterrupted one; --resume 0 redoes every method.
set -euo pipefail

OUT=""; IMAGES=""; REF=""; INTR=""; QUERIES=""; PAIRS=""; TEMPLATE=""; GT=""; GTCAMS=""
QEVERY=3; METHODS="sift hddnet"; MAXF=8000; NN=20; BUILD="build"; MODEL=""; PRESET=default
THREADS=$(nproc); MAXERR=12; SCENE=""; UNTRAINED=0; EXTOPTS=""; RESUME=1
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
    --resume) RESUME="$2"; shift 2 ;;
    -h|--help) awk 'NR > 1 && /^set -euo/ { exit } NR > 1' "$0"; exit 0 ;;  # the header
    *) echo "ERROR: unknown option $1 (see $0 -h)" >&2; exit 2 ;;
  esac
done
[[ -n "$OUT" && -n "$IMAGES" ]] || { echo "ERROR: --output_path and --image_path are required" >&2; exit 2; }
[[ "$RESUME" == 0 || "$RESUME" == 1 ]] || { echo "ERROR: --resume must be 0 or 1, got '$RESUME'" >&2; exit 2; }
for method in $METHODS; do
  [[ "$method" == hddnet || "$method" == sift ]] || {
    echo "ERROR: unknown method '$method' in --methods (hddnet, sift)" >&2; exit 2; }
done
# HDD-Net first, whatever the order given: its retrieval pairs are the ones both methods match.
ordered=""; for method in hddnet sift; do [[ " $METHODS " == *" $method "* ]] && ordered+=" $method"; done
METHODS="${ordered# }"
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
evaluate() {  # poses, reference model, json, log
  [[ -z "$GT" ]] || stage "$4" "$HDD" localization_evaluator --poses_path "$1" --ground_truth_path "$GT" \
    --reference_path "$2" --output_json "$3"
}

# Every row of the report is (method, localiser). A method's rows, pictures and partial-data
# lines live in its folder (rows.md, rows.json, pictures.md, partial.md, failure.md), with
# `finished` once it has run to its end (ok or not): the report is assembled from them, so
# it can be written at any moment and a resumed run keeps finished methods as they were.
localisers() { [[ "$1" == hddnet ]] && echo native || echo "image_registrator native"; }
add_row() {  # method_dir label localiser t_ext t_match t_tri t_loc poses model eval_json status
  local md="$1" method="$2" loc="$3" text="$4" tmatch="$5" ttri="$6" tloc="$7" poses="$8" model="$9"
  local ej="${10}" status="${11}"
  local localised="" pts="" within="" scaled="" medp="" medr="" perq=""
  if [[ -f "$poses" ]]; then
    if [[ "$loc" == native ]]; then localised=$(grep -c $'\tlocalized\t' "$poses.report.tsv" || true)
    else localised=$(wc -l < "$poses"); fi
    [[ -n "$tloc" ]] && perq=$(awk -v t="$tloc" -v n="$nq" 'BEGIN { printf "%.0f", 1000 * t / n }')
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
  echo "| $SCENE | $method | $loc | $nq | ${localised:--} | ${within:--} | ${scaled:--} | ${medp:--} | ${medr:--} | ${pts:--} | ${text:--} | ${tmatch:--} | ${ttri:--} | ${tloc:--} | ${perq:--} | $status |" >> "$md/rows.md"
  [[ -s "$md/rows.json" ]] && printf ',\n' >> "$md/rows.json"
  printf '%s' "  {\"scene\": \"$SCENE\", \"method\": \"$method\", \"localiser\": \"$loc\", \"queries\": $nq, \"localised\": ${localised:-null}, \"reference_points\": ${pts:-null}, \"seconds\": {\"extraction\": ${text:-null}, \"matching\": ${tmatch:-null}, \"triangulation\": ${ttri:-null}, \"localisation\": ${tloc:-null}}, \"status\": \"$status\", \"partial_data\": $(partial_json "$md" "$loc"), \"evaluation\": $( [[ -f "$ej" ]] && cat "$ej" || echo null )}" >> "$md/rows.json"
}

# Partial data of a method: from its database, pairs and reference model, and the native
# localiser's report. Writes partial.md (counts and names) and partial.env (counts).
partial_data() {  # method_dir label database pairs reference_model
  local md="$1" label="$2" db="$3" pairs="$4" model="$5" nokp="" npairs=0 nver="" noref="" f
  local c_nokp c_noref c_nover=""
  # The counts from the database, pairs and model, once per method (run_sift calls this
  # again after its native localiser: only the report lines below change).
  if [[ ! -f "$md/partial.head" ]]; then
    if [[ -f "$db" ]]; then
      nokp=$(sqlite3 "$db" "SELECT i.name FROM images i LEFT JOIN keypoints k ON k.image_id = i.image_id WHERE k.rows IS NULL OR k.rows = 0 ORDER BY i.name;" 2>/dev/null || true)
      nver=$(sqlite3 "$db" "SELECT count(*) FROM two_view_geometries WHERE rows > 0;" 2>/dev/null || true)
    fi
    [[ -f "$pairs" ]] && npairs=$(awk 'NF >= 2 && $1 !~ /^#/ { k = ($1 < $2) ? $1 " " $2 : $2 " " $1; if (!(k in s)) { s[k] = 1; n++ } } END { print n + 0 }' "$pairs")
    if [[ -f "$model/images.bin" || -f "$model/images.txt" ]]; then
      mkdir -p "$md/reference_model_txt"
      if "$COLMAP" model_converter --input_path "$model" --output_path "$md/reference_model_txt" \
           --output_type TXT >> "$md/pipeline.log" 2>&1; then
        # images.txt: two lines per image, the second its 2D points (empty: none).
        noref=$(awk '!/^#/ { n++; if (n % 2 == 1) name = $10; else if (NF == 0) print name }' \
          "$md/reference_model_txt/images.txt" | sort)
      fi
    fi
    c_nokp=$(printf '%s' "$nokp" | grep -c . || true); c_noref=$(printf '%s' "$noref" | grep -c . || true)
    [[ -n "$nver" && "$npairs" -gt 0 ]] && c_nover=$((npairs - nver))
    echo "nokp=$c_nokp noref=$c_noref npairs=$npairs nover=${c_nover:-null}" > "$md/partial.env"
    names() { printf '%s\n' "$1" | head -20 | paste -sd ',' | sed 's/,/, /g'; }
    echo "- $label: images without keypoints: $c_nokp${nokp:+ ($(names "$nokp"))}; reference images without 2D points: $c_noref${noref:+ ($(names "$noref"))}; pairs without verified matches: ${c_nover:--} of $npairs" > "$md/partial.head"
  fi
  cp "$md/partial.head" "$md/partial.md"
  # image_registrator drops the queries it cannot register: those missing from its poses.
  if [[ -f "$md/poses.txt" && ! -f "$md/poses.txt.report.tsv" ]]; then
    awk 'NR == FNR { p[$1] = 1; next } !($1 in p) { q = q (q ? ", " : "") $1; n++ }
      END { if (n) printf "  - not registered by image_registrator: %d (%s)\n", n, q }' \
      "$md/poses.txt" "$W/queries.txt" >> "$md/partial.md"
  fi
  for f in "$md"/poses.txt.report.tsv "$md"/poses_native.txt.report.tsv; do
    [[ -f "$f" ]] || continue
    awk -F'\t' '/^# skipped_reference/ { n++; s = s (s ? ", " : "") $2 }
      END { if (n) printf "  - skipped by the native localiser: %d paired reference image(s) (%s)\n", n, s }' "$f" >> "$md/partial.md"
    awk -F'\t' '!/^#/ && $2 != "localized" { q = q (q ? "; " : "") $1 " (" $11 ")"; n++ }
      END { if (n) printf "  - not localised by the native localiser: %d (%s)\n", n, q }' "$f" >> "$md/partial.md"
  done
}
partial_json() {  # method_dir localiser
  local nokp=null noref=null npairs=null nover=null nskip=null f
  [[ -f "$1/partial.env" ]] && eval "$(cat "$1/partial.env")"
  f="$1/poses.txt.report.tsv"; [[ -f "$1/poses_native.txt.report.tsv" ]] && f="$1/poses_native.txt.report.tsv"
  [[ "$2" == native && -f "$f" ]] && nskip=$(grep -c '^# skipped_reference' "$f" || true)
  echo "{\"images_without_keypoints\": $nokp, \"reference_images_without_points\": $noref, \"pairs\": $npairs, \"pairs_without_verified_matches\": $nover, \"references_skipped_by_localiser\": $nskip}"
}

triangulate() {  # log db model_dir
  stage "$1" "$HDD" point_triangulator --database_path "$2" --image_path "$IMAGES" --reference_path "$REF" \
    "${INTR_ARGS[@]}" --output_path "$3" || return 1
  "$COLMAP" model_analyzer --path "$3" > "$3/analysis.log" 2>&1 || true
}

# The first query beside the reference image it shares the most verified inliers with
# (draw_matches), and its keypoints: what a user checking a failed query looks at first.
draw_pictures() {  # label db method_dir
  local q row n1 n2 ninl rel pics
  q=$(awk 'NF && $1 !~ /^#/ { print $1; exit }' "$QUERIES")
  [[ -n "$q" && -f "$2" ]] || return 0
  mkdir -p "$3/pictures"
  rel="${3#"$W"/}/pictures"
  pics="- $1:"
  row=$(sqlite3 -separator '|' "$2" "SELECT a.name, b.name, t.rows FROM two_view_geometries t JOIN images a ON a.image_id = t.pair_id / 2147483647 JOIN images b ON b.image_id = t.pair_id % 2147483647 WHERE a.name = '${q//\'/\'\'}' OR b.name = '${q//\'/\'\'}' ORDER BY t.rows DESC, t.pair_id LIMIT 1;" 2>/dev/null || true)
  if [[ -n "$row" ]]; then
    IFS='|' read -r n1 n2 ninl <<< "$row"
    "$HDD" draw_matches --database_path "$2" --image_path "$IMAGES" --image_name1 "$n1" --image_name2 "$n2" \
      --output_path "$3/pictures/query_matches.png" >> "$3/pipeline.log" 2>&1 &&
      pics+=" [query $q with its best reference ($n1 - $n2, $ninl inliers)]($rel/query_matches.png)"
  fi
  "$HDD" draw_keypoints --database_path "$2" --image_path "$IMAGES" --image_names "$q" \
    --output_path "$3/pictures/keypoints" >> "$3/pipeline.log" 2>&1 &&
    pics+=" [keypoints of $q]($rel/keypoints/$q.png)"
  echo "$pics" >> "$3/pictures.md"
}

# A stage failed: FAILED names it for the method's rows.
FAILED=""
failed() { FAILED="$1"; return 1; }

HDB="$W/hddnet/database.db"; SDB="$W/sift/database.db"
TEXT=""; TMATCH=""; TTRI=""  # the running method's stage times (a failure row keeps them)
run_hddnet() {  # method_dir label
  local m="$1" label="$2" log="$1/pipeline.log" t0 t1 t2 t3 t4
  new_database "$HDB"
  t0=$(now)
  # shellcheck disable=SC2086  # $EXTOPTS: "--option value ..." pairs, split on purpose
  stage "$log" "$HDD" feature_extractor --database_path "$HDB" --image_path "$IMAGES" \
    --image_list_path "$W/image_list.txt" --HDDNetExtraction.model_path "$MODEL" \
    --HDDNetExtraction.preset "$PRESET" $EXTOPTS --HDDNetExtraction.max_num_features "$MAXF" \
    --HDDNetExtraction.num_threads "$THREADS" --HDDNetExtraction.allow_untrained_model "$UNTRAINED" \
    || failed extraction || return 1
  t1=$(now); TEXT=$(elapsed "$t0" "$t1")
  if [[ -n "$PAIRS" ]]; then cp "$PAIRS" "$W/pairs.txt"
  else
    # Reference pairs: covisibility in the reference model where it has points (Aachen's
    # NVM, as hloc's covis pairs), else retrieval.
    rm -f "$W/pairs.txt" "$W/pairs_reference.txt" "$W/pairs_query.txt"
    if [[ "$REF" == *.nvm ]]; then
      stage "$log" "$HDD" pairs_from_covisibility --model_path "$REF" \
        --output_path "$W/pairs_reference.txt" --num_matched "$NN" || failed pairs || return 1
    fi
    if [[ ! -s "$W/pairs_reference.txt" ]]; then
      stage "$log" "$HDD" pairs_from_retrieval --database_path "$HDB" --query_list_path "$W/references.txt" \
        --reference_list_path "$W/references.txt" --output_path "$W/pairs_reference.txt" \
        --RetrievalMatching.num_neighbors "$NN" || failed pairs || return 1
    fi
    stage "$log" "$HDD" pairs_from_retrieval --database_path "$HDB" --query_list_path "$W/queries.txt" \
      --reference_list_path "$W/references.txt" --output_path "$W/pairs_query.txt" \
      --RetrievalMatching.num_neighbors "$NN" || failed pairs || return 1
    cat "$W/pairs_reference.txt" "$W/pairs_query.txt" > "$W/pairs.txt.tmp" && mv "$W/pairs.txt.tmp" "$W/pairs.txt"
  fi
  stage "$log" "$HDD" matches_importer --database_path "$HDB" --match_list_path "$W/pairs.txt" \
    --HDDNetMatching.num_threads "$THREADS" || failed matching || return 1
  t2=$(now); TMATCH=$(elapsed "$t1" "$t2")
  triangulate "$log" "$HDB" "$m/reference_model" || failed triangulation || return 1
  t3=$(now); TTRI=$(elapsed "$t2" "$t3")
  stage "$log" "$HDD" localizer --database_path "$HDB" --reference_path "$m/reference_model" \
    --query_list_path "$QUERIES" --pairs_path "$W/pairs.txt" --output_path "$m/poses.txt" \
    --Localizer.num_threads "$THREADS" --Localizer.max_error "$MAXERR" || failed localisation || return 1
  t4=$(now)
  evaluate "$m/poses.txt" "$m/reference_model" "$m/evaluation.json" "$log" || failed evaluation || return 1
  draw_pictures "$label" "$HDB" "$m"
  partial_data "$m" "$label" "$HDB" "$W/pairs.txt" "$m/reference_model"
  add_row "$m" "$label" native "$TEXT" "$TMATCH" "$TTRI" "$(elapsed "$t3" "$t4")" "$m/poses.txt" \
    "$m/reference_model" "$m/evaluation.json" ok
}

run_sift() {  # method_dir label
  local m="$1" log="$1/pipeline.log" t0 t1 t2 t3 t4 t5 t6 pairs="$W/pairs.txt"
  new_database "$SDB"
  t0=$(now)
  stage "$log" "$COLMAP" feature_extractor --database_path "$SDB" --image_path "$IMAGES" \
    --image_list_path "$W/image_list.txt" --SiftExtraction.use_gpu 0 \
    --SiftExtraction.max_num_features "$MAXF" --SiftExtraction.num_threads "$THREADS" \
    || failed extraction || return 1
  t1=$(now); TEXT=$(elapsed "$t0" "$t1")
  if [[ ! -f "$pairs" ]]; then  # no benchmark list and no HDD-Net pairs: all pairs
    pairs="$m/pairs_all.txt"
    awk 'NR == FNR { r[++n] = $1; next } { for (i = 1; i <= n; ++i) if (r[i] != $1) print $1, r[i] }' \
      "$W/references.txt" <(cat "$W/references.txt" "$W/queries.txt") |
      awk '{ k = ($1 < $2) ? $1 " " $2 : $2 " " $1; if (!(k in s)) { s[k] = 1; print } }' > "$pairs"
  fi
  # The queries' intrinsics are known: image_registrator must not estimate a focal length.
  stage "$log" "$HDD" set_intrinsics --database_path "$SDB" --intrinsics_path "$QUERIES" \
    || failed set_intrinsics || return 1
  stage "$log" "$COLMAP" matches_importer --database_path "$SDB" --match_list_path "$pairs" \
    --match_type pairs --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$THREADS" \
    || failed matching || return 1
  t2=$(now); TMATCH=$(elapsed "$t1" "$t2")
  triangulate "$log" "$SDB" "$m/reference_model" || failed triangulation || return 1
  t3=$(now); TTRI=$(elapsed "$t2" "$t3")
  mkdir -p "$m/final" "$m/final_txt"
  stage "$log" "$COLMAP" image_registrator --database_path "$SDB" --input_path "$m/reference_model" \
    --output_path "$m/final" --Mapper.ba_refine_focal_length 0 \
    --Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0 \
    --Mapper.abs_pose_max_error "$MAXERR" --Mapper.num_threads "$THREADS" \
    || failed image_registrator || return 1
  t4=$(now)
  stage "$log" "$COLMAP" model_converter --input_path "$m/final" --output_path "$m/final_txt" --output_type TXT \
    || failed model_converter || return 1
  model_poses "$m/final_txt" "$m/poses.txt"
  evaluate "$m/poses.txt" "$m/reference_model" "$m/evaluation.json" "$log" || failed evaluation || return 1
  draw_pictures sift "$SDB" "$m"
  partial_data "$m" sift "$SDB" "$pairs" "$m/reference_model"
  add_row "$m" sift image_registrator "$TEXT" "$TMATCH" "$TTRI" "$(elapsed "$t3" "$t4")" "$m/poses.txt" \
    "$m/reference_model" "$m/evaluation.json" ok
  # The same database and model, localised natively: the localiser benchmark.
  t5=$(now)
  stage "$log" "$HDD" localizer --database_path "$SDB" --reference_path "$m/reference_model" \
    --query_list_path "$QUERIES" --pairs_path "$pairs" --output_path "$m/poses_native.txt" \
    --Localizer.num_threads "$THREADS" --Localizer.max_error "$MAXERR" --Localizer.match_source verified \
    || failed "native localisation" || return 1
  t6=$(now)
  evaluate "$m/poses_native.txt" "$m/reference_model" "$m/evaluation_native.json" "$log" \
    || failed "native evaluation" || return 1
  partial_data "$m" sift "$SDB" "$pairs" "$m/reference_model"
  add_row "$m" sift native "" "" "" "$(elapsed "$t5" "$t6")" "$m/poses_native.txt" "$m/reference_model" \
    "$m/evaluation_native.json" ok
}

# The report, from the methods' folders: written after each method and on every exit.
write_report() {
  local method m loc any=0
  {
    echo "# Visual localisation: results"
    echo
    echo "Date: $(date -u +%Y-%m-%dT%H:%M:%SZ); $("$COLMAP" help 2>/dev/null | head -1); hddnet model: $MODEL, preset $PRESET${EXTOPTS:+, extraction options \"$EXTOPTS\"}; $MAXF keypoints; $THREADS threads; RANSAC threshold $MAXERR px"
    echo
    echo "| scene | method | localiser | queries | localised | % within (0.5, 2°) / (1, 5°) / (5, 10°) | % within scaled (0.5 %, 2°) / (1 %, 5°) / (5 %, 10°) | median position error | median rotation error (°) | reference points | extraction (s) | matching (s) | triangulation (s) | localisation (s) | per query (ms) | status |"
    echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    for method in $METHODS; do
      m="$W/$method"
      for loc in $(localisers "$method"); do
        if grep -q "^| [^|]* | [^|]* | $loc |" "$m/rows.md" 2>/dev/null; then
          grep "^| [^|]* | [^|]* | $loc |" "$m/rows.md"
        else
          echo "| $SCENE | $method | $loc | $nq | - | - | - | - | - | - | - | - | - | - | - | $( [[ -d "$m" ]] && echo "interrupted" || echo "not run") |"
        fi
      done
    done
    echo
    echo "Thresholds in ground-truth units (metres for Aachen and Strecha); scaled thresholds are fractions"
    echo "of the reference model's median camera-to-point distance. A query without a pose counts as a"
    echo "failure. The native localiser gives every query a pose (a fallback is the best-matching reference"
    echo "image's pose); image_registrator drops the queries it cannot register. Times are wall-clock seconds."
    if ls "$W"/*/partial.md > /dev/null 2>&1; then
      echo
      echo "## Partial data"
      echo
      echo "Counted and named per method; none of these stops a run. A reference image without 2D points"
      echo "had no verified pair above COLMAP's minimum, so point_triangulator kept its pose and gave it"
      echo "no points; the native localiser skips it."
      echo
      for method in $METHODS; do if [[ -f "$W/$method/partial.md" ]]; then cat "$W/$method/partial.md"; fi; done
    fi
    for method in $METHODS; do if [[ -s "$W/$method/failure.md" ]]; then any=1; fi; done
    if [[ $any == 1 ]]; then
      echo
      echo "## Failures"
      for method in $METHODS; do if [[ -s "$W/$method/failure.md" ]]; then echo; cat "$W/$method/failure.md"; fi; done
    fi
    if ls "$W"/*/pictures.md > /dev/null 2>&1; then
      echo
      echo "## Pictures"
      echo
      echo "Verified inlier matches in one colour, raw matches that failed verification in another."
      echo
      for method in $METHODS; do if [[ -f "$W/$method/pictures.md" ]]; then cat "$W/$method/pictures.md"; fi; done
    fi
  } > "$W/results.md.tmp"
  mv -f "$W/results.md.tmp" "$W/results.md"
  local rows=()
  for method in $METHODS; do rows+=("$W/$method/rows.json"); done
  json_array "$W/results.json" "${rows[@]}"
}
report_on_exit

# What the results depend on: a rerun with the same options keeps the finished methods.
check_resume "$W" "images=$IMAGES ref=$REF intr=$INTR queries=$QUERIES pairs=$PAIRS template=$TEMPLATE gt=$GT gtcams=$GTCAMS query_every=$QEVERY maxf=$MAXF nn=$NN model=$MODEL $(model_stamp "$MODEL") preset=$PRESET max_error=$MAXERR untrained=$UNTRAINED extraction=$EXTOPTS colmap=$COLMAP"

for method in $METHODS; do
  m="$W/$method"
  label="$method"; [[ "$method" == hddnet && "$UNTRAINED" == 1 ]] && label="hddnet (UNTRAINED)"
  # Kept: finished, and every row ok (a failed method is redone: its cause may be fixed).
  if [[ "$RESUME" == 1 && -f "$m/finished" && -s "$m/rows.md" ]] && ! grep -qv '| ok |$' "$m/rows.md" 2>/dev/null; then
    echo "== $method: completed by an earlier run with the same options (kept; --resume 0 redoes it)"
    continue
  fi
  rm -rf "$m"; mkdir -p "$m"; : > "$m/pipeline.log"
  echo "== $method"
  FAILED=""; TEXT=""; TMATCH=""; TTRI=""
  if [[ "$method" == hddnet && ! -f "$MODEL" ]]; then
    add_row "$m" "$label" native "" "" "" "" "" "" "" "skipped: no trained model at $MODEL"
    echo "   skipped: no trained model at $MODEL"
  elif ! "run_$method" "$m" "$label"; then
    echo "   $method failed: $FAILED (log: $m/pipeline.log)"
    partial_data "$m" "$label" "$m/database.db" "$W/pairs.txt" "$m/reference_model"
    for loc in $(localisers "$method"); do
      grep -q "^| [^|]* | [^|]* | $loc |" "$m/rows.md" 2>/dev/null ||
        add_row "$m" "$label" "$loc" "$TEXT" "$TMATCH" "$TTRI" "" "" "" "" "failed: $FAILED"
    done
    failure_section "$label: failed: $FAILED" "$method/pipeline.log" "$(tail -n 15 "$m/pipeline.log")" > "$m/failure.md"
  fi
  touch "$m/finished"
  write_report
done

trap - EXIT
write_report
cat "$W/results.md"
# Exit status: 0 when any method completed; otherwise 1 and each method's status.
completed=0; reasons=""
for method in $METHODS; do
  if grep -q '| ok |$' "$W/$method/rows.md" 2>/dev/null; then completed=1
  else reasons+="${reasons:+; }$method: $(awk -F'|' '{ gsub(/^ +| +$/, "", $17); print $17; exit }' "$W/$method/rows.md" 2>/dev/null)"; fi
done
if [[ $completed == 0 ]]; then echo "ERROR: no method completed ($reasons)" >&2; exit 1; fi
