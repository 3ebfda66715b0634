"""ORVS shared library: the pieces every tool uses.

Owns: frames and angle conventions (`geometry`), the generated MAVLink dialect
(`protocol`), the binding of the firmware's C core (`dsp`), the calibration table
file format (`caltable`), configuration loading (`config`) and the `orvs` CLI
dispatcher (`cli`). Imports nothing from the tool packages (link_budget, orvs_cal,
orvs_validate, orvs_sim); the CLI names them only as strings and imports the one
that is asked for.
"""

__version__ = "0.1.0"
