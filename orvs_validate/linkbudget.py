"""The link budget's view of a pass: beacon power density at the aperture and
the angle 1-sigma it predicts (thesis Eqs. 6.7 - 6.10), from ``link_budget``
and ``hardware/frontend.toml`` (the one place the beacon and board numbers live).
Shown beside the sensor's own SNR-based sigma.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt

from orvs_validate.survey import Survey

ArrayF = npt.NDArray[np.float64]


@cache
def _frontend() -> Any:
    from link_budget.frontend import load_frontend

    return load_frontend()


def beacon(survey: Survey) -> Any:
    """The survey's beacon: a model of frontend.toml [beacons.*] with overrides."""
    from orvs.errors import OrvsError

    fe = _frontend()
    if survey.beacon_model not in fe.beacons:
        raise OrvsError(
            f"{survey.path}: beacon.model {survey.beacon_model!r}: expected one of {', '.join(sorted(fe.beacons))} "
            "(hardware/frontend.toml [beacons.*])"
        )
    b = fe.beacons[survey.beacon_model]
    kw = {}
    if survey.beacon_power_w is not None:
        kw["power_w"] = survey.beacon_power_w
    if survey.beacon_beam_deg is not None:
        kw["beam_full_width_deg"] = survey.beacon_beam_deg
    return b.replace(**kw) if kw else b


def power_density(survey: Survey, range_m: ArrayF) -> ArrayF:
    """Beacon power density (W/m^2) at the aperture at ``range_m``; nan if the
    link budget is unavailable."""
    try:
        from link_budget import analytic
    except ImportError:
        return np.full(np.shape(range_m), np.nan)
    b = beacon(survey)
    return np.array(
        [float(analytic.power_density(b, float(r))) for r in np.ravel(range_m)]
    ).reshape(np.shape(range_m))


def link_budget_sigma(survey: Survey, range_m: ArrayF) -> ArrayF:
    """Predicted angle 1-sigma (rad) at ``range_m`` (evaluated on a coarse
    range grid and interpolated: it is smooth in range); nan if unavailable."""
    rng = np.asarray(range_m, float)
    try:
        from link_budget import analytic
    except ImportError:
        return np.full(rng.shape, np.nan)
    fin = np.isfinite(rng)
    if not fin.any():
        return np.full(rng.shape, np.nan)
    grid = np.geomspace(max(np.min(rng[fin]), 0.5), max(np.max(rng[fin]), 1.0) * 1.001, 40)
    fe = _frontend()
    b = beacon(survey)
    sig = np.array(
        [
            float(analytic.angle_sigma_rad(fe, float(analytic.power_density(b, float(r)))))
            for r in grid
        ]
    )
    out = np.full(rng.shape, np.nan)
    out[fin] = np.interp(rng[fin], grid, sig)
    return out
