"""Which ORVS status bits make a measurement unusable.

The definition is the firmware's (``ORVS_ST_INVALID_MASK`` in
``orvs_fw/core/include/orvs/status.h``), taken from the core binding
``orvs.dsp`` when it is built; otherwise composed from the bit names of the
generated MAVLink dialect (the same XML enum), so reading a log does not need
the compiled core.
"""

from __future__ import annotations

from functools import cache

# The bits status.h ORs into ORVS_ST_INVALID_MASK, by their dialect names.
_INVALID_BITS = (
    "ORVS_ST_SAT_X",
    "ORVS_ST_SAT_Y",
    "ORVS_ST_NO_SIGNAL_X",
    "ORVS_ST_NO_SIGNAL_Y",
    "ORVS_ST_OUT_OF_RANGE",
    "ORVS_ST_OVERRUN",
    "ORVS_ST_BAD_INPUT",
)


@cache
def invalid_mask() -> int:
    try:
        from orvs import dsp

        return int(dsp.INVALID_MASK)
    except Exception:  # binding not built: fall back to the dialect's enum values
        from orvs import protocol

        mav = protocol.mavlink()
        return int(sum(getattr(mav, name) for name in _INVALID_BITS))
