"""Beacon layout planning: how well a flight over a layout of beacons can tell
the autopilot's constant attitude bias, from the Fisher information of the
measurement model the validation fits.

Model of one pass (a straight, level line at ``height_m`` and ``speed_m_s``
through the layout's centre, heading ``heading_deg``; measurements at
``rate_hz`` of each beacon whose direction is inside the sensor's square field
of view, |angle_x|, |angle_y| <= ``fov_half_deg``):

- parameters common to the flight: the attitude bias (roll, pitch, yaw; rad,
  ZYX Euler increments of the estimate over the truth) and each beacon's survey
  error (north, east, down; m) with the survey's 1-sigma as prior;
- parameters of each pass: the GPS position offset (NED, m) and velocity error
  (NED, m/s, about the pass's middle) with the GPS grade's 1-sigma as prior (the
  per-pass drift the thesis fits, Chapter 7.4);
- noise per measurement and axis: white, 1-sigma ``sigma_deg`` or the link
  budget's at each range (:func:`link_budget.analytic.angle_sigma_rad`); plus,
  optionally, the calibration's residual as a field over the field of view
  (Gaussian covariance in image angle, correlation ``cal_corr_deg``) and the
  attitude error's variation within a pass (Gaussian covariance in time,
  ``att_corr_s``), which are correlated between measurements and so do not
  average down as white noise does.

The information about the flight's common parameters from one pass is the
Schur complement of that pass's nuisance block; passes add; the bias
covariance is the bias block of the inverse. Jacobians are central
differences of :func:`orvs.geometry.beacon_vector_sensor` (the predict step of
``orvs validate``), so the planner and the validation share one model.

:func:`model_plan` plans under the validation's full error model instead
(:mod:`orvs_validate.error_model`: the GPS's correlated per-fix error and the
estimate's wander continuous across the flight added, the beacon survey and the
calibration residual left out), by the very solve ``orvs validate run`` fits
with; ``orvs validate bench`` compares each recovered sigma with it on the
passes as flown (:class:`PassSpec`).

Frames: NED, body FRD, sensor S (default mounting: looking down, x forward).
Beacon layouts are (north, east) in m relative to the point the passes cross.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from orvs import geometry
from orvs.survey import GPS_GRADE_DEFAULTS
from orvs_validate.error_model import ErrorModel

ArrayF = npt.NDArray[np.float64]
# (range [..., 1] m, image angles [..., 2] rad) -> angle 1-sigma [..., 2] rad
SigmaFn = Callable[[ArrayF, ArrayF], ArrayF]


@dataclass(frozen=True)
class GpsGrade:
    """A GPS's error model for one pass: position offset and velocity error, 1-sigma."""

    name: str
    position_m: float
    velocity_m_s: float


# the grades' per-pass offset and drift: one home, the survey's [gps] defaults
GPS_GRADES: dict[str, GpsGrade] = {
    g: GpsGrade(g, d["offset_sigma_m"], d["drift_rate_mps"]) for g, d in GPS_GRADE_DEFAULTS.items()
}

from orvs_sim.flight.layouts import LAYOUTS  # noqa: E402  (one home: the simulator's)


@dataclass(frozen=True)
class Pattern:
    """The flight: passes through the layout's origin, level, at constant speed."""

    height_m: float = 40.0
    speed_m_s: float = 12.0
    headings_deg: tuple[float, ...] = (0.0,)
    rate_hz: float = 50.0
    fov_half_deg: float = 12.0


@dataclass(frozen=True)
class Errors:
    """Error sources beyond the GPS (1-sigma)."""

    sigma_deg: float = 0.01  # white angle noise per axis, when no link budget is given
    survey_m: float = 0.0  # each beacon coordinate
    cal_residual_deg: float = 0.0  # calibration residual over the field of view
    cal_corr_deg: float = 3.0
    att_variation_deg: float = 0.0  # attitude error variation within a pass
    att_corr_s: float = 2.0


@dataclass
class PassGeometry:
    """Sampled measurements of one pass: per beacon, the in-view sample times."""

    t: ArrayF  # s, 0 at the pass's middle
    heading_rad: float
    in_view: npt.NDArray[np.bool_]  # [n_beacons, n_t]
    angles: ArrayF  # [n_beacons, n_t, 2] rad (x, y)
    range_m: ArrayF  # [n_beacons, n_t]
    course_rad: float | None = None  # ground track when not the heading (crab), rad


