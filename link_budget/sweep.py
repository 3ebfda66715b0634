"""Fig. 6.8 through the firmware: Monte-Carlo angle noise versus power density.

For each configuration (acquisition plan, estimator, windows averaged per
output) and each power density, the time-domain model feeds the firmware core
(``orvs.dsp``, the C core itself) and the spread of its angle outputs is
measured, beside the analytic Eq. 6.7 prediction and the Cramer-Rao bound
(:mod:`link_budget.crb`) for the same sample times.

Timing: outputs at the thesis's 50 Hz loop (``thesis_loop.period_s``). At each
20 ms tick the core acquires ``windows_averaged`` frames back to back and emits
one measurement (the thesis's loop: one thesis-plan frame, i.e. one 2.1 ms
window per axis, every 20 ms). Configurations whose frames do not fit the
period are refused.

The estimators of one plan see the very same samples: the first core's
requests are recorded and replayed to the others (the plan's requests depend
only on saturation, not on the estimator), which halves the model's cost and
makes the comparison paired.
"""

from __future__ import annotations

import itertools
import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from link_budget.frontend import FrontEnd
from orvs import status
from orvs.errors import OrvsError

PLANS = ("thesis", "simultaneous")
ESTIMATORS = ("rectified", "lockin")
T0_NS = 1_000_000_000  # start 1 s after boot
# A point counts as unsaturated when fewer than this fraction of its outputs were
# saturated (the first frame may clip before the plan switches to stage 2).
SAT_TOLERANCE = 0.05


@dataclass(frozen=True)
class Config:
    plan: str
    estimator: str
    windows_averaged: int = 1

    @property
    def label(self) -> str:
        return f"{self.plan}/{self.estimator}/x{self.windows_averaged}"

    @property
    def is_thesis(self) -> bool:
        return (
            self.plan == "thesis" and self.estimator == "rectified" and self.windows_averaged == 1
        )


def default_configs() -> list[Config]:
    """The comparison at 50 Hz output: the thesis's loop, then the same plans
    using the whole 20 ms (as many back-to-back windows as fit), each estimator."""
    out = []
    for plan, ms in (("thesis", (1, 2)), ("simultaneous", (1, 9))):
        for m in ms:
            for est in ESTIMATORS:
                out.append(Config(plan, est, m))
    return out


@dataclass
class PointResult:
    """One configuration at one power density."""

    config: str
    power_density_w_m2: float
    n_outputs: int
    n_valid: int
    sigma_x_deg: float | None
    sigma_y_deg: float | None
    sigma_deg: float | None  # RMS of the two axes
    sigma_xm: float | None  # RMS over axes of the spread of Xm, Ym
    bias_deg: float | None  # mean angle error, RMS over axes
    reported_sigma_deg: float | None  # the core's own mean 1-sigma
    crb_deg: float | None  # bound per output (all its windows' samples jointly)
    saturated_fraction: float
    stage: int  # stage most outputs used (3 or 2)


def _dsp() -> Any:
    try:
        from orvs import dsp
    except ImportError as exc:  # the binding: `make binding` or pip install
        raise OrvsError(
            f"orvs.dsp: the firmware core binding is not built ({exc}); run `make binding` in a clone, or reinstall with `pip install .`"
        ) from None
    return dsp


def core_config(dsp: Any, cfg: Config) -> Any:
    base = dsp.CoreConfig.default()
    return base.replace(
        plan=getattr(dsp.Plan, cfg.plan.upper()),
        estimator=getattr(dsp.Estimator, cfg.estimator.upper()),
        windows_averaged=cfg.windows_averaged,
    )


