"""Shared simulated flights for the estimator tests (small: 60-120 s)."""

from __future__ import annotations

import pytest

from orvs_sim.aircraft import TruthConfig, simulate_truth


@pytest.fixture(scope="module")
def legs3():
    return simulate_truth(TruthConfig(duration_s=70.0, wind_mps=3.0, pattern="legs", seed=11))


@pytest.fixture(scope="module")
def legs12():
    return simulate_truth(TruthConfig(duration_s=70.0, wind_mps=12.0, pattern="legs", seed=12))