@dataclass
class PlanResult:
    """Bias 1-sigma (deg) per pass and per flight, and what went in."""

    layout: str
    gps: str
    sigma_pass_deg: dict[str, float]
    sigma_flight_deg: dict[str, float]
    n_all_in_view: int  # per pass, with every beacon in view at once
    n_measurements: int  # per pass, beacon-measurements in view
    passes: int
    notes: list[str] = field(default_factory=list)


_AXES = ("roll", "pitch", "yaw")


def _state(
    t: ArrayF,
    heading: float,
    pattern: Pattern,
    theta: ArrayF,
    beacons: ArrayF,
    course: float | None = None,
) -> tuple[ArrayF, ArrayF]:
    """Predicted sensor angles [n_b, n_t, 2] for parameters ``theta``
    (3 bias, 3 GPS position, 3 GPS velocity, 3 per beacon survey); the track
    along ``course`` (rad; default the heading)."""
    n_b = len(beacons)
    c = heading if course is None else course
    d = np.array([math.cos(c), math.sin(c), 0.0])
    p_true = t[:, None] * pattern.speed_m_s * d + np.array([0.0, 0.0, -pattern.height_m])
    p_gps = p_true + theta[3:6] + t[:, None] * theta[6:9]
    q_est = geometry.quat_from_euler(theta[0], theta[1], heading + theta[2])
    b = np.column_stack([beacons, np.zeros(n_b)]) + theta[9:].reshape(n_b, 3)
    u, rng = geometry.beacon_vector_sensor(q_est, p_gps[None, :, :], b[:, None, :])
    ax, ay = geometry.angles_from_vector(u)
    return np.stack([ax, ay], axis=-1), rng


def pass_geometry(
    beacons: ArrayF, pattern: Pattern, heading_deg: float, course_deg: float | None = None
) -> PassGeometry:
    """Where each beacon is in view on one pass (true angles, ranges)."""
    h = math.radians(heading_deg)
    crs = None if course_deg is None else math.radians(course_deg)
    reach = pattern.height_m * math.tan(math.radians(pattern.fov_half_deg))
    half = float(np.max(np.abs(beacons))) + reach + pattern.speed_m_s / pattern.rate_hz
    n = int(2 * half / pattern.speed_m_s * pattern.rate_hz) + 1
    t: ArrayF = (np.arange(n, dtype=float) - (n - 1) / 2) / pattern.rate_hz
    theta = np.zeros(9 + 3 * len(beacons))
    ang, rng = _state(t, h, pattern, theta, beacons, crs)
    lim = math.radians(pattern.fov_half_deg)
    in_view = np.all(np.abs(ang) <= lim, axis=-1)
    return PassGeometry(
        t=t, heading_rad=h, in_view=in_view, angles=ang, range_m=rng, course_rad=crs
    )


def _jacobian(g: PassGeometry, pattern: Pattern, beacons: ArrayF) -> ArrayF:
    """d(angles)/d(theta) [n_b, n_t, 2, n_theta], central differences."""
    n_p = 9 + 3 * len(beacons)
    steps = np.r_[np.full(3, 1e-6), np.full(6, 1e-4), np.full(n_p - 9, 1e-4)]
    out = np.empty((*g.angles.shape, n_p))
    for k in range(n_p):
        e = np.zeros(n_p)
        e[k] = steps[k]
        hi, _ = _state(g.t, g.heading_rad, pattern, e, beacons, g.course_rad)
        lo, _ = _state(g.t, g.heading_rad, pattern, -e, beacons, g.course_rad)
        out[..., k] = (hi - lo) / (2 * steps[k])
    return out


