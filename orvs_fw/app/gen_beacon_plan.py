#!/usr/bin/env python3
"""Generate orvs_app_plan.h: the board's beacon frequency plan for the app's
beacon-table parameters (ORVS_BCN1_HZ .. ORVS_BCN4_HZ defaults).

hardware/frontend.toml [beacon_plans] states the plans as divisors of the
per-channel sample rate (beacon b at fs_ch / M_b, locked to the sampling;
orvs_fw/core/README.md "Several beacons"); ``orvs.config.beacon_plan`` is the one
reader and checks them. Entries 1 and 2 get the ``pair`` plan, entries 3 and 4
the ``quad`` plan's other divisors, so the first n entries are a locked plan for
every n (n = 2: the pair plan; n = 4: the quad plan, in another order, which the
core accepts). The app turns divisors into Hz at the port's conversion period
(orvs_app_beacon_defaults), since a beacon is built to one sensor's fs_ch.

usage: gen_beacon_plan.py FRONTEND_TOML OUTPUT_H
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

ENTRIES = 4  # = ORVS_MB_MAX (app.c checks the array's length against it)


def divisors(frontend: Path) -> list[int]:
    from orvs.config import beacon_plan

    pair, _ = beacon_plan("pair", frontend)
    quad, _ = beacon_plan("quad", frontend)
    out = list(pair) + [m for m in quad if m not in pair]
    if len(out) < ENTRIES:
        raise SystemExit(
            f"{frontend}: [beacon_plans] pair + quad give {len(out)} distinct divisors, "
            f"expected {ENTRIES} (one per beacon-table entry)"
        )
    return out[:ENTRIES]


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    frontend, out = Path(argv[1]), Path(argv[2])
    try:
        div = divisors(frontend)
    except Exception as exc:  # the reader's OrvsError names file and key
        print(f"gen_beacon_plan.py: {exc}", file=sys.stderr)
        return 2
    text = (
        "/* Generated from hardware/frontend.toml [beacon_plans] by\n"
        " * orvs_fw/app/gen_beacon_plan.py. Do not edit: change the board file. */\n"
        "#ifndef ORVS_APP_PLAN_H\n#define ORVS_APP_PLAN_H\n\n"
        "/* beacon-table entries 1..4: divisor M of the per-channel rate (beacon at fs_ch / M);\n"
        " * entries 1, 2 the pair plan, 3, 4 the rest of the quad plan */\n"
        f"#define ORVS_APP_BEACON_DIVISORS {{{', '.join(f'{m}u' for m in div)}}}\n\n"
        "#endif\n"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=out.name + ".")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
