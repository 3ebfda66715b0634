"""The error model of a validation flight, and the one least-squares solve
that both the fit (:func:`orvs_validate.fit.joint_fit`) and the layout planner
(:func:`orvs_validate.beacon_plan.plan` with ``model=``) use, so the planner's
1-sigma is the fit's own posterior on the planner's geometry (issue 14: the
planner is the oracle, the two must share their assumptions).

What is measured minus predicted, per sample i (time t_i, pass k, axis c of
the sensor's two angles, rad)::

    d_i = A_i (b + a(t_i) + f(t_i)) + J_i (o_k + v_k (t_i - t_mid,k) + w(t_i)) + n_i

- ``b`` (roll, pitch, yaw; rad): the constant attitude-estimate bias, flat
  prior (nothing is assumed about it);
- ``o_k``, ``v_k`` (NED m, m/s): the GPS position offset and velocity error of
  pass k about its middle, independent per pass with the GPS grade's 1-sigma
  (``[gps] offset_sigma_m``, ``drift_rate_mps``): the planner's per-pass model
  (thesis 7.4 fits a per-pass drift); independent per pass is conservative;
- ``w(t)`` (NED m): the GPS's per-fix error beyond a pass's offset and drift, a
  first-order Gauss-Markov (Ornstein-Uhlenbeck) process, 1-sigma
  ``[gps] noise_m``, correlation time ``noise_corr_s``, continuous across the
  flight. A single-frequency receiver's position error is temporally
  correlated, not white: an OU or autoregressive model fits stationary L1 GPS
  series far better than white noise (Soundy et al., "Comparison of Enhanced
  Noise Model Performance Based on Analysis of Civilian GPS Data", Sensors
  20(21) 6050, 2020, doi:10.3390/s20216050); the slow part of it is the
  per-pass offset and drift above, the fast part (the roughness a pass's
  offset + drift cannot follow) is ``w``;
- ``a(t)``, ``f(t)`` (roll, pitch, yaw; rad): the attitude estimate's own
  error beyond the constant, a slow and a fast Gauss-Markov process
  (``[estimate] wander_deg`` / ``wander_corr_s``, ``noise_deg`` /
  ``noise_corr_s``), continuous across the flight: a wander that persists
  from pass to pass is not a constant bias, and only its prior tells them
  apart;
- ``n_i``: the sensor's white noise (its SNR-based 1-sigma).

``A_i = d angles / d (roll, pitch, yaw)``, ``J_i = d angles / d antenna
position`` (rad/m). The Gauss-Markov processes are sampled at every distinct
measurement instant (several beacons measured at one instant share them: a
per-fix GPS error moves every beacon alike, a bias does not, which is what
separates them); their prior precision is tridiagonal, so the normal
equations are sparse and solved exactly (SuperLU). The posterior covariance
of ``b`` is the bias block of the inverse; it is scaled by the reduced
chi-square when that exceeds 1 (a model that lacks something is not trusted
beyond what the data show).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from orvs.survey import Survey

ArrayF = npt.NDArray[np.float64]
ArrayI = npt.NDArray[np.int64]
FLAT = 1e-6  # prior precision of the bias (rad^-2): flat for any bias below tens of degrees


@dataclass(frozen=True)
class ErrorModel:
    """1-sigma and correlation times of every error the fit models (SI: m,
    m/s, rad, s). ``att_*_rad``: roll, pitch, yaw."""

    gps_offset_m: float
    gps_velocity_mps: float
    gps_noise_m: float = 0.0
    gps_noise_corr_s: float = 1.0
    att_wander_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    att_wander_corr_s: float = 60.0
    att_noise_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    att_noise_corr_s: float = 0.1

    @classmethod
    def from_grade(cls, grade: str) -> ErrorModel:
        """A survey's model with only ``[gps] grade`` given (every other key its default)."""
        from orvs.survey import GPS_GRADE_DEFAULTS, SCHEMA

        g = GPS_GRADE_DEFAULTS[grade]
        est = {k: v[1] for k, v in SCHEMA["estimate"].items()}
        return cls(
            gps_offset_m=g["offset_sigma_m"],
            gps_velocity_mps=g["drift_rate_mps"],
            gps_noise_m=g["noise_m"],
            gps_noise_corr_s=g["noise_corr_s"],
            att_wander_rad=_rad3(est["wander_deg"]),
            att_wander_corr_s=float(est["wander_corr_s"]),  # type: ignore[arg-type]
            att_noise_rad=_rad3(est["noise_deg"]),
            att_noise_corr_s=float(est["noise_corr_s"]),  # type: ignore[arg-type]
        )

    @classmethod
    def from_survey(cls, survey: Survey) -> ErrorModel:
        """The survey's stated model (``[gps]``, ``[estimate]``; orvs/survey.py)."""
        return cls(
            gps_offset_m=survey.gps_offset_sigma_m,
            gps_velocity_mps=survey.gps_drift_rate_mps,
            gps_noise_m=survey.gps_noise_m,
            gps_noise_corr_s=survey.gps_noise_corr_s,
            att_wander_rad=_rad3(survey.wander_deg),
            att_wander_corr_s=survey.wander_corr_s,
            att_noise_rad=_rad3(survey.att_noise_deg),
            att_noise_corr_s=survey.att_noise_corr_s,
        )