def _noise_cov(
    g: PassGeometry,
    sigma_rad: ArrayF,
    jac_att: ArrayF,
    errors: Errors,
) -> ArrayF:
    """Covariance of the stacked in-view measurements (beacon, time, axis order)."""
    idx_b, idx_t = np.nonzero(g.in_view)
    ang = g.angles[idx_b, idx_t]  # [m, 2]
    s = sigma_rad[idx_b, idx_t]  # [m, 2]
    cov = np.diag((s**2).reshape(-1))
    if errors.cal_residual_deg > 0:
        # A smooth residual field per axis over the image, the same for every beacon.
        ell = math.radians(errors.cal_corr_deg)
        d2 = np.sum((ang[:, None, :] - ang[None, :, :]) ** 2, axis=-1)
        k = math.radians(errors.cal_residual_deg) ** 2 * np.exp(-0.5 * d2 / ell**2)
        for a in range(2):
            cov[a::2, a::2] += k
    if errors.att_variation_deg > 0:
        # Attitude error wandering in time: common to every beacon, through the
        # attitude part of the Jacobian.
        tt = g.t[idx_t]
        kt = np.exp(-0.5 * ((tt[:, None] - tt[None, :]) / errors.att_corr_s) ** 2)
        ja = jac_att[idx_b, idx_t]  # [m, 2, 3]
        var = math.radians(errors.att_variation_deg) ** 2
        for i in range(3):
            ji = ja[:, :, i].reshape(-1)
            cov += var * np.kron(kt, np.ones((2, 2))) * np.outer(ji, ji)
    return cov


def pass_information(
    beacons: ArrayF,
    pattern: Pattern,
    heading_deg: float,
    gps: GpsGrade,
    errors: Errors,
    sigma_fn: SigmaFn | None = None,
    joint_only: bool = False,
) -> tuple[ArrayF, PassGeometry]:
    """Fisher information of one pass about the flight's common parameters
    (3 biases + 3 per beacon survey), the pass's GPS nuisance marginalised."""
    g = pass_geometry(beacons, pattern, heading_deg)
    if joint_only:
        g.in_view = np.broadcast_to(np.all(g.in_view, axis=0), g.in_view.shape).copy()
    jac = _jacobian(g, pattern, beacons)
    if sigma_fn is not None:
        sigma = np.asarray(sigma_fn(g.range_m[..., None], g.angles), dtype=float)
        sigma = np.broadcast_to(sigma, g.angles.shape)
    else:
        sigma = np.full(g.angles.shape, math.radians(errors.sigma_deg))
    idx_b, idx_t = np.nonzero(g.in_view)
    h = jac[idx_b, idx_t].reshape(-1, jac.shape[-1])  # rows: (meas, axis)
    cov = _noise_cov(g, sigma, jac[..., :3], errors)
    info = h.T @ np.linalg.solve(cov, h) if len(h) else np.zeros((h.shape[1],) * 2)
    nuis = slice(3, 9)
    prior = np.r_[np.full(3, gps.position_m), np.full(3, gps.velocity_m_s)] ** -2.0
    j_nn = info[nuis, nuis] + np.diag(prior)
    keep = np.r_[0:3, 9 : info.shape[0]]
    j_kk = info[np.ix_(keep, keep)]
    j_kn = info[keep, nuis]
    return j_kk - j_kn @ np.linalg.solve(j_nn, j_kn.T), g


def bias_sigma(info: ArrayF, n_beacons: int, errors: Errors) -> ArrayF:
    """Bias 1-sigma (rad) from the common-parameter information, with the
    survey prior (``survey_m`` 0: the survey taken as exact)."""
    s = errors.survey_m if errors.survey_m > 0 else 1e-9
    total = info + np.diag(np.r_[np.zeros(3), np.full(3 * n_beacons, s**-2.0)])
    # A bias the layout cannot see at all (e.g. yaw with one beacon straight
    # below) shows as a huge sigma, not an error.
    total[:3, :3] += np.eye(3) * 1e-12
    cov = np.linalg.inv(total)
    return np.sqrt(np.clip(np.diag(cov)[:3], 0.0, None))


def link_budget_sigma(beacon: str = "A") -> SigmaFn:
    """Angle 1-sigma per axis (rad) from the link budget at each range and image
    angle: Eq. 6.7 - 6.10 for a beacon preset of the board file, on the beam's
    axis (the preset's beam is wider than the field of view seen from above)."""
    from link_budget import analytic
    from link_budget.frontend import load_frontend

    fe = load_frontend()
    if beacon not in fe.beacons:
        from orvs.errors import OrvsError

        raise OrvsError(
            f"beacon {beacon!r}: not a preset of the board file ({', '.join(fe.beacons)})"
        )
    b = fe.beacons[beacon]

    def sigma(range_m: ArrayF, angles: ArrayF) -> ArrayF:
        phi = analytic.power_density(b, range_m)
        return np.asarray(analytic.angle_sigma_rad(fe, phi, angles), dtype=float)

    return sigma


