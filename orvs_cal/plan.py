"""Grid plans: an N x M calibration grid of equally spaced angles over the field
of view (thesis 6.2.2: 25 x 25), in serpentine order, then a held-out grid
offset by half a cell so the fit is judged on points it never saw.

Every target is checked against the configured travel before the first move:
a plan that leaves the travel is refused whole.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from orvs import atomic, config
from orvs.errors import OrvsError
from orvs_cal.rig import Config, machine_target


@dataclass
class PlanPoint:
    index: int
    kind: str  # "cal" or "heldout"
    ix: int
    iy: int
    angle_x: float  # nominal sensor angles [rad]
    angle_y: float
    x_mm: float  # machine target
    y_mm: float


@dataclass
class Plan:
    nx: int
    ny: int
    fov_half_rad: float
    heldout_n: int
    config: dict[str, Any]
    points: list[PlanPoint]

    @property
    def sha(self) -> str:
        """Content hash: a record belongs to exactly one plan."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:16]

    def to_dict(self) -> dict[str, Any]:
        return {
            "nx": self.nx,
            "ny": self.ny,
            "fov_half_rad": self.fov_half_rad,
            "heldout_n": self.heldout_n,
            "config": self.config,
            "points": [asdict(p) for p in self.points],
        }

    @staticmethod
    def from_dict(d: dict[str, Any], where: str = "plan") -> Plan:
        try:
            return Plan(
                int(d["nx"]),
                int(d["ny"]),
                float(d["fov_half_rad"]),
                int(d["heldout_n"]),
                dict(d["config"]),
                [PlanPoint(**p) for p in d["points"]],
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise OrvsError(f"{where}: not a calibration plan ({exc})") from exc

    def save(self, path: Path) -> None:
        atomic.write_json(path, self.to_dict(), allow_nan=True)

    @staticmethod
    def load(path: Path) -> Plan:
        try:
            return Plan.from_dict(json.loads(Path(path).read_text()), str(path))
        except FileNotFoundError as exc:
            raise OrvsError(f"{path}: no such plan file") from exc
        except json.JSONDecodeError as exc:
            raise OrvsError(f"{path}: line {exc.lineno}: not JSON ({exc.msg})") from exc


def _serpentine(ax: np.ndarray, ay: np.ndarray) -> list[tuple[int, int]]:
    order: list[tuple[int, int]] = []
    for iy in range(len(ay)):
        xs = range(len(ax)) if iy % 2 == 0 else range(len(ax) - 1, -1, -1)
        order.extend((ix, iy) for ix in xs)
    return order


# The calibrated field stops this far inside the housing's cut: the housing's edge
# vignettes the beam over about half a degree (thesis 6.2.1).
EDGE_MARGIN_DEG = 0.5


def default_fov_half_deg(frontend: str | Path | None = None) -> float:
    """The calibrated half field of view [deg, both axes]: the board file's
    ``optics.fov_half_housing_deg`` less :data:`EDGE_MARGIN_DEG`."""
    doc = config.load_frontend(frontend)
    return config.number(doc, "optics.fov_half_housing_deg") - EDGE_MARGIN_DEG


def make_plan(
    cfg: Config,
    nx: int = 25,
    ny: int = 25,
    fov_half_deg: float | None = None,
    heldout_n: int = 12,
) -> Plan:
    """Calibration grid nx x ny over +/-fov_half_deg (both axes; default
    :func:`default_fov_half_deg`), then a heldout_n x heldout_n grid inset by half a
    calibration cell."""
    if fov_half_deg is None:
        fov_half_deg = default_fov_half_deg()
    if nx < 2 or ny < 2:
        raise OrvsError(f"grid must be at least 2 x 2, got {nx} x {ny}")
    if not 0 < fov_half_deg < 60:
        raise OrvsError(f"fov_half_deg must be in (0, 60) deg, got {fov_half_deg}")
    fov = math.radians(fov_half_deg)
    pts: list[PlanPoint] = []

    def add(kind: str, ax: np.ndarray, ay: np.ndarray) -> None:
        for ix, iy in _serpentine(ax, ay):
            x, y = machine_target(cfg.bench, ax[ix], ay[iy])
            pts.append(
                PlanPoint(
                    len(pts),
                    kind,
                    ix,
                    iy,
                    float(ax[ix]),
                    float(ay[iy]),
                    round(float(x), 3),
                    round(float(y), 3),
                )
            )

    add("cal", np.linspace(-fov, fov, nx), np.linspace(-fov, fov, ny))
    if heldout_n > 0:
        hx = fov / (nx - 1)
        hy = fov / (ny - 1)
        add(
            "heldout",
            np.linspace(-fov + hx, fov - hx, heldout_n),
            np.linspace(-fov + hy, fov - hy, heldout_n),
        )
    return Plan(nx, ny, fov, heldout_n, cfg.to_dict(), pts)


def check_travel(plan: Plan) -> None:
    """Refuse the whole plan if any target is outside the configured travel."""
    b = Config.from_dict(plan.config).bench
    bad = [
        p
        for p in plan.points
        if not (
            b.travel_x_mm[0] <= p.x_mm <= b.travel_x_mm[1]
            and b.travel_y_mm[0] <= p.y_mm <= b.travel_y_mm[1]
        )
    ]
    if bad:
        p = bad[0]
        raise OrvsError(
            f"plan refused before any motion: {len(bad)} of {len(plan.points)} targets "
            f"outside the travel X {b.travel_x_mm} Y {b.travel_y_mm} mm; first is point "
            f"{p.index} at X{p.x_mm:.3f} Y{p.y_mm:.3f} (angles {math.degrees(p.angle_x):.2f}, "
            f"{math.degrees(p.angle_y):.2f} deg)"
        )


def move_time_s(dist_mm: float, feed_mm_min: float, accel_mm_s2: float) -> float:
    """Rest-to-rest trapezoid time of a straight move (the driver's estimate)."""
    v, a = feed_mm_min / 60.0, accel_mm_s2
    if dist_mm <= 0:
        return 0.0
    if dist_mm < v * v / a:
        return 2.0 * math.sqrt(dist_mm / a)
    return dist_mm / v + v / a


def estimate_s(
    plan: Plan, start: tuple[float, float] | None = None, rate_hz: float = 50.0
) -> float:
    """Run time: moves at the configured feed/acceleration, settle, averaging."""
    c = Config.from_dict(plan.config)
    b, q = c.bench, c.acquire
    pos = start or b.center_mm
    total = 0.0
    for p in plan.points:
        d = math.hypot(p.x_mm - pos[0], p.y_mm - pos[1])
        total += move_time_s(d, b.feed_mm_min, b.accel_mm_s2) + q.settle_s
        # Idle is seen half a poll late on average; then one measurement marks the
        # start of the settle time and `samples` more are averaged
        total += 0.5 * q.poll_s + (1 + q.samples) / rate_hz
        pos = (p.x_mm, p.y_mm)
    return total
