"""The reference estimator on a real PX4 log: it agrees with the autopilot's own
estimate in roll and pitch (yaw: the log's magnetometer is uncalibrated here)."""

from __future__ import annotations

import numpy as np

from orvs import geometry
from orvs_validate.ahrs.reference import reference_result
from orvs_validate.readers import read_log


def test_px4_ulog_roll_pitch_agree_with_autopilot(logs_dir):
    log = read_log(logs_dir / "sample_log_small.ulg", progress=False)
    res = reference_result(log)
    att = log.attitude[next(iter(log.attitude))]
    sel = (att.t > res.t[0] + 1.0) & (att.t < res.t[-1])
    i = np.searchsorted(res.t, att.t[sel])
    e = [
        np.degrees(np.remainder(a - b + np.pi, 2 * np.pi) - np.pi)
        for a, b in zip(
            geometry.euler_from_quat(res.q[i]), geometry.euler_from_quat(att.q[sel]), strict=True
        )
    ]
    rms = [float(np.sqrt(np.mean(x**2))) for x in e]
    assert rms[0] < 1.0 and rms[1] < 1.0, rms
    assert any("GPS velocity from" in n for n in res.notes)
