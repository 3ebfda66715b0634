"""The verdict of a validation: a sound bound on the attitude error, the
constant bias in it, and the variation within passes.

Bound (per sample i of pass k, axis a: x = body x-z plane ~ pitch, y = body
y-z plane ~ roll; angles rad). Measured minus predicted (GPS as logged) is

    d_i = E_i + J_i g_i + n_i

with E_i the attitude-estimate error seen in the angles, g_i the GPS error at
the antenna (m), J_i = d angles / d position and n_i the sensor noise. The
survey states the GPS's error model: g_i = o_k + w_i, an absolute error o_k ~
N(0, offset_sigma_m^2) per axis and a wander within the pass |w_i| <=
drift_rate x |t_i - t_mid,k|. Averaging d over ``SMOOTH_S`` within the pass
(the estimator's error is smooth, the sensor's noise is not; faster error
components are averaged) gives

    |E_i| <= |<d>_i| + K sqrt(J_i S J_i^T + sigma_<n>,i^2) + G_i

with S = offset_sigma_m^2 I, sigma_<n> the noise of the average (and, for a
separately recorded sensor, the angle rate x the clock alignment's 1-sigma
added in quadrature) and G_i =
|J_i| drift_rate |t_i - t_mid,k|. The bound is the maximum over samples and
axes, K = ``K_SIGMA``. It holds whatever the attitude error does and whatever
the GPS does within its stated model; nothing fitted enters it. With an RTK
GPS (2 cm at 40 m: 0.03 deg) it is the true error plus about a tenth of a
degree; with a COTS or thesis-grade GPS (metres) it is loose, honestly. The
thesis 7.4 figure instead removes a per-pass most-likely offset and with it
any constant bias (so it printed 1.2 deg for a 3 deg error): a comparison,
not a bound.

Bias: b^ +/- sigma_b from the joint fit (:func:`orvs_validate.fit.joint_fit`:
constant bias, per-pass offsets under the same prior). Each axis is
*separable* when its K sigma_b <= ``SEPARABLE_DEG`` (``SEPARABLE_YAW_DEG`` for
yaw; ``bias_separable_axes``);
``bias_separable`` means roll and pitch both are (the attitude the autopilot
flies on), otherwise "with this
GPS a constant bias up to K sigma_b deg cannot be told from a GPS offset";
its bound |b^| + K sigma_b. The joint fit assumes the bias constant; that is
why the attitude-error bound above does not use it (a wander between passes
would be absorbed by the offsets and missed). Yaw is reported where K
sigma_yaw <= ``YAW_OBSERVABLE_DEG`` (with one beacon a yaw error only rotates
the off-axis angles: weakly observable; a pair across the track sees it at
once, issue 14). With several beacons a per-pass GPS offset moves every
beacon's angles alike while a bias does not, which is what makes roll (pair)
or all three axes (square) separable without RTK; the attitude-error bound
above still uses only the GPS prior, never a fitted offset.

Fitted-offset bound, where the layout separates (issue 14): on a pass that saw
two or more beacons at once, a per-pass GPS offset moves every beacon alike
and a bias does not, so the joint fit under the full error model
(:mod:`orvs_validate.error_model`) knows the pass's offset o_k and velocity
error v_k to their posterior covariance C_k (which stays near the prior along
any direction the layout does not separate: the pair's along-track offset).
There the GPS term uses them:

    |E_i| <= |<d - J g^>_i| + K sqrt( (sqrt(J_i C_i J_i^T) + |J_i| sigma_w)^2
                                      + sigma_<n>,i^2 )

with g^_i = o_k + v_k (t_i - t_mid,k), C_i its covariance and sigma_w the
GPS's per-fix error (``[gps] noise_m``, its prior: not fitted, added in
amplitude, not in quadrature, since its posterior is correlated with the
offset's). The per-sample bound is the smaller of this and the prior bound
above (each holds on its own). One-beacon passes keep the prior bound: there
a fitted offset absorbs any constant bias (the issue-11 finding).

Within-pass variation V_a = max_i ( |<r>_i| + K sigma_<n>,i + G_i ) with r the
joint fit's residual (constant bias and per-pass offset removed, the thesis
7.4 method with the bias modelled, noise-averaged): how far the error moves
beyond a constant within the passes. A description, not a bound on the
attitude error. So  bound ~ |b| + K sigma_b + V  when the GPS is tight, and
the bound grows to the GPS prior when it is not.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

from orvs_validate.fit import FitResult

ArrayF = npt.NDArray[np.float64]
K_SIGMA = 3.0  # sigmas in every bound
SMOOTH_S = 0.5  # window of the within-pass average (s): variations faster than this are averaged
SEPARABLE_DEG = (
    0.35  # K sigma_b at most this (the thesis's expected roll accuracy) to call the bias known
)
SEPARABLE_YAW_DEG = 0.58  # likewise for yaw: the thesis's expected yaw accuracy (7.3)
YAW_OBSERVABLE_DEG = 3.0
D = np.degrees


@dataclass
class Verdict:
    attitude_error_bound_deg: float
    attitude_error_bound_axes_deg: dict[str, float]  # roll (y-z plane), pitch (x-z plane)
    bias_deg: dict[str, float]
    bias_sigma_deg: dict[str, float]
    bias_bound_deg: dict[str, float]  # |b| + K sigma_b
    bias_separable: bool
    within_pass_variation_deg: dict[str, float]
    within_expected: str  # "yes", "no" or "undetermined"
    k_sigma: float
    text: str
    bias_separable_axes: dict[str, bool] | None = (
        None  # per observable axis: K sigma_b <= SEPARABLE_DEG
    )
    bound_fitted_gps: bool = False  # the bound used fitted GPS offsets (several beacons)

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def smooth_in_passes(
    v: ArrayF, t: ArrayF, pass_id: npt.NDArray[np.int64], window_s: float = SMOOTH_S
) -> tuple[ArrayF, npt.NDArray[np.int64]]:
    """Centred moving average of ``v`` (n, m) over ``window_s`` within each
    pass (samples in time order per pass), and the samples averaged (n,);
    near a run's ends the window shrinks symmetrically (unbiased on a ramp)."""
    n = len(t)
    if n == 0:
        return v.copy(), np.zeros(0, np.int64)
    dt = np.diff(t)
    same = pass_id[1:] == pass_id[:-1]
    step = float(np.median(dt[same])) if same.any() else 1.0
    h = max(round(window_s / step / 2), 0)
    brk = np.flatnonzero(~same) + 1
    first = np.concatenate([[0], brk])
    last = np.concatenate([brk, [n]]) - 1
    run = np.repeat(np.arange(len(first)), np.diff(np.concatenate([first, [n]])))
    start = first[run]
    stop = last[run]
    i = np.arange(n)
    # the window stays centred at a run's ends (narrower there, not one-sided):
    # a one-sided average lags an error that ramps along the pass (a yaw bias
    # on an off-axis beacon: 0.1 deg short of the truth at 5 deg in the matrix)
    hh = np.minimum(h, np.minimum(i - start, stop - i))
    lo = i - hh
    hi = i + hh
    cs = np.concatenate([np.zeros((1, *v.shape[1:])), np.cumsum(v, axis=0)])
    cnt = hi - lo + 1
    shape = (n,) + (1,) * (v.ndim - 1)
    return (cs[hi + 1] - cs[lo]) / cnt.reshape(shape), cnt