@dataclass
class FlightInformation:
    """Fisher information about the common parameters from one pass and a flight."""

    layout: str
    beacons: ArrayF  # [n, 2] north, east (m)
    gps: GpsGrade
    pattern: Pattern
    passes: int
    first_pass: ArrayF
    flight: ArrayF
    geometry: PassGeometry  # of the first pass


def flight_information(
    layout: str | Sequence[tuple[float, float]],
    gps: str | GpsGrade,
    pattern: Pattern | None = None,
    errors: Errors | None = None,
    passes: int = 8,
    sigma_fn: SigmaFn | None = None,
    joint_only: bool = False,
) -> FlightInformation:
    """The information of one pass (the first heading) and of ``passes`` passes
    cycling through ``pattern.headings_deg``. ``joint_only``: use only the
    instants with every beacon in view (the issue's table was made so)."""
    pattern = pattern or Pattern()
    errors = errors or Errors()
    name = layout if isinstance(layout, str) else "custom"
    pts = np.asarray(LAYOUTS[layout] if isinstance(layout, str) else layout, dtype=float)
    grade = GPS_GRADES[gps] if isinstance(gps, str) else gps
    per_heading: dict[float, tuple[ArrayF, PassGeometry]] = {}
    for hd in dict.fromkeys(pattern.headings_deg):
        per_heading[hd] = pass_information(pts, pattern, hd, grade, errors, sigma_fn, joint_only)
    first, g0 = per_heading[pattern.headings_deg[0]]
    flight = np.zeros_like(first)
    for i in range(passes):
        flight += per_heading[pattern.headings_deg[i % len(pattern.headings_deg)]][0]
    return FlightInformation(name, pts, grade, pattern, passes, first, flight, g0)


def plan(
    layout: str | Sequence[tuple[float, float]],
    gps: str | GpsGrade,
    pattern: Pattern | None = None,
    errors: Errors | None = None,
    passes: int = 8,
    sigma_fn: SigmaFn | None = None,
    joint_only: bool = False,
) -> PlanResult:
    """Bias 1-sigma (deg) of a layout per pass and per flight."""
    errors = errors or Errors()
    fi = flight_information(layout, gps, pattern, errors, passes, sigma_fn, joint_only)
    n = len(fi.beacons)
    s_pass = np.degrees(bias_sigma(fi.first_pass, n, errors))
    s_flight = np.degrees(bias_sigma(fi.flight, n, errors))
    notes = []
    if n > 1 and errors.survey_m == 0:
        notes.append("beacon survey taken as exact; give its 1-sigma to include it")
    return PlanResult(
        layout=fi.layout,
        gps=fi.gps.name,
        sigma_pass_deg=dict(zip(_AXES, map(float, s_pass), strict=True)),
        sigma_flight_deg=dict(zip(_AXES, map(float, s_flight), strict=True)),
        n_all_in_view=int(np.sum(np.all(fi.geometry.in_view, axis=0))),
        n_measurements=int(np.sum(fi.geometry.in_view)),
        passes=fi.passes,
        notes=notes,
    )


@dataclass(frozen=True)
class PassSpec:
    """One pass of a flight as flown: heading and ground track (deg), ground
    speed (m/s), height over the beacons (m) and the time of its middle (s)."""

    heading_deg: float
    t_mid_s: float
    speed_m_s: float | None = None  # None: the pattern's
    height_m: float | None = None
    course_deg: float | None = None  # None: the heading (no crab)


