"""Plans (serpentine, travel refused whole before motion, run-time estimate) and
the append-only record (strict reading names the damaged line; resume index)."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest

from orvs.errors import OrvsError
from orvs_cal import record
from orvs_cal.plan import check_travel, estimate_s, make_plan, move_time_s
from orvs_cal.record import PointResult
from orvs_cal.rig import Config, machine_target


def test_plan_is_thesis_grid_serpentine_with_heldout() -> None:
    p = make_plan(Config(), 25, 25, 11.5, 12)
    cal = [q for q in p.points if q.kind == "cal"]
    held = [q for q in p.points if q.kind == "heldout"]
    assert len(cal) == 625 and len(held) == 144
    assert [q.ix for q in cal[:25]] == list(range(25))
    assert [q.ix for q in cal[25:50]] == list(range(24, -1, -1))  # serpentine
    steps = {
        round(math.degrees(b.angle_x - a.angle_x), 9)
        for a, b in itertools.pairwise(cal)
        if a.iy == b.iy
    }
    assert steps == {round(23 / 24, 9), round(-23 / 24, 9)}  # equally spaced angles
    # machine targets are d tan(angle) from the axis point (planar stage at 3 m)
    q = cal[0]
    x, y = machine_target(Config().bench, q.angle_x, q.angle_y)
    assert q.x_mm == pytest.approx(-750 + 3000 * math.tan(q.angle_x), abs=1e-3)
    assert (q.x_mm, q.y_mm) == pytest.approx((float(x), float(y)), abs=1e-3)
    held_x = sorted({round(h.angle_x, 12) for h in held})
    cal_x = sorted({round(c.angle_x, 12) for c in cal})
    assert not set(held_x) & set(cal_x)  # held-out points are never calibration nodes


def test_plan_outside_travel_is_refused_whole() -> None:
    p = make_plan(Config(), 25, 25, 15.0, 0)  # +/-15 deg at 3 m needs +/-804 mm
    with pytest.raises(OrvsError, match=r"refused before any motion: 96 of 625 targets"):
        check_travel(p)
    check_travel(make_plan(Config(), 25, 25, 11.5, 12))


def test_estimate_counts_moves_settle_and_averaging() -> None:
    assert move_time_s(100, 6000, 500) == pytest.approx(1.2)
    assert move_time_s(10, 6000, 500) == pytest.approx(2 * math.sqrt(10 / 500))
    p = make_plan(Config(), 25, 25, 11.5, 0)
    est = estimate_s(p)
    q = Config().acquire
    floor = 625 * (q.settle_s + q.samples / 50.0)
    assert floor < est < floor + 625 * 1.5
    assert est < 15 * 60  # the aim for 25 x 25


def _point(p: object, i: int) -> PointResult:
    pp = p.points[i]  # type: ignore[attr-defined]
    return PointResult(
        i,
        pp.kind,
        pp.ix,
        pp.iy,
        pp.angle_x,
        pp.angle_y,
        pp.x_mm,
        pp.y_mm,
        25,
        25,
        25,
        0.1,
        0.2,
        1e-4,
        1e-4,
        [],
    )


def test_record_append_resume_and_damage(tmp_path: Path) -> None:
    plan = make_plan(Config(), 5, 5, 10.0, 2)
    path = tmp_path / "rec.jsonl"
    rec = record.create(path, plan)
    for i in range(7):
        rec.append(_point(plan, i))
    with pytest.raises(OrvsError, match="exists"):
        record.create(path, plan)
    back = record.read(path, plan)
    assert back.next_index == 7  # resume continues at the first missing point
    with pytest.raises(OrvsError, match="expected 7"):
        back.append(_point(plan, 8))  # never skips one
    other = make_plan(Config(), 5, 5, 9.0, 2)
    with pytest.raises(OrvsError, match="line 1: record is for plan"):
        record.read(path, other)

    lines = path.read_text().splitlines(keepends=True)
    bad = tmp_path / "bad.jsonl"
    bad.write_text("".join(lines[:4]) + lines[4][:40] + "}\n" + "".join(lines[5:]))
    with pytest.raises(OrvsError, match=r"bad.jsonl: line 5: not valid JSON.*refusing to guess"):
        record.read(bad)
    dup = tmp_path / "dup.jsonl"
    dup.write_text("".join(lines[:4]) + lines[3] + "".join(lines[4:]))
    with pytest.raises(OrvsError, match=r"line 5: point 2 where point 3 was expected"):
        record.read(dup)
    trunc = tmp_path / "trunc.jsonl"
    trunc.write_text("".join(lines)[:-10])
    with pytest.raises(OrvsError, match=r"line 8: truncated"):
        record.read(trunc)
    swapped = tmp_path / "swap.jsonl"
    d = json.loads(lines[2])
    d["ix"] = 3
    swapped.write_text(lines[0] + lines[1] + json.dumps(d) + "\n")
    with pytest.raises(OrvsError, match=r"line 3: point 1 is not the plan's point 1"):
        record.read(swapped)


def test_default_fov_comes_from_the_board_file(tmp_path) -> None:
    """The calibrated half FOV has one home: the board's housing cut less the edge."""
    from orvs import config
    from orvs_cal.plan import EDGE_MARGIN_DEG, default_fov_half_deg

    housing = config.number(config.load_frontend(), "optics.fov_half_housing_deg")
    assert default_fov_half_deg() == pytest.approx(housing - EDGE_MARGIN_DEG)
    assert make_plan(Config(), 3, 3).fov_half_rad == pytest.approx(
        math.radians(housing - EDGE_MARGIN_DEG)
    )
    board = config.FRONTEND_TOML.read_text(encoding="utf-8")
    moved = tmp_path / "frontend.toml"
    moved.write_text(board.replace("fov_half_housing_deg = 12.0", "fov_half_housing_deg = 10.0"))
    assert default_fov_half_deg(moved) == pytest.approx(10.0 - EDGE_MARGIN_DEG)