def _rad3(v: object) -> tuple[float, float, float]:
    a = np.radians(np.asarray(v, float).reshape(3))
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass
class Layout:
    """Where each sample's parameters live in the state vector."""

    n_pass: int
    inst: ArrayI  # (n,) index of each sample's instant
    t_inst: ArrayF  # (M,) s, sorted
    mid: ArrayF  # (K,) s, each pass's middle

    @property
    def n_par(self) -> int:
        return 3 + 6 * self.n_pass + 9 * len(self.t_inst)

    def col_pass(self, k: ArrayI) -> ArrayI:
        return 3 + 6 * k

    def col_inst(self, j: ArrayI) -> ArrayI:
        return 3 + 6 * self.n_pass + 9 * j


def layout(t: ArrayF, pass_id: ArrayI, n_pass: int) -> Layout:
    """Instants (distinct sample times, 1 us) and the pass middles."""
    key = np.round(np.asarray(t, float) * 1e6)
    u, inst = np.unique(key, return_inverse=True)
    mid = np.zeros(n_pass)
    for k in range(n_pass):
        m = pass_id == k
        if m.any():
            mid[k] = 0.5 * (t[m].min() + t[m].max())
    return Layout(n_pass=n_pass, inst=inst.astype(np.int64), t_inst=u * 1e-6, mid=mid)


def _ou_precision(t: ArrayF, sigma: float, tau: float) -> tuple[ArrayF, ArrayF]:
    """Tridiagonal prior precision of a stationary first-order Gauss-Markov
    process sampled at sorted times ``t`` (1-sigma ``sigma``, time constant
    ``tau``): its diagonal and off-diagonal. x_0 ~ N(0, sigma^2) and each
    x_j - phi_j x_(j-1) ~ N(0, sigma^2 (1 - phi_j^2)), phi_j = exp(-dt_j / tau)."""
    m = len(t)
    phi = np.exp(-np.diff(t) / tau)
    q = 1.0 / (sigma**2 * np.maximum(1.0 - phi**2, 1e-12))  # precision of each innovation
    diag = np.zeros(m)
    diag[0] = 1.0 / sigma**2
    diag[1:] += q
    diag[:-1] += q * phi**2
    off = -q * phi
    return diag, off


