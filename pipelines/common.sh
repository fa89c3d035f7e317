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
