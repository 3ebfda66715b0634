#!/usr/bin/env bash
# The virtual bench end to end. Each step in scripts/demo.d/ (run in name order)
# writes into $OUT and prints where its outputs are.
set -euo pipefail
OUT=$(realpath -m "${1:-out}")
mkdir -p "$OUT"
export OUT ORVS="$PWD/.venv/bin/orvs"
for step in scripts/demo.d/*.sh; do
  [ -e "$step" ] || continue
  echo "== $(basename "$step" .sh)"
  bash "$step"
done
echo "== all outputs are in $OUT"
