"""Magnetometer calibration (thesis 7.1.2) and the roll-diversity check (7.1.3).

Model (Eq. 7.1/7.2): h_meas = A_e h_earth,B + b_e + noise; calibrated
h_cal = A_cal (h_meas + b_cal), with A_cal ~ A_e^-1 and b_cal ~ -b_e.

- 3 coefficients (Eq. 7.3, 7.4): with A_e ~ I, |h_i - b_e| is constant, so
  |h_1|^2 - |h_2|^2 = 2 (h_1 - h_2) . b_e for every pair of samples: linear least squares.
- 12 coefficients (Eq. 7.5 - 7.8): Gauss-Newton on |h_earth|^2 - |h_cal,k|^2 with the
  Jacobian of |h_cal|^2 in the 9 elements of A_cal and the 3 of b_cal, from A_cal = I,
  b_cal = 0. A_cal is determined up to a rotation (the magnitude cannot see one);
  minimum-norm steps from I keep it near the symmetric solution, reported too.

Units: gauss (any consistent unit works; ``field_gauss`` sets the scale of A_cal).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from orvs.errors import OrvsError

ArrayF = npt.NDArray[np.float64]
# the Earth's field is 0.25-0.65 G at the surface (IGRF): a calibrated magnitude
# outside this is a failed fit, not a place on Earth
PLAUSIBLE_FIELD_G = (0.2, 0.7)
# smallest eigenvalue of the scatter of the raw field directions (uncentred):
# sin^2(cone half-angle) / 2, 0 when the vehicle never turned; 0.005 is a 6 deg cone
MIN_DIRECTION_EIG = 0.005


@dataclass
class MagCal:
    method: str  # "3" or "12"
    a_cal: ArrayF  # (3, 3)
    b_cal: ArrayF  # (3,)
    iterations: int
    converged: bool
    magnitude_std_before: float  # gauss
    magnitude_std_after: float
    magnitude_mean_after: float

    def apply(self, h: npt.ArrayLike) -> ArrayF:
        return (np.asarray(h, float) + self.b_cal) @ self.a_cal.T

    def to_dict(self) -> dict[str, object]:
        return {
            "method": self.method,
            "A_cal": self.a_cal.tolist(),
            "b_cal_gauss": self.b_cal.tolist(),
            "iterations": self.iterations,
            "converged": self.converged,
            "magnitude_std_before_gauss": self.magnitude_std_before,
            "magnitude_std_after_gauss": self.magnitude_std_after,
            "magnitude_mean_after_gauss": self.magnitude_mean_after,
        }


@dataclass
class Diversity:
    """How well the samples cover orientations. ``roll_span_deg`` needs the
    accelerometer (stationary poses); ``direction_eig_min`` is the smallest
    eigenvalue of the scatter of the field directions (1/3 when uniform)."""

    direction_eig_min: float
    roll_span_deg: float | None
    warnings: list[str] = field(default_factory=list)


def _check(h_in: npt.ArrayLike, what: str) -> ArrayF:
    h: ArrayF = np.asarray(h_in, float)
    if h.ndim != 2 or h.shape[1] != 3:
        raise OrvsError(f"{what}: expected magnetometer samples of shape (n, 3), got {h.shape}")
    ok = np.isfinite(h).all(axis=1)
    h = h[ok]
    if len(h) < 12:
        raise OrvsError(f"{what}: {len(h)} finite magnetometer samples; need at least 12")
    return h


def direction_spread(h_in: npt.ArrayLike) -> tuple[float, float]:
    """(smallest eigenvalue of the scatter of the raw field directions h/|h|,
    the half-angle in deg of the cone they span). Raw, not centred: centred
    noise of a stationary log points everywhere, its directions do not."""
    h = _check(h_in, "magnetometer")
    u = h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-12)
    eig = float(np.linalg.eigvalsh(u.T @ u / len(u))[0])
    return eig, float(np.degrees(np.arcsin(min(1.0, np.sqrt(2.0 * max(eig, 0.0))))))


def require_diversity(h: npt.ArrayLike, what: str) -> None:
    """Refuse data whose field directions hardly change: a stationary or
    straight-and-level log. The bias is then not separable from the field:
    the fit subtracts the Earth's field itself (0.48 G -> 0.002 G)."""
    eig, cone = direction_spread(h)
    if eig < MIN_DIRECTION_EIG:
        raise OrvsError(
            f"{what}: the field directions span only a {cone:.1f} deg cone (scatter eigenvalue "
            f"{eig:.4f} < {MIN_DIRECTION_EIG}): too little motion to calibrate. Rotate the "
            "vehicle through headings and attitudes: a full turn level, then nose up and nose "
            "down, each wing down (thesis 7.1.3), away from steel and motors"
        )


def problems(cal: MagCal) -> list[str]:
    """Why a fit's coefficients are not usable (empty: usable)."""
    out = []
    if not cal.converged:
        out.append(f"{cal.method}-coefficient fit did not converge in {cal.iterations} iterations")
    lo, hi = PLAUSIBLE_FIELD_G
    m = cal.magnitude_mean_after
    if not (np.isfinite(m) and lo <= m <= hi):
        out.append(
            f"{cal.method}-coefficient fit gives |h| = {m:.4f} G after calibration, outside the "
            f"Earth's {lo}-{hi} G"
        )
    return out