def model_plan(
    layout: str | Sequence[tuple[float, float]],
    model: ErrorModel,
    pattern: Pattern | None = None,
    errors: Errors | None = None,
    passes: int = 8,
    sigma_fn: SigmaFn | None = None,
    pass_specs: Sequence[PassSpec] | None = None,
    pass_interval_s: float = 40.0,
) -> PlanResult:
    """Bias 1-sigma (deg) per pass and per flight under the validation's full
    error model (:mod:`orvs_validate.error_model`: per-pass GPS offset and
    velocity error, the GPS's correlated per-fix error, the estimate's slow and
    fast wander continuous across the flight), from the same solve the fit
    uses (:func:`orvs_validate.error_model.solve`) on this planner's
    Jacobians: the fit's posterior on the planned geometry. Passes: ``pass_specs``
    (a flight as flown), else ``passes`` cycling through
    ``pattern.headings_deg``, ``pass_interval_s`` apart. The beacons' survey
    and the calibration residual are not in this model (see :func:`plan`)."""
    from orvs_validate import error_model as em

    pattern = pattern or Pattern()
    errors = errors or Errors()
    name = layout if isinstance(layout, str) else "custom"
    pts = np.asarray(LAYOUTS[layout] if isinstance(layout, str) else layout, dtype=float)
    specs = list(pass_specs) if pass_specs is not None else [
        PassSpec(pattern.headings_deg[i % len(pattern.headings_deg)], i * pass_interval_s)
        for i in range(passes)
    ]  # fmt: skip
    rows: list[tuple[ArrayF, ArrayF, ArrayF, ArrayF, npt.NDArray[np.int64]]] = []
    g0: PassGeometry | None = None
    for k, sp_ in enumerate(specs):
        pat = dataclasses.replace(
            pattern,
            speed_m_s=sp_.speed_m_s or pattern.speed_m_s,
            height_m=sp_.height_m or pattern.height_m,
        )
        g = pass_geometry(pts, pat, sp_.heading_deg, sp_.course_deg)
        g0 = g0 or g
        jac = _jacobian(g, pat, pts)
        ib, it = np.nonzero(g.in_view)
        if sigma_fn is not None:
            sig = np.broadcast_to(
                np.asarray(sigma_fn(g.range_m[..., None], g.angles), dtype=float), g.angles.shape
            )[ib, it]
        else:
            sig = np.full((len(ib), 2), math.radians(errors.sigma_deg))
        rows.append((jac[ib, it, :, 0:3], jac[ib, it, :, 3:6], g.t[it] + sp_.t_mid_s, sig,
                     np.full(len(ib), k, np.int64)))  # fmt: skip

    def sigma_of(sel: list[int]) -> ArrayF:
        a = np.concatenate([rows[i][0] for i in sel])
        j = np.concatenate([rows[i][1] for i in sel])
        t = np.concatenate([rows[i][2] for i in sel])
        sig = np.concatenate([rows[i][3] for i in sel])
        pid = np.concatenate([np.full(len(rows[i][2]), n, np.int64) for n, i in enumerate(sel)])
        lay = em.layout(t, pid, len(sel))
        sol = em.solve(np.zeros((len(t), 2)), a, j, sig**-2.0, t, pid, lay, model)
        return np.degrees(np.sqrt(np.clip(np.diag(sol.bias_cov), 0.0, None)))

    s_flight = sigma_of(list(range(len(rows))))
    s_pass = sigma_of([0])
    assert g0 is not None
    return PlanResult(
        layout=name,
        gps=f"{model.gps_offset_m:g} m, {model.gps_velocity_mps:g} m/s, per fix "
        f"{model.gps_noise_m:g} m / {model.gps_noise_corr_s:g} s",
        sigma_pass_deg=dict(zip(_AXES, map(float, s_pass), strict=True)),
        sigma_flight_deg=dict(zip(_AXES, map(float, s_flight), strict=True)),
        n_all_in_view=int(np.sum(np.all(g0.in_view, axis=0))),
        n_measurements=int(np.sum(g0.in_view)),
        passes=len(rows),
        notes=["full error model (orvs_validate.error_model); beacon survey taken as exact"],
    )


