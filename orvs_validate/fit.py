"""The two fits of a validation, both on the measured-minus-predicted angles.

1. :func:`joint_fit` (the verdict's): one linear least squares over all
   passes, iterated three times about the solution (a 5 deg bias is not small
   enough for one linearisation). Unknowns: the constant attitude-estimate
   bias ``b`` (roll, pitch, yaw; rad; flat prior: nothing is assumed about
   it) and one GPS position offset ``o_k`` per pass (NED m, at the pass). The
   GPS grade enters as pseudo-measurements, its stated error model:

   - ``o_k ~ N(0, offset_sigma_m^2)`` on each axis (the receiver's absolute error);
   - ``o_{k+1} - o_k ~ N(0, (drift_rate_mps * dt_k)^2)`` between consecutive
     passes ``dt_k`` apart, where that is tighter than the absolute prior (a
     slowly drifting receiver keeps its error from pass to pass). A rate read
     as a maximum (thesis 7.4: "as high as 0.4 m/s") is used as 1-sigma, so
     the prior is conservative.

   Per sample i of pass k (axis x: body x-z plane, y: y-z plane):
   ``d_i = A_i b + J_i o_k + n_i`` with ``A_i = d angles / d (roll, pitch,
   yaw)`` and ``J_i = d angles / d antenna position``. The posterior
   covariance ``(H^T W H + P)^-1`` (W the sample weights, P the GPS prior's
   precision) says how far bias and offsets can trade against each other:
   across the +/-12 deg view a horizontal offset and a bias move the angles
   almost alike (a ~4 % curvature difference), so with a COTS GPS and
   any passes the bias is known to about offset_sigma / height / sqrt(K)
   (and only under the assumption that it is constant).

   Sample weights: the sensor's SNR-based 1-sigma, the within-pass GPS wander
   (drift rate x time from the pass centre, through the geometry) and an
   error floor raised until the reduced chi-square is 1 (what the model
   lacks: the estimate's own wander). The data part of the normal equations
   is further deflated by (1 + rho) / (1 - rho) for the lag-1 autocorrelation
   rho of the residuals within passes, so the covariance does not treat
   correlated samples as independent.

   With the sample times (``joint_fit(..., t=t)``, what ``orvs validate run``
   does) the bias, its covariance and the per-pass offsets come instead from
   :func:`model_fit`: the full error model of :mod:`orvs_validate.error_model`
   (per-pass offset and velocity error, the GPS's correlated per-fix error, the
   estimate's slow and fast wander, the sensor's own noise; no floor, no
   jackknife: the model carries what they stood in for), the one solve the
   layout planner also uses. The floor, autocorrelation and ``sigma_eff`` above
   are still computed: the verdict's noise of the averaged residual uses them.

2. :func:`per_pass_offsets`: the thesis's comparison (7.4: "a gradient descent
   optimizer to find the most likely GPS position measurement drift at the
   time of each pass"), scipy.optimize.least_squares pass by pass, no bias.
   Removing a per-pass offset removes any constant bias with it: a comparison
   figure, not a bound.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from orvs.survey import Survey
from orvs_validate.error_model import ErrorModel
from orvs_validate.predict import apply_bias, predict_angles

ArrayF = npt.NDArray[np.float64]
FLOOR0_DEG = 0.02  # starting error floor (deg), raised until chi-square is 1
ITERATIONS = 3  # relinearisations of the joint fit


@dataclass
class FitResult:
    roll_bias: float  # rad
    pitch_bias: float
    roll_bias_sigma: float
    pitch_bias_sigma: float
    offsets: ArrayF  # (K, 3) m NED
    offset_sigma: ArrayF  # (K, 3) m
    chi2_red: float
    rho: float
    fit_bias: bool
    success: bool
    message: str
    floor_deg: float = 0.0
    yaw_bias: float = 0.0
    yaw_bias_sigma: float = float("nan")
    bias_cov: ArrayF = field(default_factory=lambda: np.full((3, 3), np.nan))  # rad^2
    offset_cov: ArrayF = field(default_factory=lambda: np.zeros((0, 3, 3)))  # (K, 3, 3) m^2
    sigma_eff: ArrayF = field(default_factory=lambda: np.zeros((0, 2)))  # (n, 2) rad, weights used
    inflation: float = 1.0  # variance factor applied to the data (chi-square x autocorrelation)
    modelled: bool = False  # bias and offsets from the full error model (model_fit)
    # with it: each pass's GPS offset (m NED, at the pass middle) and velocity error
    # (m/s) as (K, 6), their covariance (K, 6, 6) and the middles (K,) s
    pass_gps: ArrayF = field(default_factory=lambda: np.zeros((0, 6)))
    pass_gps_cov: ArrayF = field(default_factory=lambda: np.zeros((0, 6, 6)))
    pass_mid_s: ArrayF = field(default_factory=lambda: np.zeros(0))


def joint_fit(
    q: ArrayF,
    p_ant: ArrayF,
    ax: ArrayF,
    ay: ArrayF,
    sx: ArrayF,
    sy: ArrayF,
    pass_id: npt.NDArray[np.int64],
    n_pass: int,
    survey: Survey,
    noise: ArrayF | None = None,
    *,
    t: ArrayF | None = None,
    model: ErrorModel | None = None,
) -> FitResult:
    """Bias (common) + per-pass GPS offsets (the grade's prior), see the module
    docstring. ``sx``/``sy``: per-sample 1-sigma of the weights before the floor
    (rad); ``noise`` (n, 2): the sensor's own part of it (default: sx, sy),
    kept with the floor as ``sigma_eff`` for averaging the residuals.

    With the sample times ``t`` (s) the bias, its covariance and the per-pass
    offsets come from the full error model instead (:func:`model_fit`,
    ``model`` or the survey's, :meth:`ErrorModel.from_survey`): per-pass offset
    and velocity error, the GPS's correlated per-fix error and the estimate's
    wander, with the sensor noise ``noise`` (default sx, sy) as the data's
    weights; ``sigma_eff``, ``floor_deg`` and ``inflation`` (the verdict's
    noise of the averaged residual) stay this docstring's."""
    k3 = 3 * n_pass
    npar = 3 + k3
    meas = np.stack([ax, ay], -1)
    s0 = np.stack([sx, sy], -1)
    # GPS prior precision: the absolute error of each pass's offset
    prior = np.zeros((npar, npar))
    idx = np.arange(3, npar)
    prior[idx, idx] = 1.0 / survey.gps_offset_sigma_m**2
    cache: dict[str, ArrayF] = {}

    def linearise(x: ArrayF) -> tuple[ArrayF, ArrayF, ArrayF, npt.NDArray[np.bool_]]:
        b, o = x[:3], x[3:].reshape(n_pass, 3)
        p0, a, j = _jacobians(q, p_ant, survey, np.broadcast_to(b, (len(q), 3)), o[pass_id])
        r = meas - p0  # (n, 2)
        fin = np.asarray(
            np.isfinite(r).all(1) & np.isfinite(a).all((1, 2)) & np.isfinite(j).all((1, 2)), bool
        )
        return np.where(fin[:, None], r, 0.0), a, j, fin

    def normal(r: ArrayF, a: ArrayF, j: ArrayF, wgt: ArrayF) -> tuple[ArrayF, ArrayF]:
        """Data part of the normal equations, by blocks (b,b), (b,o_k), (o_k,o_k)."""
        nrm = np.zeros((npar, npar))
        g = np.zeros(npar)
        nrm[:3, :3] = np.einsum("na,nai,naj->ij", wgt, a, a)
        g[:3] = np.einsum("na,nai,na->i", wgt, a, r)
        bo_k = np.zeros((n_pass, 3, 3))
        oo_k = np.zeros((n_pass, 3, 3))
        go_k = np.zeros((n_pass, 3))
        np.add.at(bo_k, pass_id, np.einsum("na,nai,naj->nij", wgt, a, j))
        np.add.at(oo_k, pass_id, np.einsum("na,nai,naj->nij", wgt, j, j))
        np.add.at(go_k, pass_id, np.einsum("na,nai,na->ni", wgt, j, r))
        for kk in range(n_pass):
            sl = slice(3 + 3 * kk, 6 + 3 * kk)
            nrm[:3, sl] = bo_k[kk]
            nrm[sl, :3] = bo_k[kk].T
            nrm[sl, sl] = oo_k[kk]
            g[sl] = go_k[kk]
        return nrm, g

    def solve(x: ArrayF, sig: ArrayF) -> tuple[ArrayF, bool]:
        """Gauss-Newton to convergence at fixed weights (nearly linear: a few steps)."""
        for _ in range(10):
            r, a, j, fin = linearise(x)
            wgt = np.where(fin[:, None], 1.0 / sig**2, 0.0)
            nrm, g = normal(r, a, j, wgt)
            try:
                step = np.linalg.solve(nrm + prior, g - prior @ x)
            except np.linalg.LinAlgError:
                return x, False
            x = x + step
            if np.max(np.abs(step[:3])) < 1e-8 and np.max(np.abs(step[3:]), initial=0) < 1e-5:
                break
        return x, True

    floor = np.radians(FLOOR0_DEG)
    s_w = np.hypot(s0, floor)
    x, ok = solve(np.zeros(npar), s_w)
    # raise the floor until the reduced chi-square is 1 (bisection), then refit
    r, a, j, fin = linearise(x)
    dof = max(int(2 * fin.sum()) - 3, 1)

    def chi2_at(f: float) -> float:
        return float(np.sum((r / np.hypot(s0, f)) ** 2 * fin[:, None]) / dof)

    if chi2_at(floor) > 1.0:
        lo, hi = floor, max(floor, float(np.sqrt(np.mean(r[fin] ** 2))) * 2.0)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if chi2_at(mid) > 1.0 else (lo, mid)
        floor = hi
        s_w = np.hypot(s0, floor)
        x, ok2 = solve(x, s_w)
        ok &= ok2
        r, a, j, fin = linearise(x)
    wgt = np.where(fin[:, None], 1.0 / s_w**2, 0.0)
    z = r * np.sqrt(wgt)
    chi2 = float(np.sum(z**2) / dof)
    rho = _lag1(z, pass_id)
    infl = max(chi2, 1.0) * (1 + rho) / (1 - rho)
    nrm, _g = normal(r, a, j, wgt)
    try:
        cov = np.linalg.inv(nrm / infl + prior)
    except np.linalg.LinAlgError:
        cov = np.full((npar, npar), np.nan)
        ok = False
    # the bias covariance is the larger of the posterior's and the delete-one-pass
    # jackknife's: an attitude error that wanders between passes is not in the model,
    # and only the pass-to-pass scatter of the estimate says how much it moves b^
    jk = _jackknife_bias(r, a, j, wgt, pass_id, n_pass, x[3:], 1.0 / survey.gps_offset_sigma_m**2)
    if np.isfinite(jk).all():
        scale = np.sqrt(np.maximum(np.diag(jk), np.diag(cov[:3, :3])) / np.diag(cov[:3, :3]))
        cov[:3, :] *= scale[:, None]
        cov[:, :3] *= scale[None, :]
    sig = np.hypot(s0 if noise is None else noise, floor)
    del cache
    # final covariance at the solution with the final weights
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    o = x[3:].reshape(n_pass, 3)
    ocov = np.stack([cov[3 + 3 * kk : 6 + 3 * kk, 3 + 3 * kk : 6 + 3 * kk] for kk in range(n_pass)])
    modelled = False
    pass_gps, pass_gps_cov = np.zeros((0, 6)), np.zeros((0, 6, 6))
    pass_mid = np.zeros(0)
    if t is not None:
        em = model or ErrorModel.from_survey(survey)
        nz = s0 if noise is None else noise
        mf = model_fit(t, q, p_ant, meas, nz, pass_id, n_pass, survey, em)
        b_m, bcov_m, o_m, ocov_m, chi2_m, ok_m = (
            mf.bias,
            mf.bias_cov,
            mf.offsets,
            mf.offset_cov,
            mf.chi2_red,
            mf.ok,
        )
        if ok_m and np.isfinite(bcov_m).all():
            x = np.concatenate([b_m, o_m.reshape(-1)])
            cov = np.zeros((npar, npar))
            cov[:3, :3] = bcov_m
            sd = np.sqrt(
                np.clip(np.r_[np.diag(bcov_m), np.diagonal(ocov_m, 0, 1, 2).reshape(-1)], 0, None)
            )
            o, ocov, chi2, modelled = o_m, ocov_m, chi2_m, True
            pass_gps, pass_gps_cov, pass_mid = mf.pass_gps, mf.pass_gps_cov, mf.mid
        ok &= ok_m
    return FitResult(
        roll_bias=float(x[0]),
        pitch_bias=float(x[1]),
        yaw_bias=float(x[2]),
        roll_bias_sigma=float(sd[0]),
        pitch_bias_sigma=float(sd[1]),
        yaw_bias_sigma=float(sd[2]),
        offsets=o,
        offset_sigma=sd[3:].reshape(n_pass, 3),
        chi2_red=chi2,
        rho=rho,
        fit_bias=True,
        success=ok and bool(np.isfinite(cov).all()),
        message=("converged" if ok else "singular normal equations")
        + (" (full error model)" if modelled else ""),
        floor_deg=float(np.degrees(floor)),
        bias_cov=np.asarray(cov[:3, :3], np.float64).copy(),
        modelled=modelled,
        pass_gps=pass_gps,
        pass_gps_cov=pass_gps_cov,
        pass_mid_s=pass_mid,
        offset_cov=ocov,
        sigma_eff=sig,
        inflation=float(infl),
    )


def _jackknife_bias(
    r: ArrayF,
    a: ArrayF,
    j: ArrayF,
    wgt: ArrayF,
    pass_id: npt.NDArray[np.int64],
    n_pass: int,
    off: ArrayF,
    prior_prec: float,
) -> ArrayF:
    """Delete-one-pass jackknife covariance (3, 3) of the bias, from the
    linearised problem at the solution with each pass's offset eliminated
    (Schur complement): pass k adds M_k to the bias information and g_k to its
    gradient (sum g_k = 0 at the solution), so without it the bias moves by
    -(M - M_k)^-1 g_k. nan when there are fewer than 3 passes."""
    if n_pass < 3:
        return np.full((3, 3), np.nan)
    bb = np.zeros((n_pass, 3, 3))
    bo = np.zeros((n_pass, 3, 3))
    oo = np.zeros((n_pass, 3, 3))
    gb = np.zeros((n_pass, 3))
    go = np.zeros((n_pass, 3))
    np.add.at(bb, pass_id, np.einsum("na,nai,naj->nij", wgt, a, a))
    np.add.at(bo, pass_id, np.einsum("na,nai,naj->nij", wgt, a, j))
    np.add.at(oo, pass_id, np.einsum("na,nai,naj->nij", wgt, j, j))
    np.add.at(gb, pass_id, np.einsum("na,nai,na->ni", wgt, a, r))
    np.add.at(go, pass_id, np.einsum("na,nai,na->ni", wgt, j, r))
    o = off.reshape(n_pass, 3)
    inv = np.linalg.inv(oo + prior_prec * np.eye(3))
    m_k = bb - bo @ inv @ np.swapaxes(bo, 1, 2)
    g_k = gb - np.einsum("kij,kj->ki", bo @ inv, go - prior_prec * o)
    m = m_k.sum(0)
    try:
        d = np.stack([-np.linalg.solve(m - m_k[k], g_k[k]) for k in range(n_pass)])
    except np.linalg.LinAlgError:
        return np.full((3, 3), np.nan)
    dc = d - d.mean(0)
    return (n_pass - 1) / n_pass * dc.T @ dc


def _lag1(z: ArrayF, pass_id: npt.NDArray[np.int64]) -> float:
    """Lag-1 autocorrelation of normalised residuals within passes, in [0, 0.95]."""
    same = pass_id[1:] == pass_id[:-1]
    if same.sum() <= 10:
        return 0.0
    rs = []
    for c in range(z.shape[1]):
        u, v = z[1:, c][same], z[:-1, c][same]
        den = np.sqrt(np.sum(u * u) * np.sum(v * v))
        rs.append(float(np.sum(u * v) / den) if den > 0 else 0.0)
    return float(np.clip(np.mean(rs), 0.0, 0.95))


def per_pass_offsets(
    q: ArrayF,
    p_ant: ArrayF,
    ax: ArrayF,
    ay: ArrayF,
    sx: ArrayF,
    sy: ArrayF,
    pass_id: npt.NDArray[np.int64],
    n_pass: int,
    survey: Survey,
) -> FitResult:
    """Most-likely GPS offset of each pass alone (thesis 7.4), robust
    least squares (soft-L1) per pass with the grade's prior; no bias."""
    from scipy.optimize import least_squares

    x = np.zeros((n_pass, 3))
    ok = True
    order = np.argsort(pass_id, kind="stable")
    bounds = np.searchsorted(pass_id[order], np.arange(n_pass + 1))
    for k in range(n_pass):
        i = order[bounds[k] : bounds[k + 1]]
        if len(i) == 0:
            continue

        def fun(o: ArrayF, i: npt.NDArray[np.int64] = i) -> ArrayF:
            px, py, _ = predict_angles(q[i], p_ant[i], survey, np.broadcast_to(o, (len(i), 3)))
            r = np.concatenate(
                [(ax[i] - px) / sx[i], (ay[i] - py) / sy[i], o / survey.gps_offset_sigma_m]
            )
            return np.nan_to_num(r, nan=0.0)

        res = least_squares(
            fun, np.zeros(3), method="trf", loss="soft_l1", f_scale=3.0, x_scale="jac"
        )
        x[k] = res.x
        ok &= bool(res.success)
    nan = float("nan")
    return FitResult(
        roll_bias=0.0,
        pitch_bias=0.0,
        roll_bias_sigma=nan,
        pitch_bias_sigma=nan,
        offsets=x,
        offset_sigma=np.zeros((n_pass, 3)),
        chi2_red=nan,
        rho=nan,
        fit_bias=False,
        success=ok,
        message="per-pass least squares",
    )


def _predict_per_sample(
    q: ArrayF, p_ant: ArrayF, survey: Survey, att: ArrayF, gps: ArrayF
) -> ArrayF:
    px, py, _ = predict_angles(apply_bias(q, att[:, 0], att[:, 1], att[:, 2]), p_ant, survey, gps)
    return np.stack([px, py], -1)


def _jacobians(
    q: ArrayF, p_ant: ArrayF, survey: Survey, att: ArrayF, gps: ArrayF
) -> tuple[ArrayF, ArrayF, ArrayF]:
    """Predicted angles (n, 2) about a per-sample attitude correction (n, 3: roll,
    pitch, yaw removed) and GPS offset (n, 3, m NED), and the Jacobians
    A = d/d(attitude) (n, 2, 3) and J = d/d(offset) (n, 2, 3), central differences."""
    p0 = _predict_per_sample(q, p_ant, survey, att, gps)
    a = np.empty((len(q), 2, 3))
    j = np.empty((len(q), 2, 3))
    hb, ho = 1e-4, 0.05
    for k in range(3):
        e = np.zeros(3)
        e[k] = hb
        a[:, :, k] = (
            _predict_per_sample(q, p_ant, survey, att + e, gps)
            - _predict_per_sample(q, p_ant, survey, att - e, gps)
        ) / (2 * hb)
        e[k] = ho
        j[:, :, k] = (
            _predict_per_sample(q, p_ant, survey, att, gps + e)
            - _predict_per_sample(q, p_ant, survey, att, gps - e)
        ) / (2 * ho)
    return p0, a, j


def model_fit(
    t: ArrayF,
    q: ArrayF,
    p_ant: ArrayF,
    meas: ArrayF,
    noise: ArrayF,
    pass_id: npt.NDArray[np.int64],
    n_pass: int,
    survey: Survey,
    model: ErrorModel,
) -> ModelFit:
    """The joint fit under the full error model (:mod:`orvs_validate.error_model`):
    Gauss-Newton about the per-sample corrections; covariances scaled by the
    reduced chi-square when above 1."""
    from orvs_validate import error_model as em

    lay = em.layout(t, pass_id, n_pass)
    x = np.zeros(lay.n_par)
    ok = True
    sol = None
    for it in range(ITERATIONS + 2):
        att, gps, _b = em.unpack(x, lay, t, pass_id)
        p0, a, j = _jacobians(q, p_ant, survey, att, gps)
        r = meas - p0
        fin = np.asarray(
            np.isfinite(r).all(1) & np.isfinite(a).all((1, 2)) & np.isfinite(j).all((1, 2)), bool
        )
        wgt = np.where(fin[:, None], 1.0 / noise**2, 0.0)
        r = np.where(fin[:, None], r, 0.0)
        a = np.where(fin[:, None, None], a, 0.0)
        j = np.where(fin[:, None, None], j, 0.0)
        last = it == ITERATIONS + 1
        sol = em.solve(r, a, j, wgt, t, pass_id, lay, model, x0=x, covariance=last)
        ok &= sol.ok
        if not sol.ok:
            break
        if last:
            break
        x = sol.x
    assert sol is not None
    # chi-square at the solution (the last solve's was at its start point)
    infl = max(sol.chi2_red, 1.0)
    kp = lay.col_pass(np.arange(n_pass))
    gp = x[kp[:, None] + np.arange(6)[None, :]]
    gc = sol.glob_cov
    pcov = (
        np.stack([gc[c : c + 6, c : c + 6] for c in kp]) * infl
        if gc is not None
        else np.full((n_pass, 6, 6), np.nan)
    )
    return ModelFit(
        bias=x[:3],
        bias_cov=sol.bias_cov * infl,
        offsets=gp[:, :3],
        offset_cov=sol.offset_cov * infl,
        pass_gps=gp,
        pass_gps_cov=pcov,
        mid=lay.mid,
        chi2_red=sol.chi2_red,
        ok=ok,
    )


@dataclass
class ModelFit:
    """:func:`model_fit`'s result (rad, m, m/s; covariances scaled by max(chi2, 1))."""

    bias: ArrayF  # (3,) roll, pitch, yaw
    bias_cov: ArrayF  # (3, 3)
    offsets: ArrayF  # (K, 3) NED at each pass middle
    offset_cov: ArrayF  # (K, 3, 3)
    pass_gps: ArrayF  # (K, 6) offset and velocity error
    pass_gps_cov: ArrayF  # (K, 6, 6)
    mid: ArrayF  # (K,) s, each pass's middle
    chi2_red: float
    ok: bool