def prior_precision(lay: Layout, model: ErrorModel) -> tuple[ArrayI, ArrayI, ArrayF]:
    """COO triplets of the prior precision P."""
    rows: list[ArrayI] = []
    cols: list[ArrayI] = []
    vals: list[ArrayF] = []

    def add(r: ArrayI, c: ArrayI, v: ArrayF) -> None:
        rows.append(np.asarray(r, np.int64))
        cols.append(np.asarray(c, np.int64))
        vals.append(np.asarray(v, float))

    add(np.arange(3), np.arange(3), np.full(3, FLAT))
    kp = lay.col_pass(np.arange(lay.n_pass))
    for a in range(3):
        add(kp + a, kp + a, np.full(lay.n_pass, max(model.gps_offset_m, 1e-4) ** -2))
        add(kp + 3 + a, kp + 3 + a, np.full(lay.n_pass, max(model.gps_velocity_mps, 1e-4) ** -2))
    j = lay.col_inst(np.arange(len(lay.t_inst)))
    sig = [model.gps_noise_m] * 3 + list(model.att_wander_rad) + list(model.att_noise_rad)
    tau = (
        [model.gps_noise_corr_s] * 3 + [model.att_wander_corr_s] * 3 + [model.att_noise_corr_s] * 3
    )
    for s in range(9):
        c = j + s
        if sig[s] <= 0 or len(c) == 0:
            add(c, c, np.full(len(c), 1e12))  # not modelled: held at zero
            continue
        diag, off = _ou_precision(lay.t_inst, sig[s], tau[s])
        add(c, c, diag)
        add(c[1:], c[:-1], off)
        add(c[:-1], c[1:], off)
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def design(
    a: ArrayF, j: ArrayF, t: ArrayF, pass_id: ArrayI, lay: Layout
) -> tuple[ArrayI, ArrayI, ArrayF]:
    """COO triplets of the design matrix H (rows 2i + axis)."""
    n = len(t)
    row = np.repeat(np.arange(2 * n), 18).reshape(n, 2, 18)
    col = np.empty((n, 2, 18), np.int64)
    val = np.empty((n, 2, 18))
    kp = lay.col_pass(pass_id)[:, None, None]
    ji = lay.col_inst(lay.inst)[:, None, None]
    r3 = np.arange(3)[None, None, :]
    dt = (t - lay.mid[pass_id])[:, None, None]
    blocks = [
        (r3 + 0 * kp, a),  # b
        (kp + r3, j),  # o_k
        (kp + 3 + r3, j * dt),  # v_k
        (ji + r3, j),  # w
        (ji + 3 + r3, a),  # slow attitude wander
        (ji + 6 + r3, a),  # fast attitude noise
    ]
    for s, (c, v) in enumerate(blocks):
        col[:, :, 3 * s : 3 * s + 3] = np.broadcast_to(c, (n, 2, 3))
        val[:, :, 3 * s : 3 * s + 3] = v
    return row.reshape(-1), col.reshape(-1), val.reshape(-1)


@dataclass
class Solution:
    x: ArrayF  # (n_par,) the step (or the estimate, from a zero start)
    bias_cov: ArrayF  # (3, 3) rad^2
    offset_cov: ArrayF  # (K, 3, 3) m^2 of each pass's o_k
    chi2_red: float
    ok: bool
    glob_cov: ArrayF | None = None  # (3 + 6K)^2: bias and every pass's (o_k, v_k)


def solve(
    r: ArrayF,
    a: ArrayF,
    j: ArrayF,
    wgt: ArrayF,
    t: ArrayF,
    pass_id: ArrayI,
    lay: Layout,
    model: ErrorModel,
    x0: ArrayF | None = None,
    covariance: bool = True,
) -> Solution:
    """One Gauss-Newton step of the regularised problem about ``x0``: ``r``
    (n, 2) measured minus predicted at x0 (or (s, n, 2): s sets at once, x
    then (s, n_par)), ``a``/``j`` (n, 2, 3) its Jacobians,
    ``wgt`` (n, 2) 1/sigma^2 (0: not used). Returns x0 + step, the bias and
    per-pass offset covariances and the reduced chi-square at x0 (data and
    prior, 2n - 3 degrees of freedom)."""
    import scipy.sparse as sp

    n_par = lay.n_par
    x0 = np.zeros(n_par) if x0 is None else x0
    hr, hc, hv = design(a, j, t, pass_id, lay)
    h = sp.csr_matrix((hv, (hr, hc)), shape=(2 * len(t), n_par))
    w = wgt.reshape(-1)
    pr, pc, pv = prior_precision(lay, model)
    p = sp.csr_matrix((pv, (pr, pc)), shape=(n_par, n_par))
    hw = h.T.multiply(w[None, :]).tocsr()
    nrm = (hw @ h + p).tocsr()
    many = r.ndim == 3  # (s, n, 2): s residual sets, one factorisation
    rr = r.reshape(r.shape[0], -1).T if many else r.reshape(-1)
    g = hw @ rr - (p @ x0)[:, None] if many else hw @ rr - p @ x0
    n_used = int(np.count_nonzero(w))
    r0 = rr[:, 0] if many else rr
    chi2 = float((r0**2 @ w + x0 @ (p @ x0)) / max(n_used - 3, 1))
    try:
        step, cols = _schur_solve(nrm, g, 3 + 6 * lay.n_pass, covariance)
    except (np.linalg.LinAlgError, ValueError):
        nan = np.full((3, 3), np.nan)
        return Solution(x0, nan, np.full((lay.n_pass, 3, 3), np.nan), float("nan"), False)
    if many:
        step = step.T  # (s, n_par)
    if cols is None:
        return Solution(x0 + step, np.full((3, 3), np.nan), np.zeros((0, 3, 3)), chi2, True)
    bias_cov = cols[:3, :3]
    kp = lay.col_pass(np.arange(lay.n_pass))
    ocov = np.stack([cols[kp[k] : kp[k] + 3, kp[k] : kp[k] + 3] for k in range(lay.n_pass)])
    return Solution(x0 + step, 0.5 * (bias_cov + bias_cov.T), ocov, chi2, True, cols)


