"""Attitude sources for ``orvs validate run --attitude``: the plugin that
``orvs_validate.attitude_sources`` imports. Adds ``autopilot`` (the log's own
estimate, same as ``log``), ``reference``, ``reference+beacon`` and ``all``.

Options read: ``ahrs_config`` (TOML path), ``progress``.
"""

from __future__ import annotations

from typing import Any


def _series(log: Any, survey: Any, options: dict[str, Any], use_beacon: bool) -> Any:
    from orvs_validate.ahrs.reference import reference_result
    from orvs_validate.flightlog import AttitudeSeries

    r = reference_result(
        log, options.get("ahrs_config"), use_beacon, survey, progress=bool(options.get("progress"))
    )
    for f in r.flags:
        if f.kind in ("non_finite", "cov_blowup", "nis_high", "gate_reset"):
            log.notes.append(f"reference attitude: {f.kind} {f.t0:.1f}-{f.t1:.1f} s: {f.message}")
    log.notes.extend(f"reference attitude: {n}" for n in r.notes)
    name = "reference+beacon" if use_beacon else "reference"
    return AttitudeSeries(t=r.t, q=r.q, source=name)


def reference(log: Any, survey: Any, options: dict[str, Any]) -> Any:
    return _series(log, survey, options, False)


def reference_beacon(log: Any, survey: Any, options: dict[str, Any]) -> Any:
    return _series(log, survey, options, True)


def everything(log: Any, survey: Any, options: dict[str, Any]) -> dict[str, Any]:
    """autopilot, reference and (when the log has a usable sensor stream) reference+beacon."""
    from orvs.errors import OrvsError
    from orvs_validate.attitude_sources import from_log

    out = {
        "autopilot": from_log(log, survey, options),
        "reference": reference(log, survey, options),
    }
    try:
        out["reference+beacon"] = reference_beacon(log, survey, options)
    except OrvsError as exc:
        log.notes.append(f"reference+beacon skipped: {exc}")
    return out


def register(sources: dict[str, Any]) -> None:
    from orvs_validate.attitude_sources import from_log

    sources.setdefault("autopilot", from_log)
    sources["reference"] = reference
    sources["reference+beacon"] = reference_beacon
    sources["all"] = everything
