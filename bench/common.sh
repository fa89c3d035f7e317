# Shared by the benchmark scripts (sourced). Needs HC (hddnet_colmap) and WORK (a scratch
# folder).
# MODEL_ARGS: the extractor's model options, given MODEL ("" = the shipped model, or an
# untrained one of the same speed when the checkout has none).
bench_model_args() {
  MODEL_ARGS=()
  if [ -n "${MODEL:-}" ]; then
    MODEL_ARGS=(--HDDNetExtraction.model_path "$MODEL")
  elif [ ! -f models/hddnet_default.hddnet ]; then
    "$HC" model_init --output_path "$WORK/untrained.hddnet" > /dev/null
    MODEL_ARGS=(--HDDNetExtraction.model_path "$WORK/untrained.hddnet"
                --HDDNetExtraction.allow_untrained_model 1)
  fi
}
# TIME COMMAND...: runs it quietly (its output in $WORK/log, printed on failure, which
# ends the script) and prints "seconds peak-RSS-kB".
TIME() { /usr/bin/time -f "%e %M" -o "$WORK/time" "$@" > "$WORK/log" 2>&1 || { cat "$WORK/log"; exit 1; }; cat "$WORK/time"; }
# bench_images DEST N FOLDER WIDTH HEIGHT: the first N files of FOLDER copied to DEST, or
# (FOLDER "") a generated scene of N views, its images in DEST.
bench_images() {
  if [ -n "$3" ]; then
    mkdir -p "$1"
    find "$3" -maxdepth 1 -type f | sort | head -n "$2" | while read -r f; do cp "$f" "$1/"; done
  else
    "$HC" generate_scene --output_path "$(dirname "$1")" --num_images "$2" --width "$4" --height "$5" > /dev/null
  fi
}
