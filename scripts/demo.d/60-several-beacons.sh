#!/usr/bin/env bash
# Several beacons (issue 14): one synthetic flight, 8 passes over a 6 m square
# of four beacons (ids 1-4), thesis-grade GPS (5 m, drifting up to 0.4 m/s),
# the attitude estimate biased roll +0.3 / pitch -0.2 / yaw +2 deg, the sensor
# through the link-budget front end and the firmware core. A GPS offset moves
# every beacon's angles alike and a bias does not, so with four beacons the
# bias is told apart from the GPS on each axis without RTK: the demo prints
# the injected and recovered bias, the verdict per axis (the report's own
# sentences), how many measurements of each beacon were in view, and the
# heading difference per pass with its band.
set -euo pipefail
D="$OUT/several-beacons"
mkdir -p "$D"
PY="$(dirname "$ORVS")/python"
"$ORVS" sim flight --out "$D/square" --duration 300 --gps thesis --layout square \
  --bias-roll 0.3 --bias-pitch -0.2 --bias-yaw 2 --seed 3 --no-progress >/dev/null
"$ORVS" validate run "$D/square/flight.tlog" --survey "$D/square/survey.toml" \
  --out "$D/report_square" --no-progress >/dev/null
"$PY" - "$D/square/truth.json" "$D/report_square/summary.json" <<'PYEOF'
import json, sys
from orvs_validate.report import axis_verdicts
truth, summary = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
v = summary["verdict"]
r = summary["results"][summary["primary_attitude"]]
print("four beacons (6 m square), thesis-grade GPS (5 m, drift 0.4 m/s):")
print(f"  injected bias:  roll {truth['bias_roll_deg']:+.2f}, pitch {truth['bias_pitch_deg']:+.2f}, "
      f"yaw {truth['bias_yaw_deg']:+.2f} deg")
print("  recovered bias: " + ", ".join(
    f"{k} {v['bias_deg'][k]:+.2f} +/- {v['bias_sigma_deg'][k]:.2f}" for k in v["bias_deg"]) + " deg (1-sigma)")
sep = v.get("bias_separable_axes") or {}
told = [a for a in ("roll", "pitch", "yaw") if sep.get(a)]
print(f"  axes validated without RTK: {', '.join(told) if told else 'none'} (of roll, pitch, yaw)")
for axis, text in axis_verdicts(v):
    print(f"    {axis}: {text}")
print(f"  true largest attitude error: {truth['max_att_err_angle_deg']:.2f} deg; "
      f"bound: {v['attitude_error_bound_deg']:.2f} deg")
print(f"  VERDICT: {v['text']}")
frac = 100.0 * r["n_used"] / max(r["n_measurements"], 1)
print(f"  in view: {r['n_used']} of {r['n_measurements']} measurements of beacons "
      f"{', '.join(sorted(r['per_beacon'], key=int))} ({frac:.1f} %) in {r['n_passes']} passes")
for bid, c in sorted(r["per_beacon"].items(), key=lambda kv: int(kv[0])):
    print(f"    beacon {bid}: {c['used']} used of {c['measurements']}, in {c['passes']} of {r['n_passes']} passes")
yd = [p["yaw_diff_deg"] for p in r["passes"] if p.get("yaw_diff_deg")]
if yd:
    print("  heading difference per pass [deg]: "
          + ", ".join(f"{a:+.2f}" for a, _b in yd) + f" (each +/- {max(b for _a, b in yd):.2f} or less, 3-sigma)")
PYEOF
echo "  report: $D/report_square/report.html (heading per pass: $D/report_square/heading.png)"