class _Replay:
    """Serves recorded (channels, times) -> codes to the second core of a plan."""

    def __init__(self, record: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
        self.record = record
        self.i = 0

    def __call__(
        self, ch: npt.NDArray[np.uint8], t: npt.NDArray[np.int64]
    ) -> npt.NDArray[np.uint16]:
        rc, rt, codes = self.record[self.i]
        self.i += 1
        if not (np.array_equal(np.asarray(ch), rc) and np.array_equal(np.asarray(t), rt)):
            raise RuntimeError("cores of one plan asked for different samples")
        return codes


def run_point(
    fe: FrontEnd,
    plan: str,
    windows_averaged: int,
    estimators: Sequence[str],
    power_density_w_m2: float,
    n_outputs: int,
    *,
    seed: int,
    variant: str,
    angle_x: float = 0.0,
    angle_y: float = 0.0,
    with_bound: bool = True,
    beacon_freq_offset: float | None = None,
    ambient: str = "dark",
) -> list[PointResult]:
    """Monte Carlo of one (plan, windows) at one power density for the given
    estimators, all on the same samples.

    The beacon runs free with ``beacon_freq_offset`` (default: the board file's
    beacon_clock.rc_frequency_tolerance, a lone beacon on an RC clock): with an exact 1 kHz beacon every 20 ms
    tick would see the same phase and a phase-dependent estimator error would
    show as a bias instead of the noise it is in the field."""
    from link_budget.timedomain import FrontEndModel

    dsp = _dsp()
    mask = status.invalid_mask()
    off = (
        fe.beacon_clock.rc_frequency_tolerance if beacon_freq_offset is None else beacon_freq_offset
    )
    model = FrontEndModel(fe, seed=seed, variant=variant, beacon_freq_offset=off, ambient=ambient)
    cfgs = [Config(plan, e, windows_averaged) for e in estimators]
    cores = [dsp.Core(core_config(dsp, c)) for c in cfgs]
    period_ns = round(fe.thesis_loop.period_s * 1e9)
    outs: list[list[Any]] = [[] for _ in cores]
    first_frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    tick = T0_NS
    t0 = T0_NS
    for k in range(n_outputs):
        t0 = max(t0, tick)
        start = t0
        for _w in range(windows_averaged):
            record: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

            def fn(
                ch: npt.NDArray[np.uint8], t: npt.NDArray[np.int64], record=record
            ) -> npt.NDArray[np.uint16]:
                codes = model.sample(ch, t, angle_x, angle_y, power_density_w_m2)
                record.append((np.array(ch, copy=True), np.array(t, copy=True), codes))
                return codes

            _, meas = cores[0].acquire(fn, t0)
            if meas is not None:
                outs[0].append(meas)
            for j, core in enumerate(cores[1:], start=1):
                _, m2 = core.acquire(_Replay(record), t0)
                if m2 is not None:
                    outs[j].append(m2)
                if core.frame_end_ns != cores[0].frame_end_ns:
                    raise RuntimeError("cores of one plan ended frames at different times")
            if k == min(1, n_outputs - 1):
                # the bound from the second output's samples: by then the plan
                # has settled on the stage each axis can use
                first_frames.extend(record)
            t0 = int(cores[0].frame_end_ns)
        if k == 0 and t0 - start > period_ns:
            raise OrvsError(
                f"plan {plan} x{windows_averaged}: {windows_averaged} frames take "
                f"{(t0 - start) / 1e6:.2f} ms, more than the {period_ns / 1e6:g} ms output period"
            )
        tick += period_ns
    bound = (
        _bound_deg(model, first_frames, angle_x, angle_y, power_density_w_m2, fe)
        if with_bound
        else None
    )
    # the bound of one output: all its windows jointly (back-to-back windows'
    # noise is slightly correlated, so this is not the one-window bound / sqrt(M))
    crb = bound
    return [
        _summarise(c.label, power_density_w_m2, o, mask, angle_x, angle_y, crb, n_outputs)
        for c, o in zip(cfgs, outs, strict=True)
    ]


def _bound_deg(
    model: Any,
    frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    ax: float,
    ay: float,
    phi: float,
    fe: FrontEnd,
) -> float | None:
    """CRB (deg, RMS over axes) for the first frame's samples, using per axis the
    stage the core would use (stage 3 unless it clips)."""
    from link_budget.crb import window_bound

    if not frames:
        return None
    ch = np.concatenate([f[0] for f in frames]).astype(np.int64)
    t = np.concatenate([f[1] for f in frames]).astype(np.int64)
    codes = np.concatenate([f[2] for f in frames]).astype(np.int64)
    lo, hi = fe.adc.sat_low_counts, fe.adc.sat_high_counts
    keep = np.zeros(ch.size, dtype=bool)
    for axis in (0, 1):
        for pair in (fe.channels.pair(axis, 3), fe.channels.pair(axis, 2)):
            sel = np.isin(ch, pair)
            if sel.any() and np.all((codes[sel] >= lo) & (codes[sel] <= hi)):
                keep |= sel
                break
        else:
            return None
    b = window_bound(model, ch[keep], t[keep], ax, ay, phi)
    if "x" not in b or "y" not in b:
        return None
    return math.degrees(math.sqrt((b["x"].sigma_angle_rad ** 2 + b["y"].sigma_angle_rad ** 2) / 2))


def _summarise(
    label: str,
    phi: float,
    meas: list[Any],
    mask: int,
    ax: float,
    ay: float,
    crb: float | None,
    n_outputs: int,
) -> PointResult:
    valid = [m for m in meas if (int(m.status) & mask) == 0]
    sat_bits = status.bit("SAT_X") | status.bit("SAT_Y")
    sat = sum(1 for m in meas if int(m.status) & sat_bits) / max(len(meas), 1)
    stage = 3
    if valid:
        st = np.array([m.stage_x for m in valid])
        stage = 2 if np.mean(st == 2) > 0.5 else 3
    if len(valid) < 10:
        return PointResult(
            label, phi, len(meas), len(valid), None, None, None, None, None, None, crb, sat, stage
        )
    axv = np.array([m.angle_x for m in valid], dtype=float)
    ayv = np.array([m.angle_y for m in valid], dtype=float)
    xm = np.array([m.xm for m in valid], dtype=float)
    ym = np.array([m.ym for m in valid], dtype=float)
    sx, sy = math.degrees(float(axv.std(ddof=1))), math.degrees(float(ayv.std(ddof=1)))
    rep = np.array([(m.sigma_x + m.sigma_y) / 2 for m in valid], dtype=float)
    bias = math.degrees(math.sqrt(((axv.mean() - ax) ** 2 + (ayv.mean() - ay) ** 2) / 2))
    return PointResult(
        config=label,
        power_density_w_m2=phi,
        n_outputs=len(meas),
        n_valid=len(valid),
        sigma_x_deg=sx,
        sigma_y_deg=sy,
        sigma_deg=math.sqrt((sx * sx + sy * sy) / 2),
        sigma_xm=math.sqrt((float(xm.var(ddof=1)) + float(ym.var(ddof=1))) / 2),
        bias_deg=bias,
        reported_sigma_deg=math.degrees(float(rep.mean())),
        crb_deg=crb,
        saturated_fraction=sat,
        stage=stage,
    )


# ---- many points, as one batch (orvs.batch: a Dask cluster, results stored) --------


@dataclass(frozen=True)
class Task:
    plan: str
    windows_averaged: int
    estimators: tuple[str, ...]
    power_density_w_m2: float
    n_outputs: int
    seed: int
    variant: str
    angle_x: float
    angle_y: float
    ambient: str = "dark"

    @property
    def cost(self) -> float:
        """Relative run time (a thesis-plan frame costs twice a simultaneous one)."""
        return self.windows_averaged * (2.0 if self.plan == "thesis" else 1.0)


def _task_seed(base: int, *parts: object) -> int:
    return (base * 1_000_003 + zlib.crc32("|".join(map(str, parts)).encode())) % (2**31)


def run_task(fe: FrontEnd, task: Task) -> list[dict[str, Any]]:
    """One (plan, windows, power density) point for every estimator of the
    plan: the batch engine's task (``link_budget.sweep:run_task``)."""
    res = run_point(
        fe,
        task.plan,
        task.windows_averaged,
        task.estimators,
        task.power_density_w_m2,
        task.n_outputs,
        seed=task.seed,
        variant=task.variant,
        angle_x=task.angle_x,
        angle_y=task.angle_y,
        ambient=task.ambient,
    )
    return [asdict(r) for r in res]


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o)}")


