#!/usr/bin/env bash
# Link budget: the thesis's analytic numbers, then a small Fig. 6.8 sweep of the
# time-domain model through the firmware core (the full one is `orvs link-budget bench`).
set -euo pipefail
D="$OUT/link-budget"
mkdir -p "$D"
"$ORVS" link-budget range --beacon A --power-w 1 --beam-deg 10 --no-filter-loss
"$ORVS" link-budget range --beacon A
"$ORVS" link-budget range --beacon B
"$ORVS" link-budget sweep --configs thesis/rectified/x1,thesis/lockin/x1,simultaneous/lockin/x9 \
  --points 6 --n 60 --no-progress --json "$D/sweep.json" --plot "$D/fig68.png" \
  | grep -E "^[a-z].*:$|0\.1 deg" || true
[ -s "$D/fig68.png" ]
echo "link-budget: Fig. 6.8 plot $D/fig68.png (data $D/sweep.json)"
