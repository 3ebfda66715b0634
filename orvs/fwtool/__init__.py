"""`orvs fw`: the firmware's command group (build, bench; flash and monitor are
added by the STM32F4 port's modules, one registration line each below).

May import: orvs (protocol, windows, dsp, errors). Each subcommand lives in its
own module, imported only when the group is used.
"""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from orvs.fwtool import bench, build, flash, monitor

    build.register(sub)
    bench.register(sub)
    flash.register(sub)
    monitor.register(sub)
