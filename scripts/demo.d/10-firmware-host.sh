#!/usr/bin/env bash
# Firmware on the host: synthetic sample windows (acquired through the core's own
# plan) -> orvs_host (the firmware's core + app) -> MAVLink, decoded with our dialect.
set -euo pipefail
D="$OUT/firmware-host"
mkdir -p "$D"
HOST=${ORVS_HOST:-build/host-release/ports/host/orvs_host}
[ -x "$HOST" ] || HOST=build/host/ports/host/orvs_host
.venv/bin/python - "$D" "$HOST" <<'PY'
import subprocess
import sys
from collections import Counter
from pathlib import Path

from orvs import protocol, windows
from orvs.fwtool.bench import synth_frames

d, host = Path(sys.argv[1]), sys.argv[2]
frames, plan = synth_frames(plan=1, n=1000, angle_x_deg=3.0, angle_y_deg=-2.0)
windows.write_windows(d / "windows.orvw", frames, plan=plan)
out = d / "sensor.mavlink"
r = subprocess.run([host, "--windows", str(d / "windows.orvw"), "--out", str(out)],
                   capture_output=True, text=True, check=True)
print(r.stderr.strip())
msgs = protocol.parse(out.read_bytes())
print("messages:", dict(Counter(m.get_type() for m in msgs)))
meas = [m for m in msgs if m.get_type() == protocol.MEASUREMENT]
m = meas[len(meas) // 2]
import math
print(f"ORVS_MEASUREMENT seq {m.seq} t {m.time_usec} us: angle_x {math.degrees(m.angle_x):.3f} deg, "
      f"angle_y {math.degrees(m.angle_y):.3f} deg, snr {m.snr_x:.0f}/{m.snr_y:.0f}, "
      f"freq {m.freq_hz:.1f} Hz, skew {m.xy_skew_us:.1f} us, status 0x{m.status:x}")
st = [m for m in msgs if m.get_type() == protocol.STATUS][-1]
print(f"ORVS_STATUS: {st.frames} frames, {st.measurements} measurements, "
      f"{st.meas_rate_hz:.0f} Hz, bad frames {st.bad_frames}, bad MAVLink {st.bad_mavlink}")
PY
echo "firmware-host: windows $D/windows.orvw, MAVLink stream $D/sensor.mavlink"