@dataclass
class SweepSpec:
    configs: list[Config]
    power_densities_w_m2: list[float]
    n_outputs: int
    variant: str
    seed: int = 1
    angle_x: float = 0.0
    angle_y: float = 0.0
    workers: int | None = None  # local cluster size (None: one per core)
    scheduler: str | None = None  # or an existing Dask cluster, tcp://HOST:8786
    results: Path | None = None  # results folder: a rerun reuses finished points
    progress: bool = True
    ambient: str = "dark"
    extra: dict[str, Any] = field(default_factory=dict)


def run_sweep(fe: FrontEnd, spec: SweepSpec) -> dict[str, list[PointResult]]:
    """Run every (config, power density) through :func:`orvs.batch.run_batch`;
    returns results per config label, in power-density order. With
    ``spec.results``, finished points are stored there and reused by a rerun
    while their inputs (front end included, by value), the board file and the
    code they ran are unchanged."""
    from orvs.batch import Task as BatchTask
    from orvs.batch import run_batch

    groups: dict[tuple[str, int], list[str]] = {}
    for c in spec.configs:
        groups.setdefault((c.plan, c.windows_averaged), [])
        if c.estimator not in groups[(c.plan, c.windows_averaged)]:
            groups[(c.plan, c.windows_averaged)].append(c.estimator)
    tasks = [
        Task(
            plan,
            m,
            tuple(ests),
            float(phi),
            spec.n_outputs,
            _task_seed(spec.seed, spec.variant, plan, m, f"{phi:.6e}"),
            spec.variant,
            spec.angle_x,
            spec.angle_y,
            spec.ambient,
        )
        for (plan, m), ests in groups.items()
        for phi in spec.power_densities_w_m2
    ]
    # the engine runs the most expensive first (cost), so the tail is short;
    # its workers have one BLAS thread each (Dask's nanny environment)
    report = run_batch(
        [
            BatchTask(
                "link_budget.sweep:run_task",
                {"fe": fe, "task": t},
                f"{t.variant} {t.plan}/x{t.windows_averaged} {t.power_density_w_m2 * 1e3:.4g} mW/m^2",
                cost=t.cost,
            )
            for t in tasks
        ],
        results=spec.results,
        scheduler=spec.scheduler,
        workers=spec.workers,
        progress=None if spec.progress else False,
        desc="link-budget sweep",
    )
    done = report.values()  # a failed point fails the sweep (its figure would be missing)
    out: dict[str, list[PointResult]] = {c.label: [] for c in spec.configs}
    for rows in done:
        for row in rows:
            if row["config"] in out:
                out[row["config"]].append(PointResult(**row))
    for res_rows in out.values():
        res_rows.sort(key=lambda r: r.power_density_w_m2)
    return out


