"""The verdict's bound against the truth, from both sides, on the fast subset
of the bound test matrix (orvs_validate.matrix; the full matrix runs from
``orvs validate bench --matrix``), plus the issue's failing cases.

Coverage: every bound the report calls a bound contains the truth. Tightness:
with an RTK GPS the bound is the true error plus at most a few tenths (a bound
scaled by 10 fails here), and the bias is recovered within 0.05 deg."""

from __future__ import annotations

import numpy as np
import pytest

from orvs_validate import matrix


@pytest.fixture(scope="module")
def fast():
    return matrix.run_matrix(matrix.cases(fast=True))


def test_every_bound_contains_the_truth(fast):
    miss = [
        (c["gps"], c["passes"], c["bias_deg"], k)
        for c in fast["cases"]
        for k, ok in c["covered"].items()
        if not ok
    ]
    assert not miss
    assert fast["bound_coverage"] == 1.0


def test_rtk_bound_is_tight_and_bias_recovered(fast):
    rtk = [c for c in fast["cases"] if c["gps"] == "rtk"]
    assert rtk
    for c in rtk:
        # from above: the truth plus a tenth or two, never a loose "safe" figure
        assert 0.0 <= c["bound_excess_deg"] <= 0.3, c
        assert c["bias_separable"]
        for ax in ("roll", "pitch"):
            assert abs(c["bias_error_deg"][ax]) <= 0.06, c
            assert c["bias_sigma_deg"][ax] < 0.05
    assert fast["bound_excess_rtk_deg"] <= 0.2
    # the summary's figure is the one-beacon RTK cases' roll/pitch error (issue 11's key)
    worst = max(
        abs(c["bias_error_deg"][ax])
        for c in rtk
        if c["layout"] == "one"
        for ax in ("roll", "pitch")
    )
    assert fast["rtk_bias_error_max_deg"] == worst <= 0.05


def test_loose_gps_says_so_and_stays_sound(fast):
    """COTS on one-way passes and thesis-grade GPS: the bias cannot be told
    from a GPS offset; the bound is loose but contains the truth."""
    for c in fast["cases"]:
        if c["layout"] != "one":
            continue  # several beacons tell the bias from the GPS: tests below
        if c["gps"] == "thesis" or (c["gps"] == "cots" and c["passes"] == "one-way"):
            assert not c["bias_separable"], c
            assert c["bound_deg"] >= c["true_max_error_deg"]
            # the thesis's per-pass figure would have hidden the bias: the verdict does not
            if abs(c["bias_deg"]) >= 3:
                assert c["bound_deg"] > abs(c["bias_deg"])


def test_bound_tracks_the_gps_grade(fast):
    """The bound's looseness is the GPS prior through the geometry: K x
    offset_sigma / height (3 x 3 m / 40 m = 13 deg COTS, 3 x 5 m / 40 m = 21
    deg thesis), so it sits at the truth plus about that (both sides)."""
    import math

    for c in fast["cases"]:
        prior = {"rtk": 0.02, "cots": 3.0, "thesis": 5.0}[c["gps"]]
        slack = math.degrees(3 * prior / 40.0)
        if c["layout"] != "one" and c["gps"] != "rtk":
            # several beacons: the bound uses the fitted GPS offsets where the
            # layout separates them (bound.py), far inside the prior's slack
            assert 0.0 <= c["bound_excess_deg"] <= 0.3 * slack, c
            continue
        assert c["bound_excess_deg"] >= 0.8 * slack - 0.05, c
        assert c["bound_excess_deg"] <= 1.6 * slack + 0.3, c


def test_average_is_centred_at_the_ends_of_a_run():
    """The bound's within-pass average of a ramp (an error that grows along the
    pass: a yaw bias seen by an off-axis beacon) is the ramp itself at every
    sample, the run's ends included (a one-sided window there lags it by a
    quarter window: 0.1 deg short of the truth with 5 deg of yaw)."""
    from orvs_validate.bound import smooth_in_passes

    t = np.arange(100) * 0.02
    pid = np.repeat([0, 1], 50)
    ramp = np.stack([t, -2.0 * t], -1)
    got, cnt = smooth_in_passes(ramp, t, pid)
    assert np.allclose(got, ramp, atol=1e-12)
    assert cnt[0] == cnt[49] == cnt[50] == 1 and cnt[25] == 25  # narrower, not one-sided


def _several(fast):
    return [c for c in fast["cases"] if c["layout"] != "one"]


def test_several_beacon_cases_are_in_the_matrix(fast):
    """Every layout with every grade, and the --json keys for them."""
    sb = fast["several_beacons"]
    assert {(c["layout"], c["gps"]) for c in _several(fast)} == {
        (lay, g) for lay in matrix.LAYOUTS for g in matrix.GRADES
    }
    assert set(sb["by_layout_grade"]) == {
        f"{lay}/{g}" for lay in matrix.LAYOUTS for g in matrix.GRADES
    }
    assert sb["n_cases"] == len(_several(fast))
    for key, g in sb["by_layout_grade"].items():
        lay, grade = key.split("/")
        rs = [c for c in _several(fast) if c["layout"] == lay and c["gps"] == grade]
        # the counts are the per-case flags, not a figure of their own
        assert g["separable"] == sum(c["bias_separable"] for c in rs)
        assert g["separable_axes"]["yaw"] == sum(c["bias_separable_axes"]["yaw"] for c in rs)
        assert g["n_cases"] == len(rs) == g["covered"]
    # the text table: a line per case (yaw shown where the verdict reports it), the
    # several-beacon block a line per layout/grade
    lines = matrix.table(fast).splitlines()
    assert "yaw b^" in lines[0] and len(lines) == 1 + len(fast["cases"]) + 3 + len(
        sb["by_layout_grade"]
    )
    assert lines[-1].split()[0] == "square/thesis"