def _schur_solve(
    nrm: object, g: ArrayF, n_glob: int, covariance: bool, chunk: int = 64
) -> tuple[ArrayF, ArrayF | None]:
    """Solve the normal equations N x = g whose first ``n_glob`` unknowns are
    the flight's and the passes' (dense) and the rest the instants' states
    (banded: half-bandwidth 9, each instant's 9 states coupled to their own
    process at the next instant). Banded Cholesky of the instants' block and a
    dense Schur complement built ``chunk`` columns at a time (an hour's flight
    has ~500 global unknowns and ~65,000 banded ones: never the whole
    65,000 x 500 block in memory); returns x and, with ``covariance``, the
    global block of N^-1."""
    import scipy.linalg as sl
    import scipy.sparse as sp

    n = sp.csr_matrix(nrm)
    m = n.shape[0]
    s_ = slice(n_glob, m)
    n_pp = n[:n_glob, :n_glob].toarray()
    n_sp = sp.csc_matrix(n[s_, :n_glob])
    n_ss = sp.dia_matrix(n[s_, s_])
    u = 9
    ab = np.zeros((u + 1, m - n_glob))
    for off in range(u + 1):  # upper form: ab[u - off, j] = N[j - off, j]
        ab[u - off, off:] = n_ss.diagonal(off)
    cho = (sl.cholesky_banded(ab, lower=False, check_finite=False), False)
    g2 = g.reshape(m, -1)
    schur = n_pp.copy()
    for c0 in range(0, n_glob, chunk):
        c1 = min(c0 + chunk, n_glob)
        y = sl.cho_solve_banded(cho, n_sp[:, c0:c1].toarray(), check_finite=False)
        schur[:, c0:c1] -= n_sp.T @ y
    z = sl.cho_solve_banded(cho, g2[n_glob:], check_finite=False)
    xg = np.linalg.solve(schur, g2[:n_glob] - n_sp.T @ z)
    xs = sl.cho_solve_banded(cho, g2[n_glob:] - n_sp @ xg, check_finite=False)
    cov = np.linalg.inv(schur) if covariance else None
    x = np.concatenate([xg, xs])
    return (x if g.ndim == 2 else x[:, 0]), cov


def unpack(x: ArrayF, lay: Layout, t: ArrayF, pass_id: ArrayI) -> tuple[ArrayF, ArrayF, ArrayF]:
    """Per sample: attitude correction (n, 3) rad (b + a + f), GPS correction
    (n, 3) m (o_k + v_k dt + w), and the bias (3,)."""
    b = x[:3]
    kp = lay.col_pass(pass_id)
    ji = lay.col_inst(lay.inst)
    dt = (t - lay.mid[pass_id])[:, None]
    r3 = np.arange(3)[None, :]
    gps = x[kp[:, None] + r3] + x[kp[:, None] + 3 + r3] * dt + x[ji[:, None] + r3]
    att = b[None, :] + x[ji[:, None] + 3 + r3] + x[ji[:, None] + 6 + r3]
    return att, gps, b