def power_for_sigma(
    rows: Sequence[PointResult],
    target_deg: float = 0.1,
    value: Callable[[PointResult], float | None] = lambda r: r.sigma_deg,
) -> float | None:
    """Power density [W/m^2] at which the noise first falls to target_deg
    (log-log interpolation between the bracketing points); None if never."""
    pts: list[tuple[float, float]] = []
    for r in rows:
        s = value(r)
        if s is not None and s > 0:
            pts.append((r.power_density_w_m2, s))
    for (p0, s0), (p1, s1) in itertools.pairwise(pts):
        if s0 >= target_deg >= s1:
            if s0 == s1:
                return p0
            f = math.log(s0 / target_deg) / math.log(s0 / s1)
            return math.exp(math.log(p0) + f * math.log(p1 / p0))
    if pts and pts[0][1] < target_deg:
        return None  # below target everywhere: lower the sweep
    return None


def gap_to_bound_db(rows: Sequence[PointResult]) -> float | None:
    """Median over unsaturated points of 20 log10(sigma / bound) [dB]."""
    g = [
        20 * math.log10(r.sigma_deg / r.crb_deg)
        for r in rows
        if r.sigma_deg and r.crb_deg and r.saturated_fraction < SAT_TOLERANCE
    ]
    return float(np.median(g)) if g else None


def gap_to_bound_db_max(rows: Sequence[PointResult]) -> float | None:
    """Largest 20 log10(sigma / bound) [dB] over unsaturated points whose noise is
    below 1 deg (lower, the estimators' small-signal bias makes the unbiased
    bound moot)."""
    g = [
        20 * math.log10(r.sigma_deg / r.crb_deg)
        for r in rows
        if r.sigma_deg and r.crb_deg and r.saturated_fraction < SAT_TOLERANCE and r.sigma_deg < 1.0
    ]
    return float(max(g)) if g else None


