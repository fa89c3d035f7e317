# Shell helpers shared by the pipeline drivers (sourced, not run).
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
# stage LOG COMMAND...: runs a stage, its output to LOG; on failure prints the command and
# the log's end.
stage() {
  local log="$1"; shift
  echo "\$ $*" >> "$log"
  if ! "$@" >> "$log" 2>&1; then
    echo "FAILED: $*" >&2; echo "log: $log" >&2; tail -n 20 "$log" >&2; return 1
  fi
}

# The report and resume machinery both drivers share (their write_report builds the report
# from per-method files, so it can run at any moment).
# report_on_exit: the caller's write_report on every exit, Ctrl-C and SIGTERM included.
report_on_exit() {
  trap 'write_report' EXIT
  trap 'exit 130' INT
  trap 'exit 143' TERM
}
# check_resume DIR SIGNATURE: an earlier run in DIR with other options turns RESUME off
# (every method is redone); records SIGNATURE for the next run.
check_resume() {
  if [[ "$RESUME" == 1 && -f "$1/run_options.txt" && "$(cat "$1/run_options.txt")" != "$2" ]]; then
    echo "   the options differ from the earlier run in $1: every method is redone"
    RESUME=0
  fi
  echo "$2" > "$1/run_options.txt"
}
# model_stamp FILE: size and mtime, for a signature (another model file of the same name).
model_stamp() { stat -c '%s %Y' "$1" 2>/dev/null || true; }
# json_array OUT FILE...: the non-empty files (each one or more JSON entries) joined into a
# JSON array, written to OUT atomically.
json_array() {
  local out="$1" f first=1; shift
  {
    printf '[\n'
    for f in "$@"; do
      [[ -s "$f" ]] || continue
      [[ $first == 1 ]] || printf ',\n'
      cat "$f"; first=0
    done
    printf '\n]\n'
  } > "$out.tmp"
  mv -f "$out.tmp" "$out"
}
# failure_section TITLE LOG_NAME TAIL: a report's section for a failed method.
failure_section() {
  printf '### %s\n\nThe end of `%s`:\n\n```\n%s\n```\n' "$1" "$2" "$3"
}
