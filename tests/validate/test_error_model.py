"""The validation's error model (orvs_validate/error_model.py): the one solve
the fit and the planner share. Checked against the independent Fisher table
(beacon_plan.plan), against a dense solve, and by Monte Carlo from both
sides: data drawn from the model give a bias spread equal to the solve's
1-sigma, and a solve that leaves out the GPS's per-fix error or the
estimate's wander claims a sigma far below the spread it then shows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orvs_validate import beacon_plan as bp
from orvs_validate import error_model as em

R = np.radians
FULL = em.ErrorModel(
    gps_offset_m=3.0,
    gps_velocity_mps=0.1,
    gps_noise_m=0.13,
    gps_noise_corr_s=2.0,
    att_wander_rad=tuple(R([0.05, 0.05, 0.15])),  # type: ignore[arg-type]
    att_wander_corr_s=60.0,
    att_noise_rad=tuple(R([0.01, 0.01, 0.03])),  # type: ignore[arg-type]
    att_noise_corr_s=0.1,
)


@pytest.mark.parametrize(("layout", "grade"), [("pair", "cots"), ("square", "thesis")])
def test_gps_only_model_reproduces_the_fisher_table(layout: str, grade: str) -> None:
    g = bp.GPS_GRADES[grade]
    model = em.ErrorModel(g.position_m, g.velocity_m_s)
    got = bp.model_plan(layout, model, passes=1).sigma_pass_deg
    want = bp.plan(layout, grade, passes=1).sigma_pass_deg
    for ax in ("roll", "pitch", "yaw"):
        assert got[ax] == pytest.approx(want[ax], rel=0.02), ax


def _problem(layout: str, passes: int = 8, interval: float = 37.0):
    """The planner's Jacobians of a flight (alternate headings), flattened."""
    pts = np.asarray(bp.LAYOUTS[layout], float)
    pat = bp.Pattern()
    rows = []
    for k in range(passes):
        g = bp.pass_geometry(pts, pat, 180.0 * (k % 2))
        jac = bp._jacobian(g, pat, pts)
        ib, it = np.nonzero(g.in_view)
        rows.append((jac[ib, it, :, 0:3], jac[ib, it, :, 3:6], g.t[it] + k * interval, k))
    a = np.concatenate([r[0] for r in rows])
    j = np.concatenate([r[1] for r in rows])
    t = np.concatenate([r[2] for r in rows])
    pid = np.concatenate([np.full(len(r[2]), r[3], np.int64) for r in rows])
    return a, j, t, pid, passes


