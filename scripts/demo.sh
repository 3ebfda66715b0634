#!/usr/bin/env bash
# The virtual bench end to end. Each step writes into $OUT and says where.
set -euo pipefail
OUT=${1:-out}
mkdir -p "$OUT"
ORVS=.venv/bin/orvs
echo "== outputs in $(realpath "$OUT")"
