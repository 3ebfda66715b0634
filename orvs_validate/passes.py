"""Passes: runs of valid measurements (no invalid status bit), thesis 7.4.

A pass ends where valid measurements stop for longer than ``max_gap_s``;
runs shorter than ``min_samples`` are dropped (reported as such).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass
class Pass:
    index: int
    idx: npt.NDArray[np.int64]  # indices into the measurement arrays
    t0: float
    t1: float

    @property
    def duration(self) -> float:
        return self.t1 - self.t0


def find_passes(
    t: npt.NDArray[np.float64], usable: npt.NDArray[np.bool_], max_gap_s: float, min_samples: int
) -> tuple[list[Pass], int]:
    """Passes over ``t`` where ``usable``; returns (passes, runs dropped as too short)."""
    idx = np.flatnonzero(usable)
    if len(idx) == 0:
        return [], 0
    breaks = np.flatnonzero(np.diff(t[idx]) > max_gap_s) + 1
    passes: list[Pass] = []
    dropped = 0
    for run in np.split(idx, breaks):
        if len(run) < min_samples:
            dropped += 1
            continue
        passes.append(Pass(index=len(passes), idx=run, t0=float(t[run[0]]), t1=float(t[run[-1]])))
    return passes, dropped
