"""Fixtures for the C-core binding tests: the binding (fails with the
`make host` hint if it is not built) and a synthetic beacon scene."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest


@pytest.fixture(scope="session")
def dsp():
    from orvs import dsp as mod
    from orvs.errors import OrvsError

    try:
        mod.CoreConfig.default()
    except OrvsError as exc:
        pytest.fail(str(exc))
    return mod


def scene(
    amps: tuple[float, float, float, float],
    freq_hz: float = 1000.0,
    phase: float = 0.3,
    noise: float = 0.0,
    harmonics: bool = True,
    seed: int = 1,
    stage_ratio: float | None = None,
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """sample_fn for Core.acquire: channel c sees a band-passed square wave with
    fundamental amplitude amp [counts] around mid-scale (stage 2 = stage 3 /
    stage_ratio, default the board's stage_gain_ratio),
    odd harmonics 2/(1+n^2) with a lag, Gaussian noise, 16-bit clipping."""
    if stage_ratio is None:
        from orvs import dsp

        stage_ratio = dsp.CoreConfig.default().stage_gain_ratio
    a = np.zeros(9)
    a[1:5] = amps
    a[5:9] = np.asarray(amps) / stage_ratio
    rng = np.random.default_rng(seed)

    def fn(ch: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
        th = 2 * np.pi * freq_hz * (t_ns * 1e-9) + phase
        w = np.sin(th)
        if harmonics:
            for n in range(3, 17, 2):
                w = w + 2.0 / (1 + n * n) * np.sin(n * th - 0.2 * n)
        v = 32768.0 + a[ch] * w
        if noise:
            v = v + noise * rng.standard_normal(len(ch))
        return np.clip(np.rint(v), 0, 65535).astype(np.uint16)

    return fn


@pytest.fixture
def make_scene():
    return scene
