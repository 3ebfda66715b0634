"""Where the attitude being validated comes from: ``--attitude NAME``.

A source is ``callable(log: FlightLog, survey: Survey, options: dict) ->
AttitudeSeries``. ``log`` (the default) is the autopilot's own estimate, chosen
by ``--attitude-source`` among the log's series. Other packages add theirs
without editing this file: a module ``orvs_validate.ahrs.sources`` (issue 7's
reference estimator), if present, is imported on first use and its
``register(sources)`` may add entries (e.g. ``reference``) to the dict.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from typing import Any

from orvs_validate.flightlog import AttitudeSeries, FlightLog, choose
from orvs_validate.survey import Survey

AttitudeSource = Callable[[FlightLog, Survey, dict[str, Any]], AttitudeSeries]
PLUGINS = ("orvs_validate.ahrs.sources",)


def from_log(log: FlightLog, survey: Survey, options: dict[str, Any]) -> AttitudeSeries:
    """The log's attitude: ``options["attitude_source"]`` or the preferred one."""
    name = choose(log.attitude, options.get("attitude_source"), "attitude", log.path)
    return log.attitude[name]


_SOURCES: dict[str, AttitudeSource] = {"log": from_log}
_loaded = False


def sources() -> dict[str, AttitudeSource]:
    """Every registered source (plugins loaded on the first call)."""
    global _loaded
    if not _loaded:
        _loaded = True
        for mod in PLUGINS:
            try:
                found = importlib.util.find_spec(mod) is not None
            except ModuleNotFoundError:
                found = False
            if found:
                importlib.import_module(mod).register(_SOURCES)
    return _SOURCES


def register(name: str, fn: AttitudeSource) -> None:
    _SOURCES[name] = fn
