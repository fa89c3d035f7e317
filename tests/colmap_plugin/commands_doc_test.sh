#!/usr/bin/env bash
# docs/commands.md is what scripts/commands_doc.sh makes from the commands' -h now: a
# changed option, default or command without the regenerated file fails here.
#   commands_doc_test.sh <build dir> <source dir>
set -euo pipefail
BUILD="$1"; SRC="$2"
if ! diff -u "$SRC/docs/commands.md" <(bash "$SRC/scripts/commands_doc.sh" "$BUILD"); then
  echo "FAILED: docs/commands.md differs from the help; regenerate it:" >&2
  echo "  scripts/commands_doc.sh $BUILD > docs/commands.md" >&2
  exit 1
fi
echo "docs/commands.md: matches the help"
