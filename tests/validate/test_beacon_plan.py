"""The beacon-layout planner: its Fisher information against the issue's
table (a derivation made independently of this code), against a Monte Carlo
of the nonlinear least-squares fit it predicts, and each error source it adds."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from orvs_validate import beacon_plan as bp

# Issue 14's table (1-sigma per pass, deg; 40 m, 12 m/s, +/-12 deg, 0.01 deg at
# 50 Hz), computed from the instants with every beacon in view.
TABLE = [
    ("one", "rtk", (0.029, 0.027, 0.049), 71),
    ("one", "cots", (4.3, 0.48, 0.48), 71),
    ("one", "thesis", (7.2, 1.85, 1.91), 71),
    ("pair", "cots", (0.056, 0.48, 0.007), 71),
    ("pair", "thesis", (0.056, 1.85, 0.007), 71),
    ("three", "cots", (0.061, 0.16, 0.007), 54),
    ("three", "thesis", (0.061, 0.17, 0.007), 54),
    ("square", "cots", (0.094, 0.098, 0.007), 45),
    ("square", "thesis", (0.094, 0.102, 0.007), 45),
]


@pytest.mark.parametrize(("layout", "gps", "sigma", "n"), TABLE)
def test_reproduces_the_independent_table(layout, gps, sigma, n):
    r = bp.plan(layout, gps, joint_only=True)
    got = [r.sigma_pass_deg[a] for a in ("roll", "pitch", "yaw")]
    # The table's figures are rounded to 2 significant digits: 8 % both ways.
    np.testing.assert_allclose(got, sigma, rtol=0.08)
    assert abs(r.n_all_in_view - n) <= 1


def test_every_in_view_measurement_counts():
    """Using each beacon whenever it is in view (not only when all are) is
    better, most for the square, whose joint window is shortest."""
    joint = bp.plan("square", "thesis", joint_only=True).sigma_pass_deg
    every = bp.plan("square", "thesis").sigma_pass_deg
    assert every["roll"] < 0.8 * joint["roll"]
    assert every["pitch"] < 0.8 * joint["pitch"]


def _gauss_newton(meas, pts, pattern, heading, grade, sigma_rad, theta0, iters=4):
    """The fit the planner predicts: biases + the pass's GPS offset and velocity
    error (with the grade's prior), nonlinear least squares on the angles."""
    h = math.radians(heading)
    g = bp.pass_geometry(pts, pattern, heading)
    mask = g.in_view
    prior = np.r_[np.full(3, grade.position_m), np.full(3, grade.velocity_m_s)]
    th = theta0.copy()
    for _ in range(iters):
        pred, _ = bp._state(g.t, h, pattern, th, pts)
        jac = np.empty((*pred.shape, 9))
        for k in range(9):
            e = np.zeros_like(th)
            e[k] = 1e-6
            hi, _ = bp._state(g.t, h, pattern, th + e, pts)
            lo, _ = bp._state(g.t, h, pattern, th - e, pts)
            jac[..., k] = (hi - lo) / 2e-6
        r = (meas - pred)[mask].reshape(-1) / sigma_rad
        a = jac[mask].reshape(-1, 9) / sigma_rad
        # prior rows on the GPS nuisance (zero mean)
        a = np.vstack([a, np.hstack([np.zeros((6, 3)), np.diag(1 / prior)])])
        r = np.r_[r, -th[3:9] / prior]
        th[:9] += np.linalg.lstsq(a, r, rcond=None)[0]
    return th


def test_fisher_sigma_matches_a_monte_carlo_of_the_fit():
    rng = np.random.default_rng(7)
    pts = np.asarray(bp.LAYOUTS["pair"], float)
    pattern = bp.Pattern()
    grade = bp.GPS_GRADES["cots"]
    sigma = math.radians(0.01)
    g = bp.pass_geometry(pts, pattern, 0.0)
    est = []
    for _ in range(60):
        truth = np.zeros(9 + 3 * len(pts))
        truth[:3] = np.radians([0.3, -0.2, 2.0])
        truth[3:6] = rng.normal(0, grade.position_m, 3)
        truth[6:9] = rng.normal(0, grade.velocity_m_s, 3)
        # The GPS error is in the prediction: the aircraft really is where GPS
        # says minus the error, i.e. measurements come from theta_true.
        ang, _ = bp._state(g.t, 0.0, pattern, truth, pts)
        meas = ang + rng.normal(0, sigma, ang.shape)
        th = _gauss_newton(meas, pts, pattern, 0.0, grade, sigma, np.zeros_like(truth))
        est.append(np.degrees(th[:3] - truth[:3]))
    spread = np.std(est, axis=0)
    pred = bp.plan("pair", "cots").sigma_pass_deg
    for k, axis in ((0, "roll"), (2, "yaw")):
        # 60 trials: the std's own error is about 9 %; 30 % both ways
        assert 0.7 * pred[axis] < spread[k] < 1.3 * pred[axis], (axis, spread, pred)


def test_survey_error_costs_heading():
    """1 cm per coordinate across a 10 m pair: about 0.08 deg of heading
    (sqrt(2) x 1 cm / 10 m), dwarfing the 0.007 deg the sensor allows."""
    exact = bp.plan("pair", "cots").sigma_pass_deg["yaw"]
    cm = bp.plan("pair", "cots", errors=bp.Errors(survey_m=0.01)).sigma_pass_deg["yaw"]
    assert exact < 0.01
    assert 0.05 < cm < 0.1


def test_correlated_errors_add_and_do_not_average_down():
    base = bp.plan("square", "thesis").sigma_flight_deg
    cal = bp.plan("square", "thesis", errors=bp.Errors(cal_residual_deg=0.003)).sigma_flight_deg
    att = bp.plan("square", "thesis", errors=bp.Errors(att_variation_deg=0.05)).sigma_flight_deg
    for a in ("roll", "pitch"):
        assert cal[a] > 1.2 * base[a]
        assert att[a] > 1.2 * base[a]


def test_more_passes_average_down():
    one = bp.plan("square", "thesis", passes=1).sigma_flight_deg["roll"]
    eight = bp.plan("square", "thesis", passes=8).sigma_flight_deg["roll"]
    assert eight == pytest.approx(one / math.sqrt(8), rel=0.02)


def test_survey_requirement_brackets_the_target():
    e = bp.Errors()
    fi = bp.flight_information("pair", "cots", errors=e)
    need = bp.survey_requirement(fi, e, target_deg=0.1)
    assert need["pitch"] == 0.0  # one row of beacons across the track cannot see pitch
    s = need["yaw"]
    assert 0 < s < math.inf
    import dataclasses

    def yaw3(survey):
        return 3 * math.degrees(
            bp.bias_sigma(fi.flight, 2, dataclasses.replace(e, survey_m=survey))[2]
        )

    assert yaw3(0.9 * s) <= 0.1 < yaw3(1.2 * s)


def _orvs(*args):
    return subprocess.run(
        [sys.executable, "-m", "orvs.cli", "validate", "plan-beacons", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_cli_json_and_plot(tmp_path):
    r = _orvs(
        "--layout",
        "pair",
        "--layout",
        "0,-3;0,3;5,0",
        "--gps",
        "cots",
        "--sigma-deg",
        "0.01",
        "--out",
        str(tmp_path),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert [lay["layout"] for lay in out["layouts"]] == ["pair", "custom"]
    assert out["recommended"] in ("pair", "custom")
    assert (tmp_path / "plan.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "plan.json").read_text())["gps"] == "cots"
    # beside the Fisher table, the validation's full error model (what the fit
    # fits): the same solve the bench's oracle uses, so the same figures
    from orvs_validate.error_model import ErrorModel

    pair = out["layouts"][0]["full_model"]["sigma_flight_deg"]
    want = bp.model_plan(
        "pair", ErrorModel.from_grade("cots"), bp.Pattern(headings_deg=(0.0, 180.0)),
        bp.Errors(sigma_deg=0.01), 8, pass_interval_s=40.0,
    ).sigma_flight_deg  # fmt: skip
    for ax in ("roll", "pitch", "yaw"):
        assert pair[ax] == pytest.approx(want[ax], rel=1e-6), ax
    # the wander keeps the flight's yaw from averaging down as the Fisher table's does
    fisher = out["layouts"][0]["sigma_flight_deg"]
    assert pair["yaw"] > 2 * fisher["yaw"]


@pytest.mark.parametrize("bad", ["0,1;2", "nan,0", "hexagon"])
def test_cli_refuses_a_bad_layout(bad):
    r = _orvs("--layout", bad)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "--layout" in r.stderr


def test_cli_refuses_beacons_never_in_view_together():
    r = _orvs("--layout", "0,-40;0,40", "--sigma-deg", "0.01")
    assert r.returncode == 2
    assert "never in view together" in r.stderr