def test_several_beacons_every_bound_contains_the_truth(fast):
    """Coverage 100 % on the several-beacon cases, the bias interval and bound
    checked on yaw too (every case reports it)."""
    for c in _several(fast):
        assert all(c["covered"].values()), c
        assert "yaw" in c["recovered_bias_deg"], c
    assert fast["several_beacons"]["bound_coverage"] == 1.0


def test_several_beacons_truth_is_each_beacons_own(fast):
    """The true error is looked up per used measurement of its own beacon (four
    share an instant): the matched angle is the sample's, bit for bit."""
    from orvs_validate.align import Alignment
    from orvs_validate.analysis import analyse

    case = next(c for c in matrix.cases(fast=True) if c.get("layout") == "square")
    fl = matrix.flight(case)
    a = analyse(fl["sensor"], fl["attitude"], fl["position"], fl["survey"],
                Alignment(method="shared clock", offset_s=0.0, drift_ppm=0.0))  # fmt: skip
    j = matrix.used_index(fl["sensor"], a.samples.t, a.samples.mx)
    assert np.array_equal(fl["sensor"].angle_x[j], a.samples.mx)
    assert np.array_equal(fl["sensor"].ids()[j], a.samples.beacon_id)
    assert len(np.unique(a.samples.beacon_id)) == 4


def test_several_beacons_yaw_recovered_with_any_gps(fast):
    """A pair across the track or the square sees heading in every pass (issue
    14: 0.007 deg per pass), whatever the GPS: yaw separable, recovered to a
    tenth of a degree (injected up to 3 deg), its sigma neither absurdly tight
    nor loose."""
    for c in _several(fast):
        assert c["bias_separable_axes"]["yaw"], c
        assert abs(c["bias_error_deg"]["yaw"]) <= 0.1, c
        assert 0.003 <= c["bias_sigma_deg"]["yaw"] <= 0.2, c
        # with drift off the flight's bias is the injected one; with it on, the
        # yaw wander (0.15 deg) averages to at most a few tenths
        gap = abs(c["flight_bias_deg"]["yaw"] - c["injected_bias_deg"]["yaw"])
        assert gap <= (0.5 if c["drift"] else 0.01), c


def test_several_beacons_rtk_bias_tight(fast):
    for c in _several(fast):
        if c["gps"] == "rtk":
            assert c["bias_separable"], c
            assert 0.0 <= c["bound_excess_deg"] <= 0.3, c
            for ax in ("roll", "pitch"):
                assert abs(c["bias_error_deg"][ax]) <= 0.06, c


def test_square_tells_every_axis_from_the_gps_without_rtk(fast):
    """Issue 14's target in the matrix: the 6 m square tells roll, pitch and
    yaw from a COTS or thesis-grade GPS offset (the one-beacon cases with the
    same GPS never: checked above, so this is the layout's doing), each within
    0.1 deg of the flight's bias."""
    cases = [c for c in _several(fast) if c["layout"] == "square" and c["gps"] != "rtk"]
    assert cases
    for c in cases:
        assert c["bias_separable"] and all(c["bias_separable_axes"].values()), c
        for ax in ("roll", "pitch", "yaw"):
            assert abs(c["bias_error_deg"][ax]) <= 0.1, c


def test_pair_tells_roll_from_a_cots_gps(fast):
    """The pair across the track with COTS GPS: roll told apart, within 0.1 deg."""
    cases = [c for c in _several(fast) if c["layout"] == "pair" and c["gps"] == "cots"]
    assert cases
    for c in cases:
        assert c["bias_separable_axes"]["roll"], c
        assert abs(c["bias_error_deg"]["roll"]) <= 0.1, c


def test_bias_from_a_sensor_flight_is_in_the_bound(tmp_path):
    """The issue's case: `orvs sim flight --sensor analytic --bias-roll 3
    --bias-pitch -2 --duration 240` (thesis-grade GPS), validated: the bound
    holds the true 3.1 deg and the text says the bias is not separable."""
    import json

    from orvs.cli import main

    d = tmp_path / "f"
    assert main(["sim", "flight", "--out", str(d), "--sensor", "analytic", "--bias-roll", "3",
                 "--bias-pitch", "-2", "--duration", "240"]) == 0  # fmt: skip
    truth = json.loads((d / "truth.json").read_text())["max_att_err_angle_deg"]
    assert main(["validate", "run", str(d / "flight.tlog"), "--survey", str(d / "survey.toml"),
                 "--out", str(d / "rep"), "--no-rrd"]) == 0  # fmt: skip
    s = json.loads((d / "rep" / "summary.json").read_text())
    v = s["verdict"]
    assert v["attitude_error_bound_deg"] >= truth > 3.0
    assert not v["bias_separable"]
    assert "cannot be told from a GPS offset" in v["text"]
    for k in ("bias_deg", "bias_sigma_deg", "within_pass_variation_deg"):
        assert {"roll", "pitch"} <= set(v[k])
    assert "partial" not in s
    assert np.isfinite(v["attitude_error_bound_deg"])