def survey_requirement(
    fi: FlightInformation, errors: Errors, target_deg: float | None = None
) -> dict[str, float]:
    """Per axis, the survey 1-sigma per beacon coordinate (m) at which the
    flight's bias 1-sigma on that axis reaches its limit: ``target_deg / 3``
    when a target is given (a 3-sigma bound within the target), else sqrt(2)
    times its value with an exact survey (the survey then costs as much as
    everything else together). inf: the axis does not depend on the survey, or
    meets the limit whatever it is; 0: not even an exact survey meets it."""
    n = len(fi.beacons)

    def sig(survey_m: float) -> ArrayF:
        return bias_sigma(fi.flight, n, dataclasses.replace(errors, survey_m=survey_m))

    exact = sig(0.0)
    limit = np.full(3, math.radians(target_deg) / 3) if target_deg else math.sqrt(2) * exact
    out = {}
    for k, axis in enumerate(_AXES):
        lo, hi = 1e-6, 100.0
        if sig(hi)[k] <= limit[k]:
            out[axis] = math.inf
            continue
        if sig(0.0)[k] > limit[k]:
            out[axis] = 0.0
            continue
        for _ in range(60):  # bisection on a log scale
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if sig(mid)[k] <= limit[k] else (lo, mid)
        out[axis] = lo
    return out


def recommend(results: Sequence[PlanResult], target_deg: float) -> PlanResult:
    """The layout with the fewest beacons whose flight 3-sigma on every axis is
    within ``target_deg``; else the one with the smallest worst axis."""
    ok = [r for r in results if 3 * max(r.sigma_flight_deg.values()) <= target_deg]
    if ok:
        return min(
            ok, key=lambda r: (len(LAYOUTS.get(r.layout, ())), max(r.sigma_flight_deg.values()))
        )
    return min(results, key=lambda r: max(r.sigma_flight_deg.values()))


def plot_layouts(
    infos: Sequence[FlightInformation], results: Sequence[PlanResult], path: str
) -> None:
    """Top view of each layout: beacons, the region from which each is in view
    (for the first heading, level flight), where all are, the pass tracks, and
    the flight's bias 1-sigma."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    n = len(infos)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.6), squeeze=False)
    for ax, fi, r in zip(axes[0], infos, results, strict=True):
        reach = fi.pattern.height_m * math.tan(math.radians(fi.pattern.fov_half_deg))
        h = math.radians(fi.pattern.headings_deg[0])
        c, s = math.cos(h), math.sin(h)
        # The square of aircraft positions (north, east) that see a beacon,
        # rotated with the heading; plotted as east (x) against north (y).
        corners = np.array([[-1, -1], [-1, 1], [1, 1], [1, -1]], dtype=float) * reach
        rot = np.array([[c, -s], [s, c]])
        for bn, be in fi.beacons:
            sq = corners @ rot.T + np.array([bn, be])
            ax.add_patch(Polygon(sq[:, ::-1], closed=True, alpha=0.12, color="tab:blue"))
        g = fi.geometry
        both = np.all(g.in_view, axis=0)
        track_n, track_e = g.t * fi.pattern.speed_m_s * c, g.t * fi.pattern.speed_m_s * s
        extent = reach + float(np.max(np.abs(fi.beacons))) + 2
        for hd in dict.fromkeys(fi.pattern.headings_deg):
            hr = math.radians(hd)
            ax.plot(
                [-extent * math.sin(hr), extent * math.sin(hr)],
                [-extent * math.cos(hr), extent * math.cos(hr)],
                color="0.6",
                lw=1,
                ls="--",
            )
        ax.plot(track_e[both], track_n[both], color="tab:green", lw=4, label="all beacons in view")
        ax.plot(fi.beacons[:, 1], fi.beacons[:, 0], "r*", ms=12, label="beacon")
        ax.set_aspect("equal")
        ax.set_xlim(-extent, extent)
        ax.set_ylim(-extent, extent)
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        sf = r.sigma_flight_deg
        ax.set_title(
            f"{r.layout}, {r.gps} GPS, {r.passes} passes\n"
            f"1-sigma roll {sf['roll']:.3f}, pitch {sf['pitch']:.3f}, yaw {sf['yaw']:.3f} deg",
            fontsize=9,
        )
        ax.grid(alpha=0.3)
    axes[0][0].legend(loc="lower left", fontsize=8)
    fig.suptitle(
        "Beacon layouts: shaded, where the aircraft sees each beacon "
        f"(height {infos[0].pattern.height_m:g} m, field of view "
        f"+/-{infos[0].pattern.fov_half_deg:g} deg)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
