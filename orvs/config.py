"""hardware/frontend.toml for Python: the one source of every board number.

``load_frontend()`` reads the board file (tomllib); ``number(doc, "adc.throughput_sps")``
fetches one value by dotted key with an error naming the file and key. The
firmware gets the same numbers through the generated orvs_board.h; Python code
that needs the core's view of them uses ``orvs.dsp.CoreConfig.default()``.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from orvs.errors import OrvsError

FRONTEND_TOML = Path(__file__).resolve().parent.parent / "hardware" / "frontend.toml"


def load_frontend(path: str | Path | None = None) -> dict[str, Any]:
    """The parsed board file (default: the repository's hardware/frontend.toml)."""
    p = Path(path) if path is not None else FRONTEND_TOML
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise OrvsError(f"{p}: cannot read the board file: {exc.strerror}") from exc
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise OrvsError(f"{p}: {exc}") from exc
    doc.setdefault("_source", str(p))
    return doc


def number(doc: dict[str, Any], key: str) -> float:
    """A finite number at a dotted key ("section.name"); OrvsError names file and key."""
    src = doc.get("_source", "frontend.toml")
    node: Any = doc
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise OrvsError(f"{src}: key {key} missing")
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, int | float) or not math.isfinite(node):
        raise OrvsError(f"{src}: key {key}: expected a finite number, got {node!r}")
    return float(node)