def noise_of_average(
    sig: ArrayF, t: ArrayF, pass_id: npt.NDArray[np.int64], inflation: float
) -> ArrayF:
    """1-sigma of the moving average of noise with per-sample sigma ``sig``
    (n, m): sqrt(mean sigma^2 / count), times sqrt(inflation) (the fit's
    chi-square and autocorrelation factor), the factor capped at the count
    (fully correlated samples average to no gain, never to a loss)."""
    s2, cnt = smooth_in_passes(sig**2, t, pass_id)
    c = cnt[:, None].astype(float)
    return np.sqrt(s2 / c * np.minimum(inflation, c))


def verdict(
    *,
    t: ArrayF,
    pass_id: npt.NDArray[np.int64],
    d_raw: ArrayF,
    resid: ArrayF,
    jac_pos: ArrayF,
    wander: ArrayF,
    fit: FitResult,
    gps_sigma_m: float,
    expected_deg: dict[str, float],
    n_pass: int,
    timing: ArrayF | None = None,
    gps_fit: tuple[ArrayF, ArrayF] | None = None,
    gps_noise_m: float = 0.0,
) -> tuple[Verdict, dict[str, ArrayF]]:
    """The verdict. ``d_raw`` (n, 2): measured minus predicted from the
    attitude as estimated and the GPS as logged; ``resid`` (n, 2): the joint
    fit's residual (its bias and offsets removed); ``jac_pos`` (n, 2, 3) rad/m;
    ``wander`` (n, 2) the within-pass GPS band G_i (rad); ``gps_sigma_m`` the
    stated absolute GPS 1-sigma; ``timing`` (n, 2) the 1-sigma of the angles from
    the clock alignment's uncertainty (angle rate x time sigma; zero on a
    shared clock); ``gps_fit`` ((n, 3) m, (n, 3, 3) m^2): the fitted GPS
    correction and its covariance per sample where the layout separates it
    (nan elsewhere; :func:`fitted_gps`), with ``gps_noise_m`` the per-fix
    error it leaves. Returns the verdict and per-sample arrays
    (estimate, sd, bound; rad) for the plots."""
    var_gps = gps_sigma_m**2 * np.sum(jac_pos**2, axis=2)  # J S J^T, S = sigma^2 I
    e_hat, _ = smooth_in_passes(d_raw, t, pass_id)
    sd_noise = noise_of_average(fit.sigma_eff, t, pass_id, fit.inflation)
    tim2 = 0.0 if timing is None else timing**2
    sd = np.sqrt(var_gps + sd_noise**2 + tim2)
    k = K_SIGMA
    b_i = np.abs(e_hat) + k * sd + wander
    b_i = np.where(np.isfinite(b_i), b_i, np.inf)
    n_fitted = 0
    if gps_fit is not None:
        corr, ccov = gps_fit
        have = np.asarray(np.isfinite(corr).all(1) & np.isfinite(ccov).all((1, 2)), bool)
        if have.any():
            c0 = np.where(have[:, None], corr, 0.0)
            e_fit, _ = smooth_in_passes(d_raw - np.einsum("nak,nk->na", jac_pos, c0), t, pass_id)
            jcj = np.einsum(
                "nak,nkl,nal->na", jac_pos, np.where(have[:, None, None], ccov, 0.0), jac_pos
            )
            g_amp = np.sqrt(np.clip(jcj, 0, None)) + gps_noise_m * np.linalg.norm(jac_pos, axis=2)
            sd_fit = np.sqrt(g_amp**2 + sd_noise**2 + tim2)
            b_fit = np.abs(e_fit) + k * sd_fit
            use = have[:, None] & np.isfinite(b_fit) & (b_fit < b_i)
            b_i = np.where(use, b_fit, b_i)
            e_hat = np.where(use, e_fit, e_hat)
            sd = np.where(use, sd_fit, sd)
            n_fitted = len(np.unique(pass_id[have]))
    axes = {"pitch": float(D(np.max(b_i[:, 0]))), "roll": float(D(np.max(b_i[:, 1])))}
    bound = max(axes.values())
    r_hat, _ = smooth_in_passes(resid, t, pass_id)
    v_i = np.abs(r_hat) + k * sd_noise + wander
    within = {"pitch": float(D(np.max(v_i[:, 0]))), "roll": float(D(np.max(v_i[:, 1])))}

    sig = {"roll": fit.roll_bias_sigma, "pitch": fit.pitch_bias_sigma, "yaw": fit.yaw_bias_sigma}
    val = {"roll": fit.roll_bias, "pitch": fit.pitch_bias, "yaw": fit.yaw_bias}
    keep = ["roll", "pitch"]
    if np.isfinite(sig["yaw"]) and k * D(sig["yaw"]) <= YAW_OBSERVABLE_DEG:
        keep.append("yaw")
    bias = {a: float(D(val[a])) for a in keep}
    bsig = {a: float(D(sig[a])) for a in keep}
    bbound = {a: abs(bias[a]) + k * bsig[a] for a in keep}
    hidden = max(k * bsig["roll"], k * bsig["pitch"])
    separable = bool(np.isfinite(hidden) and hidden <= SEPARABLE_DEG)
    lim_sep = {"roll": SEPARABLE_DEG, "pitch": SEPARABLE_DEG, "yaw": SEPARABLE_YAW_DEG}
    sep_axes = {a: bool(np.isfinite(bsig[a]) and k * bsig[a] <= lim_sep[a]) for a in keep}
    # against the expected accuracy (1-sigma RMS, thesis 7.3): K sigma of it
    lim = {a: k * expected_deg[a] for a in ("roll", "pitch")}
    if all(axes[a] <= lim[a] for a in lim):
        within_exp = "yes"
    elif any(abs(bias[a]) - k * bsig[a] > lim[a] for a in lim):
        within_exp = "no"
    else:
        within_exp = "undetermined"
    bias_txt = ", ".join(f"{a} {bias[a]:+.2f} +/- {bsig[a]:.2f}" for a in keep)
    parts = [
        # the bound holds at every measurement (bias + within-pass variation +
        # the GPS's per-fix error), so it can be far wider than the bias's interval
        f"Attitude-estimate error at any measurement <= {bound:.2f} deg (roll "
        f"{axes['roll']:.2f}, pitch "
        f"{axes['pitch']:.2f}; {k:g}-sigma bound over {n_pass} passes"
        + ("; GPS offsets fitted where the beacons separate them" if n_fitted else "")
        + ")."
    ]
    if separable:
        parts.append(f"Constant bias {bias_txt} deg (1-sigma), told apart from the GPS.")
    elif any(sep_axes.values()):
        told = [a for a in keep if sep_axes[a]]
        rest = [a for a in keep if not sep_axes[a]]
        parts.append(
            "Constant bias "
            + ", ".join(f"{a} {bias[a]:+.2f} +/- {bsig[a]:.2f}" for a in told)
            + " deg (1-sigma), told apart from the GPS by the beacon layout; with this GPS a "
            f"{' or '.join(rest)} bias up to {max(k * bsig[a] for a in rest):.2f} deg cannot be "
            "told from a GPS offset (fitted: "
            + ", ".join(f"{a} {bias[a]:+.2f} +/- {bsig[a]:.2f}" for a in rest)
            + " deg)."
        )
    else:
        clock = timing is not None and bool(np.any(timing > 0))
        parts.append(
            f"With this GPS{' and the estimated sensor clock' if clock else ''} a constant bias "
            f"up to {hidden:.2f} deg cannot be told from a GPS offset"
            f"{' or a clock error' if clock else ''} (fitted: {bias_txt} deg, 1-sigma)."
        )
    parts.append(
        f"Within passes the error varies by <= {max(within.values()):.2f} deg beyond the bias."
    )
    parts.append(
        {
            "yes": f"Within the expected accuracy ({k:g} x {expected_deg['roll']:.2f} roll, "
            f"{k:g} x {expected_deg['pitch']:.2f} pitch deg).",
            "no": "Outside the expected accuracy: the bias alone exceeds it "
            f"({k:g} x {expected_deg['roll']:.2f} roll, "
            f"{k:g} x {expected_deg['pitch']:.2f} pitch deg).",
            "undetermined": "Whether it is within the expected accuracy "
            f"({k:g} x {expected_deg['roll']:.2f} roll, {k:g} x {expected_deg['pitch']:.2f} pitch deg) "
            "cannot be decided with this bound.",
        }[within_exp]
    )
    v = Verdict(
        attitude_error_bound_deg=bound,
        attitude_error_bound_axes_deg=axes,
        bias_deg=bias,
        bias_sigma_deg=bsig,
        bias_bound_deg=bbound,
        bias_separable=separable,
        within_pass_variation_deg=within,
        within_expected=within_exp,
        k_sigma=k,
        text=" ".join(parts),
        bias_separable_axes=sep_axes,
        bound_fitted_gps=n_fitted > 0,
    )
    return v, {"estimate": e_hat, "sd": sd, "bound": b_i}