def _ou(t: np.ndarray, sigma: float, tau: float, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n draws, len(t)) of a Gauss-Markov process at sorted times t."""
    x = np.empty((n, len(t)))
    x[:, 0] = rng.standard_normal(n) * sigma
    for i in range(1, len(t)):
        phi = math.exp(-(t[i] - t[i - 1]) / tau)
        x[:, i] = phi * x[:, i - 1] + rng.standard_normal(n) * sigma * math.sqrt(1 - phi * phi)
    return x


def _draw(a, j, t, pid, k, model: em.ErrorModel, rng, n: int) -> np.ndarray:
    """(n, m, 2) residuals drawn from the model (zero bias)."""
    lay = em.layout(t, pid, k)
    ti = lay.t_inst
    w = np.stack([_ou(ti, model.gps_noise_m, model.gps_noise_corr_s, rng, n) for _ in range(3)], -1)
    sa = np.stack([_ou(ti, s, model.att_wander_corr_s, rng, n) for s in model.att_wander_rad], -1)
    fa = np.stack([_ou(ti, s, model.att_noise_corr_s, rng, n) for s in model.att_noise_rad], -1)
    o = rng.standard_normal((n, k, 3)) * model.gps_offset_m
    v = rng.standard_normal((n, k, 3)) * model.gps_velocity_mps
    dt = t - lay.mid[pid]
    gps = o[:, pid] + v[:, pid] * dt[None, :, None] + w[:, lay.inst]
    att = sa[:, lay.inst] + fa[:, lay.inst]
    noise = rng.standard_normal((n, len(t), 2)) * R(0.01)
    return np.einsum("mcx,nmx->nmc", a, att) + np.einsum("mcx,nmx->nmc", j, gps) + noise


@pytest.mark.parametrize("layout", ["pair", "square"])
def test_monte_carlo_spread_matches_the_posterior_and_needs_the_model(layout: str) -> None:
    a, j, t, pid, k = _problem(layout)
    rng = np.random.default_rng(5)
    d = _draw(a, j, t, pid, k, FULL, rng, 200)
    wgt = np.full((len(t), 2), R(0.01) ** -2)
    lay = em.layout(t, pid, k)
    weak = em.ErrorModel(FULL.gps_offset_m, FULL.gps_velocity_mps)  # the per-pass model alone
    for model, consistent in ((FULL, True), (weak, False)):
        sd = np.sqrt(np.diag(em.solve(d[0], a, j, wgt, t, pid, lay, model).bias_cov))
        est = em.solve(d, a, j, wgt, t, pid, lay, model, covariance=False).x[:, :3]
        ratio = est.std(0) / sd
        if consistent:
            # 200 draws: the spread's own 1-sigma is 5 %
            assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio
        else:
            # without the per-fix GPS error and the wander the solve claims far
            # too small a sigma on some axis (the previous fit's failure)
            assert np.max(ratio) > 3.0, ratio


def test_banded_schur_solve_equals_a_dense_solve() -> None:
    a, j, t, pid, k = _problem("pair", passes=2)
    rng = np.random.default_rng(2)
    r = rng.standard_normal((len(t), 2)) * R(0.02)
    wgt = np.full((len(t), 2), R(0.01) ** -2)
    lay = em.layout(t, pid, k)
    sol = em.solve(r, a, j, wgt, t, pid, lay, FULL)
    import scipy.sparse as sp

    hr, hc, hv = em.design(a, j, t, pid, lay)
    h = sp.csr_matrix((hv, (hr, hc)), shape=(2 * len(t), lay.n_par)).toarray()
    pr, pc, pv = em.prior_precision(lay, FULL)
    p = sp.csr_matrix((pv, (pr, pc)), shape=(lay.n_par,) * 2).toarray()
    n = h.T @ (wgt.reshape(-1)[:, None] * h) + p
    x = np.linalg.solve(n, h.T @ (wgt.reshape(-1) * r.reshape(-1)))
    np.testing.assert_allclose(sol.x, x, rtol=1e-6, atol=1e-9)
    cov = np.linalg.inv(n)[:3, :3]
    np.testing.assert_allclose(sol.bias_cov, cov, rtol=1e-6, atol=1e-9 * np.max(np.abs(cov)))


# the survey's keys of the model (orvs/survey.py [gps] grade / noise_m / noise_corr_s, [estimate])
BEACON = """[beacon]
lat_deg = 40.01
lon_deg = -105.24
height_m = 1650.0
"""


def _survey(tmp_path, text: str):
    from orvs.survey import load_survey

    p = tmp_path / "s.toml"
    p.write_text(BEACON + text)
    return load_survey(p)


def test_survey_grade_sets_the_model_defaults_and_keys_override(tmp_path) -> None:
    from orvs.survey import GPS_GRADE_DEFAULTS

    s = _survey(tmp_path, '[gps]\ngrade = "cots"\n')
    m = em.ErrorModel.from_survey(s)
    assert (m.gps_offset_m, m.gps_velocity_mps, m.gps_noise_m, m.gps_noise_corr_s) == tuple(
        GPS_GRADE_DEFAULTS["cots"][k]
        for k in ("offset_sigma_m", "drift_rate_mps", "noise_m", "noise_corr_s")
    )
    assert m == em.ErrorModel.from_grade("cots")
    s = _survey(
        tmp_path, '[gps]\ngrade = "cots"\nnoise_m = 0.5\n[estimate]\nwander_deg = [0.1, 0.2, 0.3]\n'
    )
    m = em.ErrorModel.from_survey(s)
    assert m.gps_noise_m == 0.5 and m.gps_offset_m == 3.0
    np.testing.assert_allclose(np.degrees(m.att_wander_rad), [0.1, 0.2, 0.3])
    # no grade: the one nearest the stated absolute error (old RTK surveys stay RTK)
    assert _survey(tmp_path, "[gps]\noffset_sigma_m = 0.02\n").gps_noise_m == 0.02
    assert _survey(tmp_path, "").gps_grade == "thesis"


@pytest.mark.parametrize(
    ("text", "msg"),
    [
        ('[gps]\ngrade = "gold"\n', "gps.grade = 'gold': expected one of rtk, cots, thesis"),
        ("[gps]\nnoise_m = -1.0\n", "gps.noise_m = -1.0"),
        ("[estimate]\nwander_deg = [0.1, -0.1, 0.1]\n", "estimate.wander_deg"),
        ("[estimate]\nnoise_deg = [0.1, 0.1]\n", "estimate.noise_deg: expected a list of 3"),
        ("[estimate]\nwander_corr_s = 0.0\n", "estimate.wander_corr_s = 0.0"),
    ],
)
def test_survey_model_keys_refuse_bad_values(tmp_path, text: str, msg: str) -> None:
    from orvs.errors import OrvsError

    with pytest.raises(OrvsError, match=msg.replace("[", r"\[").replace("(", r"\(")):
        _survey(tmp_path, text)
