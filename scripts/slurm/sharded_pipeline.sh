#!/usr/bin/env bash
# Feature extraction and matching of one image set spread over a Slurm cluster:
#   1. an array of N extraction jobs, each `feature_extractor --shard K/N` into its own database;
#   2. `database_merger` of the N parts into OUT/features.db;
#   3. an array of M matching jobs, each `exhaustive_matcher --shard K/M` on its own copy of
#      features.db (SQLite wants one writer and a local-like file system, not N writers);
#   4. `database_merger` of the M copies into OUT/database.db, ready for `colmap mapper`.
# Every step resumes when resubmitted (extraction and matching skip what is done; a merge
# whose output exists is skipped). The databases must be on a file system all nodes see.
#
#   scripts/slurm/sharded_pipeline.sh --image_path DIR --output_path OUT
#       [--extract_shards N (4)] [--match_shards M (4)] [--hddnet_colmap PATH]
#       [--sbatch "ARGS" (extra sbatch arguments, e.g. "-p cpu --time 4:00:00")]
#       [--extract_args "..."] [--match_args "..."] [--wait]
# --wait returns when the last job ends, with its exit status (the test uses it).
set -euo pipefail
IMAGES=""; OUT=""; N=4; M=4; EXE=""; SBATCH=""; XARGS=""; MARGS=""; WAIT=0
while [ $# -gt 0 ]; do
  case "$1" in
    --image_path) IMAGES="$2"; shift 2 ;;
    --output_path) OUT="$2"; shift 2 ;;
    --extract_shards) N="$2"; shift 2 ;;
    --match_shards) M="$2"; shift 2 ;;
    --hddnet_colmap) EXE="$2"; shift 2 ;;
    --sbatch) SBATCH="$2"; shift 2 ;;
    --extract_args) XARGS="$2"; shift 2 ;;
    --match_args) MARGS="$2"; shift 2 ;;
    --wait) WAIT=1; shift ;;
    -h|--help) awk 'NR > 1 && /^set -e/ { exit } NR > 1' "$0"; exit 0 ;;  # the header
    *) echo "sharded_pipeline.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
[ -n "$IMAGES" ] && [ -d "$IMAGES" ] || { echo "sharded_pipeline.sh: --image_path '$IMAGES' is not a folder" >&2; exit 2; }
[ -n "$OUT" ] || { echo "sharded_pipeline.sh: --output_path is required" >&2; exit 2; }
[[ "$N" =~ ^[1-9][0-9]*$ && "$M" =~ ^[1-9][0-9]*$ ]] || { echo "sharded_pipeline.sh: shard counts must be positive integers" >&2; exit 2; }
command -v sbatch > /dev/null || { echo "sharded_pipeline.sh: sbatch not found (a Slurm client is needed)" >&2; exit 1; }
EXE="${EXE:-$(command -v hddnet_colmap || true)}"
[ -x "$EXE" ] || { echo "sharded_pipeline.sh: hddnet_colmap not found (--hddnet_colmap PATH)" >&2; exit 1; }
EXE="$(cd "$(dirname "$EXE")" && pwd)/$(basename "$EXE")"
IMAGES="$(cd "$IMAGES" && pwd)"
mkdir -p "$OUT/parts" "$OUT/logs"
OUT="$(cd "$OUT" && pwd)"
P="$OUT/parts"
for k in $(seq 0 $((N - 1))); do echo "$P/features-$k.db"; done > "$P/features.list"
for k in $(seq 0 $((M - 1))); do echo "$P/matches-$k.db"; done > "$P/matches.list"
submit() { sbatch --parsable --chdir "$OUT" $SBATCH "$@"; }

x=$(submit --job-name hddnet-extract --array "0-$((N - 1))" -o "$OUT/logs/extract-%a.log" --wrap \
  "'$EXE' feature_extractor --image_path '$IMAGES' --database_path '$P'/features-\$SLURM_ARRAY_TASK_ID.db --shard \$SLURM_ARRAY_TASK_ID/$N $XARGS")
m1=$(submit --job-name hddnet-merge-features --dependency "afterok:$x" -o "$OUT/logs/merge-features.log" --wrap \
  "[ -e '$OUT/features.db' ] || '$EXE' database_merger --database_list_path '$P/features.list' --merged_database_path '$OUT/features.db'")
# The copy is made once: a resubmitted job resumes matching in it.
y=$(submit --job-name hddnet-match --dependency "afterok:$m1" --array "0-$((M - 1))" -o "$OUT/logs/match-%a.log" --wrap \
  "db='$P'/matches-\$SLURM_ARRAY_TASK_ID.db; [ -e \"\$db\" ] || cp --reflink=auto '$OUT/features.db' \"\$db.copy\" && mv -n \"\$db.copy\" \"\$db\"; '$EXE' exhaustive_matcher --database_path \"\$db\" --shard \$SLURM_ARRAY_TASK_ID/$M $MARGS")
wait_flag=(); [ "$WAIT" = 1 ] && wait_flag=(--wait)
echo "submitted: extraction $x, merge $m1, matching $y; the final merge writes $OUT/database.db"
submit "${wait_flag[@]}" --job-name hddnet-merge-matches --dependency "afterok:$y" -o "$OUT/logs/merge-matches.log" --wrap \
  "[ -e '$OUT/database.db' ] || '$EXE' database_merger --database_list_path '$P/matches.list' --merged_database_path '$OUT/database.db'"