def reported_sigma_ratio(rows: Sequence[PointResult]) -> float | None:
    """Median over points of the core's own mean 1-sigma over the measured spread."""
    g = [r.reported_sigma_deg / r.sigma_deg for r in rows if r.sigma_deg and r.reported_sigma_deg]
    return float(np.median(g)) if g else None


def high_power_excess_db(rows: Sequence[PointResult]) -> float | None:
    """How far the noise at the highest unsaturated power sits above its bound,
    relative to the median gap: > 1 dB means a floor (noise rising above the
    1/phi prediction, as the thesis saw at high power)."""
    g = [
        (r.power_density_w_m2, 20 * math.log10(r.sigma_deg / r.crb_deg))
        for r in rows
        if r.sigma_deg and r.crb_deg and r.saturated_fraction < SAT_TOLERANCE
    ]
    if len(g) < 3:
        return None
    return float(g[-1][1] - np.median([x for _, x in g]))


def phase_floor(
    fe: FrontEnd,
    plan: str,
    estimator: str,
    power_density_w_m2: float,
    n_frames: int = 200,
    *,
    angle_x: float = 0.0,
    angle_y: float = 0.0,
    seed: int = 0,
) -> dict[str, float]:
    """Spread of Xm over the beacon's phase with the model's noise off (ADC
    quantisation stays): the deterministic floor of an estimator and plan. The
    beacon runs free (board-file RC clock tolerance, as :func:`run_point`) and frames start at random
    times 20 .. 21 ms apart, so each frame sees a different phase of one
    continuous beacon clock, as in flight."""
    from link_budget.timedomain import FrontEndModel

    dsp = _dsp()
    rng = np.random.default_rng(seed)
    core = dsp.Core(core_config(dsp, Config(plan, estimator, 1)))
    model = FrontEndModel(
        fe,
        noise=False,
        jitter=False,
        beacon_freq_offset=fe.beacon_clock.rc_frequency_tolerance,
        beacon_phase_rad=float(rng.uniform(0, 2 * math.pi)),
    )
    xs, ys = [], []
    t0 = T0_NS
    for k in range(n_frames + 5):
        _, m = core.acquire(
            lambda ch, t: model.sample(ch, t, angle_x, angle_y, power_density_w_m2), t0
        )
        t0 = max(int(core.frame_end_ns), t0 + 20_000_000 + int(rng.integers(0, 1_000_000)))
        if k >= 5 and m is not None and m.valid:  # after the core's frequency acquisition
            xs.append(m.xm)
            ys.append(m.ym)
    if len(xs) < 10:
        return {"sigma_xm": math.nan, "sigma_deg": math.nan, "n": len(xs)}
    sx = float(np.std(xs))
    sy = float(np.std(ys))
    s = math.sqrt((sx * sx + sy * sy) / 2)
    from link_budget.analytic import dangle_dxm

    return {"sigma_xm": s, "sigma_deg": math.degrees(s * float(dangle_dxm(fe, 0.0))), "n": len(xs)}


def sweep_object(
    fe: FrontEnd, spec: SweepSpec, res: dict[str, list[PointResult]]
) -> dict[str, Any]:
    """The JSON object of a sweep (what `plot` reads)."""
    from link_budget import analytic

    configs = []
    for c in spec.configs:
        rows = res[c.label]
        configs.append(
            {
                "label": c.label,
                "plan": c.plan,
                "estimator": c.estimator,
                "windows_averaged": c.windows_averaged,
                "output_rate_hz": 1.0 / fe.thesis_loop.period_s,
                "is_thesis_config": c.is_thesis,
                "points": [asdict(r) for r in rows],
            }
        )
    return {
        "variant": spec.variant,
        "n_outputs_per_point": spec.n_outputs,
        "angle_deg": [math.degrees(spec.angle_x), math.degrees(spec.angle_y)],
        "ambient": spec.ambient,
        "power_densities_w_m2": list(map(float, spec.power_densities_w_m2)),
        "predicted_deg": [
            float(math.degrees(float(analytic.angle_sigma_rad(fe, p))))
            for p in spec.power_densities_w_m2
        ],
        "configs": configs,
    }