def calibrate_3(
    h: npt.ArrayLike, max_pairs: int = 200_000, seed: int = 0, what: str = "magnetometer"
) -> MagCal:
    """Bias-only calibration from pairwise differences of squared magnitudes."""
    h = _check(h, what)
    rng = np.random.default_rng(seed)
    n = len(h)
    if n * (n - 1) // 2 <= max_pairs:
        i, j = np.triu_indices(n, 1)
    else:
        i = rng.integers(0, n, max_pairs)
        j = rng.integers(0, n, max_pairs)
        keep = i != j
        i, j = i[keep], j[keep]
    h2 = np.sum(h * h, axis=1)
    a = 2.0 * (h[i] - h[j])
    y = h2[i] - h2[j]
    b_e, *_ = np.linalg.lstsq(a, y, rcond=None)
    cal = MagCal("3", np.eye(3), -b_e, 1, True, 0.0, 0.0, 0.0)
    return _stats(cal, h)


def calibrate_12(
    h: npt.ArrayLike,
    field_gauss: float | None = None,
    max_iter: int = 50,
    tol: float = 1e-12,
    what: str = "magnetometer",
) -> MagCal:
    """Full A_cal, b_cal by the iterative Jacobian method (Eq. 7.8).

    field_gauss: local field magnitude; None uses the mean raw magnitude about the
    3-coefficient centre (only scales A_cal)."""
    h = _check(h, what)
    if field_gauss is None:
        c3 = calibrate_3(h, what=what)
        field_gauss = float(np.mean(np.linalg.norm(h + c3.b_cal, axis=1)))
    f2 = field_gauss**2
    a = np.eye(3)
    b = np.zeros(3)
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        hb = h + b  # (n, 3)
        hc = hb @ a.T
        r = f2 - np.sum(hc * hc, axis=1)
        # d|hc|^2 / dA_ij = 2 hc_i hb_j ; d|hc|^2 / db_j = 2 (A^T hc)_j
        ja = 2.0 * (hc[:, :, None] * hb[:, None, :]).reshape(len(h), 9)
        jb = 2.0 * hc @ a
        jac = np.hstack([ja, jb])
        dx, *_ = np.linalg.lstsq(jac, r, rcond=None)
        a = a + dx[:9].reshape(3, 3)
        b = b + dx[9:]
        if not np.isfinite(dx).all():
            raise OrvsError(
                f"{what}: 12-coefficient calibration diverged (samples lack orientation diversity?)"
            )
        if np.max(np.abs(dx)) < tol * max(1.0, float(np.max(np.abs(a)))):
            converged = True
            break
    cal = MagCal("12", a, b, it, converged, 0.0, 0.0, 0.0)
    return _stats(cal, h)


def symmetric_part(a_cal: ArrayF) -> ArrayF:
    """The symmetric factor S of the polar decomposition A_cal = R S (the part the
    magnitude determines)."""
    _u, s, vt = np.linalg.svd(a_cal)
    return vt.T @ np.diag(s) @ vt


def _stats(cal: MagCal, h: ArrayF) -> MagCal:
    cal.magnitude_std_before = float(np.std(np.linalg.norm(h, axis=1)))
    m = np.linalg.norm(cal.apply(h), axis=1)
    cal.magnitude_std_after = float(np.std(m))
    cal.magnitude_mean_after = float(np.mean(m))
    return cal


def diversity(
    h: npt.ArrayLike, accel: npt.ArrayLike | None = None, min_roll_span_deg: float = 60.0
) -> Diversity:
    """Coverage check; warnings say what is missing (thesis 7.1.3)."""
    h = _check(h, "magnetometer")
    u = h - h.mean(axis=0)
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    eig = float(np.linalg.eigvalsh(u.T @ u / len(u))[0])
    warns: list[str] = []
    if eig < 0.05:
        warns.append(
            f"magnetometer directions nearly planar (smallest scatter eigenvalue {eig:.3f}, 0.33 when uniform): "
            "the calibration is poorly conditioned; rotate through more attitudes"
        )
    span = None
    if accel is not None:
        f = np.asarray(accel, float)
        f = f[np.isfinite(f).all(axis=1)]
        if len(f):
            roll = np.degrees(np.arctan2(-f[:, 1], -f[:, 2]))
            lo, hi = np.percentile(roll, [5, 95])
            span = float(hi - lo)
            if span < min_roll_span_deg:
                warns.append(
                    f"roll span only {span:.0f} deg (5-95 %): the set lacks roll diversity; fine for the "
                    "magnetometer at high inclination but not for an accelerometer calibration (7.1.3): add "
                    "the six static poses (level, inverted, each wing down, nose up, nose down)"
                )
    else:
        warns.append("no accelerometer data: roll diversity (7.1.3) not checked")
    return Diversity(eig, span, warns)


def plot_magnitude(
    h: ArrayF,
    cals: list[MagCal],
    path: str,
    t: ArrayF | None = None,
    field_gauss: float | None = None,
) -> None:
    """Field magnitude before and after each calibration (Fig. 7.2 / 7.3)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(h)) if t is None else t
    fig, axes = plt.subplots(len(cals), 1, figsize=(9, 3.2 * len(cals)), squeeze=False, sharex=True)
    for ax, cal in zip(axes[:, 0], cals, strict=True):
        ax.plot(x, np.linalg.norm(h, axis=1), "r", lw=0.8, label="uncorrected")
        ax.plot(
            x, np.linalg.norm(cal.apply(h), axis=1), "b", lw=0.8, label=f"{cal.method}-coefficient"
        )
        if field_gauss:
            ax.axhline(field_gauss, color="k", ls=":", lw=0.8)
        ax.set_ylabel("|h| (gauss)")
        ax.set_title(
            f"{cal.method}-coefficient calibration: std {cal.magnitude_std_before * 1e3:.1f} -> "
            f"{cal.magnitude_std_after * 1e3:.2f} mG"
        )
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)" if t is not None else "sample")
    fig.tight_layout()
    from orvs import atomic

    try:
        with atomic.replacing(path) as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)
