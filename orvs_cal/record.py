"""The append-only run record: JSON lines, a header line then one line per
measured point, each written whole, flushed and fsync'ed before the next move,
so a crash, an alarm or a pulled cable loses nothing.

Reading is strict: every line must parse, points must be the plan's points in
order from 0 with none missing or repeated; anything else is an error naming
the line (the tool refuses to guess what a damaged record meant).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from orvs.errors import OrvsError
from orvs_cal.plan import Plan

VERSION = 1
POINT_KEYS = (
    "index",
    "kind",
    "ix",
    "iy",
    "angle_x",
    "angle_y",
    "x_mm",
    "y_mm",
    "n",
    "n_valid",
    "n_used",
    "xm",
    "ym",
    "xm_std",
    "ym_std",
    "flags",
)


@dataclass
class PointResult:
    """One measured point. xm/ym are None when the point is flagged."""

    index: int
    kind: str
    ix: int
    iy: int
    angle_x: float  # nominal [rad]
    angle_y: float
    x_mm: float  # machine position reported at Idle
    y_mm: float
    n: int  # measurements taken
    n_valid: int  # without an invalid status bit
    n_used: int  # after outlier rejection
    xm: float | None
    ym: float | None
    xm_std: float | None  # per-measurement noise (1-sigma) of the used ones
    ym_std: float | None
    flags: list[str]  # e.g. ["saturated"], ["no_signal"], ["out_of_range"]
    status_or: int = 0
    snr_x: float | None = None
    snr_y: float | None = None
    t_us: int = 0  # sensor time of the first averaged measurement
    raw_xm: list[float] = field(default_factory=list)
    raw_ym: list[float] = field(default_factory=list)
    raw_status: list[int] = field(default_factory=list)
    truth_angle_x: float | None = None  # virtual bench only: the true sensor angles
    truth_angle_y: float | None = None


@dataclass
class Record:
    path: Path
    header: dict[str, Any]
    points: list[dict[str, Any]]

    @property
    def next_index(self) -> int:
        return len(self.points)

    def append(self, pr: PointResult) -> None:
        if pr.index != self.next_index:
            raise OrvsError(
                f"{self.path}: would write point {pr.index}, expected {self.next_index}"
            )
        d = asdict(pr)
        _append_line(self.path, d | {"type": "point"})
        self.points.append(d)


def _append_line(path: Path, obj: dict[str, Any]) -> None:
    data = (json.dumps(obj, separators=(",", ":")) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, data)  # one write of a whole line
        os.fsync(fd)
    finally:
        os.close(fd)


def create(path: Path, plan: Plan, extra: dict[str, Any] | None = None) -> Record:
    if path.exists():
        raise OrvsError(
            f"{path}: record exists; use --resume to continue it or choose another file"
        )
    header = {
        "type": "header",
        "version": VERSION,
        "plan_sha": plan.sha,
        "plan": plan.to_dict(),
        **(extra or {}),
    }
    _append_line(path, header)
    return Record(path, header, [])


def read(path: Path, plan: Plan | None = None) -> Record:
    """Read and validate a record; ``plan`` (if given) must be the record's plan."""
    try:
        lines = Path(path).read_bytes().split(b"\n")
    except FileNotFoundError as exc:
        raise OrvsError(f"{path}: no such record") from exc
    if lines and lines[-1] == b"":
        lines.pop()
    elif lines:
        raise OrvsError(
            f"{path}: line {len(lines)}: truncated (no end of line); the record "
            "is damaged, refusing to guess"
        )
    if not lines:
        raise OrvsError(f"{path}: line 1: empty record, expected a header line")
    objs = []
    for n, raw in enumerate(lines, 1):
        try:
            obj = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise OrvsError(
                f"{path}: line {n}: not valid JSON ({exc}); the record is "
                "damaged, refusing to guess"
            ) from exc
        if not isinstance(obj, dict):
            raise OrvsError(f"{path}: line {n}: expected a JSON object")
        objs.append(obj)
    header = objs[0]
    if header.get("type") != "header" or header.get("version") != VERSION:
        raise OrvsError(f"{path}: line 1: expected a version-{VERSION} header line")
    rec_plan = Plan.from_dict(header.get("plan", {}), f"{path}: line 1")
    if rec_plan.sha != header.get("plan_sha"):
        raise OrvsError(f"{path}: line 1: plan does not match its hash; damaged header")
    if plan is not None and plan.sha != rec_plan.sha:
        raise OrvsError(
            f"{path}: line 1: record is for plan {rec_plan.sha}, not this plan {plan.sha}"
        )
    points: list[dict[str, Any]] = []
    for n, obj in enumerate(objs[1:], 2):
        if obj.get("type") != "point":
            raise OrvsError(f"{path}: line {n}: expected a point line")
        missing = [k for k in POINT_KEYS if k not in obj]
        if missing:
            raise OrvsError(f"{path}: line {n}: point lacks {', '.join(missing)}")
        want = len(points)
        if obj["index"] != want:
            raise OrvsError(
                f"{path}: line {n}: point {obj['index']} where point {want} was "
                "expected (repeated or missing point)"
            )
        if want >= len(rec_plan.points):
            raise OrvsError(f"{path}: line {n}: more points than the plan has")
        pp = rec_plan.points[want]
        if (obj["ix"], obj["iy"], obj["kind"]) != (pp.ix, pp.iy, pp.kind):
            raise OrvsError(f"{path}: line {n}: point {want} is not the plan's point {want}")
        obj.pop("type")
        points.append(obj)
    return Record(Path(path), header, points)


def plan_of(rec: Record) -> Plan:
    return Plan.from_dict(rec.header["plan"])
