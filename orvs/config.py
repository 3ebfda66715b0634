"""hardware/frontend.toml for Python: the one source of every board number.

``load_frontend()`` is the one reader of the board file (tomllib; the packaged
copy by default, found through :mod:`orvs.resources`); ``number(doc,
"adc.throughput_sps")`` fetches one value by dotted key with an error naming the
file and key; ``beacon_plan(name)`` reads a ``[beacon_plans]`` entry (divisors
of the per-channel rate, clock tolerance) and ``beacon_plan_hz(name, fs_ch)`` /
``plan_hz`` turn it into Hz (the one conversion; ``channel_rate_hz`` gives fs_ch
from a port's conversion period). ``link_budget.frontend.load_frontend()`` builds the typed,
validated dataclasses on top of this. The firmware gets the same numbers
through the generated orvs_board.h; Python code that needs the core's view of
them uses ``orvs.dsp.CoreConfig.default()``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from orvs import resources
from orvs.errors import OrvsError

# The packaged board file (hardware/frontend.toml in the checkout).
FRONTEND_TOML = resources.board_file(check=False)  # checked when read


def load_frontend(path: str | Path | None = None) -> dict[str, Any]:
    """The parsed board file (default :data:`FRONTEND_TOML`), with ``_source`` its
    path; OrvsError naming the file when it is missing, unreadable or not TOML."""
    p = Path(path) if path is not None else FRONTEND_TOML
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise OrvsError(f"{p}: no such front-end file") from None
    except OSError as exc:
        raise OrvsError(f"{p}: cannot read the board file: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise OrvsError(f"{p}: byte {exc.start}: not UTF-8 text (a TOML board file)") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise OrvsError(f"{p}: not valid TOML: {exc}") from None
    doc.setdefault("_source", str(p))
    return doc


def number(doc: dict[str, Any], key: str) -> float:
    """A finite number at a dotted key ("section.name"); OrvsError names file and key."""
    src = doc.get("_source", "frontend.toml")
    node: Any = doc
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise OrvsError(f"{src}: key {key} missing")
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, int | float) or not math.isfinite(node):
        raise OrvsError(f"{src}: key {key}: expected a finite number, got {node!r}")
    return float(node)


def _doc(doc: dict[str, Any] | str | Path | None) -> dict[str, Any]:
    return doc if isinstance(doc, dict) else load_frontend(doc)


def beacon_plan(
    name: str, doc: dict[str, Any] | str | Path | None = None
) -> tuple[tuple[int, ...], float]:
    """A ``[beacon_plans]`` entry: (divisors M_b, clock tolerance [fraction]).

    Beacon b (id = index) runs at fs_ch / M_b, fs_ch the per-channel sample rate
    of the simultaneous plan (one conversion period x 4 channels; the thesis
    plan's 2-channel rate is twice it, so the same frequencies stay locked);
    :func:`beacon_plan_hz` turns the divisors into Hz. ``doc``: a parsed board
    file (:func:`load_frontend`), its path, or None for the packaged one.
    OrvsError names the file and key: divisors must be distinct even integers
    >= 2 (an even M puts every harmonic and alias of a beacon on odd multiples
    of fs_ch / M, orthogonal over whole periods; orvs_fw/core/README.md
    "Several beacons"), the tolerance a number in [0, 0.5]."""
    d = _doc(doc)
    src = d.get("_source", "frontend.toml")
    plans = d.get("beacon_plans")
    if not isinstance(plans, dict):
        raise OrvsError(f"{src}: missing table [beacon_plans]")
    names = sorted(k for k, v in plans.items() if isinstance(v, dict))
    if name not in names:
        raise OrvsError(f"{src}: beacon plan {name!r}: expected one of {names} ([beacon_plans])")
    entry = plans[name]
    key = f"beacon_plans.{name}"
    div = entry.get("divisor")
    if not isinstance(div, list) or not div:
        raise OrvsError(
            f"{src}: {key}.divisor: expected a list of even integers (beacon b at fs_ch / M_b)"
        )
    for i, m in enumerate(div):
        if isinstance(m, bool) or not isinstance(m, int) or m < 2 or m % 2:
            raise OrvsError(f"{src}: {key}.divisor[{i}]: expected an even integer >= 2, got {m!r}")
    if len(set(div)) != len(div):
        raise OrvsError(f"{src}: {key}.divisor: two beacons share a divisor (a frequency)")
    tol = entry.get("tolerance")
    if (
        isinstance(tol, bool)
        or not isinstance(tol, int | float)
        or not math.isfinite(tol)
        or not 0.0 <= tol <= 0.5
    ):
        raise OrvsError(f"{src}: {key}.tolerance: expected a fraction in [0, 0.5], got {tol!r}")
    return tuple(int(m) for m in div), float(tol)


def plan_hz(divisors: Sequence[int], fs_channel_hz: float, name: str = "plan") -> tuple[float, ...]:
    """The one conversion of a locked plan into Hz: fs_ch / M_b for each divisor at
    the per-channel rate fs_channel_hz [Hz] (see :func:`channel_rate_hz`)."""
    if not (math.isfinite(fs_channel_hz) and fs_channel_hz > 0):
        raise OrvsError(
            f"beacon plan {name!r}: fs_channel_hz: expected > 0 Hz, got {fs_channel_hz!r}"
        )
    return tuple(float(fs_channel_hz) / int(m) for m in divisors)


def beacon_plan_hz(
    name: str, fs_channel_hz: float, doc: dict[str, Any] | str | Path | None = None
) -> tuple[float, ...]:
    """The beacons' nominal square-wave frequencies [Hz] of a ``[beacon_plans]``
    entry at the per-channel rate fs_channel_hz [Hz] (:func:`plan_hz`). A beacon
    is built to one sensor's fs_ch: the board's timer-rounded period (10750 ns per
    conversion) and the host port's (10638 ns) give different frequencies."""
    return plan_hz(beacon_plan(name, doc)[0], fs_channel_hz, name)


# Channels converted round-robin per window in the simultaneous plan (both pairs,
# stage 3): the per-channel rate the beacon plans are locked to.
PLAN_CHANNELS = 4


def channel_rate_hz(conversion_period_ns: float, n_channels: int = PLAN_CHANNELS) -> float:
    """Per-channel sample rate [Hz] of a round-robin over n_channels at one
    conversion period [ns]: 1e9 / (period x n)."""
    if not (conversion_period_ns > 0 and n_channels >= 1):
        raise OrvsError(
            f"channel_rate_hz: expected a period > 0 ns and >= 1 channel, got "
            f"{conversion_period_ns!r} ns, {n_channels!r}"
        )
    return 1e9 / (float(conversion_period_ns) * int(n_channels))
