"""`orvs validate bench`'s several-beacon keys (issue 14) from both sides: they
contain the truth and are not uselessly loose, and the issue's targets hold:
the fit models the GPS's per-pass offset and drift, its correlated per-fix
error and the estimate's wander (orvs_validate/error_model.py), and the
planner plans the flown passes under the same model. Without that model (the
fit of the previous session) the targets fail: the roll error was 0.106 and
the square's 0.763 deg, the sigma 4-60x the planner's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import orvs_validate.bench as bench

pytestmark = pytest.mark.slow  # two 300 s analytic flights, ~20 s


@pytest.fixture(scope="module")
def sb(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    def serial(out: Path, configs: dict, opts: dict) -> tuple[dict, dict]:
        # the flights in this process (the bench runs them as a batch on a local cluster)
        return {n: bench.synthesise(str(out / n), c) for n, c in configs.items()}, {}

    mp = pytest.MonkeyPatch()
    mp.setattr(bench, "_flights", serial)
    try:
        return bench.several_beacons(tmp_path_factory.mktemp("sb"), {})
    finally:
        mp.undo()


def test_keys_contain_truth_and_are_not_loose(sb: dict[str, Any]) -> None:
    pair, sq = sb["pair_cots"], sb["square_thesis"]
    assert pair["passes"] == sq["passes"] == 8
    for case in (pair, sq):
        for ax in ("roll", "pitch", "yaw"):
            # against the injected constant: the sigma now carries the estimate's
            # own wander (0.05 deg, yaw 0.15 deg Gauss-Markov over 60 s)
            assert case["bias_error_deg"][ax] <= 3 * case["bias_sigma_deg"][ax], ax
        assert case["bound_contains_truth"] is True
        assert case["verdict"]["bias_separable_axes"]["yaw"] is True
    # not loose: the sigma of what the layout sees is what the wander allows
    # (yaw 0.085 deg over 300 s) and the GPS hides (pair pitch), no more
    assert pair["bias_sigma_deg"]["roll"] < 0.1 and pair["bias_sigma_deg"]["yaw"] < 0.12
    assert max(sq["bias_sigma_deg"].values()) < 0.12
    assert pair["bias_sigma_deg"]["pitch"] > 0.1  # a cross-track pair does not see pitch
    assert sb["yaw_bias_error_deg"] == pair["bias_error_deg"]["yaw"]
    assert sb["roll_bias_error_cots_pair_deg"] == pair["bias_error_deg"]["roll"]
    assert sb["square_max_bias_error_deg"] == max(sq["bias_error_deg"].values())


def test_issue_14_targets(sb: dict[str, Any]) -> None:
    """The issue's targets on the bench's two flights (seeds 31, 32). The yaw
    targets rest on the flight's luck as much as on the fit: the simulated
    estimate's yaw wanders by 0.15 deg (60 s), so its 300 s mean is known to
    0.085 deg only (1-sigma, the planner's figure too); on four other seeds the
    pair's yaw error was 0.01-0.09 (one above 0.05) and the square's worst
    axis 0.06-0.14 (two above 0.1), the roll always within 0.1."""
    pair, sq = sb["pair_cots"], sb["square_thesis"]
    assert sb["roll_bias_error_cots_pair_deg"] <= 0.1 and sb["yaw_bias_error_deg"] <= 0.05
    assert sb["square_max_bias_error_deg"] <= 0.1
    for case in (pair, sq):
        # within 1.5x of the planner's on the flown passes, and not far below it
        assert all(0.5 <= v <= 1.5 for v in case["sigma_over_planner"].values())
    # the verdict: the square's roll and pitch told apart from a thesis-grade GPS
    assert sq["verdict"]["bias_separable"] is True
    assert pair["verdict"]["bias_separable_axes"]["roll"] is True


def test_bias_against_the_flights_own_mean_error(sb: dict[str, Any]) -> None:
    """Against the flight's own mean error (injected + the wander's average, the
    matrix's truth), every axis the layout separates is recovered far inside the
    issue's 0.05 / 0.1 deg, on any seed (the matrix's worst yaw error over 40
    cases per layout is 0.006 deg); the injected-value error is the wander's
    average on top of it. Both sides: the flight's bias is the injected one plus
    a wander of at most 0.3 deg, and the recovered bias is not the injected one
    copied (it then differs from the flight's by that wander)."""
    pair, sq = sb["pair_cots"], sb["square_thesis"]
    for case, axes in ((pair, ("roll", "yaw")), (sq, ("roll", "pitch", "yaw"))):
        for ax in axes:
            assert case["bias_error_vs_flight_deg"][ax] <= 0.05, ax
        inj = {"roll": 0.3, "pitch": -0.2, "yaw": 2.0}
        for ax, v in inj.items():
            assert abs(case["flight_bias_deg"][ax] - v) < 0.3, ax
        assert max(abs(case["flight_bias_deg"][ax] - inj[ax]) for ax in inj) > 0.005
    assert sb["square_max_bias_error_vs_flight_deg"] == max(sq["bias_error_vs_flight_deg"].values())