def fitted_gps(
    fit: FitResult,
    t: ArrayF,
    pass_index: npt.NDArray[np.int64],
    beacon_index: npt.NDArray[np.int64],
) -> tuple[ArrayF, ArrayF] | None:
    """The fitted GPS correction g^_i = o_k + v_k (t_i - t_mid,k) (n, 3) m and its
    covariance (n, 3, 3) on every sample of a pass that saw two or more
    beacons (nan elsewhere): where the layout separates the offset from the
    bias. None without the full error model's fit."""
    if not fit.modelled or len(fit.pass_gps) == 0:
        return None
    n = len(t)
    corr = np.full((n, 3), np.nan)
    cov = np.full((n, 3, 3), np.nan)
    for k in range(len(fit.pass_gps)):
        m = pass_index == k
        if not m.any() or len(np.unique(beacon_index[m])) < 2:
            continue
        dt = t[m] - fit.pass_mid_s[k]
        o, v = fit.pass_gps[k, :3], fit.pass_gps[k, 3:]
        corr[m] = o[None, :] + dt[:, None] * v[None, :]
        c = fit.pass_gps_cov[k]
        cov[m] = (
            c[None, :3, :3]
            + dt[:, None, None] * (c[None, :3, 3:] + c[None, 3:, :3])
            + dt[:, None, None] ** 2 * c[None, 3:, 3:]
        )
    return corr, cov
