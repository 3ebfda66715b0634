"""Atomic file writes: a reader never sees half a file, and a write cut short
(an error, Ctrl-C, a full disk) leaves the old file as it was.

Every write goes to a temporary file in the destination's folder (so the rename
stays on one file system) and is moved into place with ``os.replace``, which
POSIX makes atomic. The temporary name keeps the destination's suffix, so
writers that pick a format from the name (matplotlib's ``savefig``, numpy's
``savez``) write the right one. The file gets mode 0644 (``mkstemp`` would leave
it private).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def replacing(path: str | Path, *, fsync: bool = False) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; on a clean exit it replaces
    ``path`` (after flushing it to the disk when ``fsync``: a power cut then
    leaves the old file or the new one), on an exception it is removed and
    ``path`` is untouched."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(
        dir=dest.parent, prefix=f".{dest.stem}.", suffix=f".tmp{dest.suffix}"
    )
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: str | Path, data: bytes | str, *, fsync: bool = False) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` atomically."""
    b = data.encode("utf-8") if isinstance(data, str) else data
    with replacing(path, fsync=fsync) as tmp:
        tmp.write_bytes(b)


def write_text(path: str | Path, text: str) -> None:
    """Write UTF-8 text to ``path`` atomically."""
    write_bytes(path, text)


def write_json(
    path: str | Path,
    obj: Any,
    *,
    default: Callable[[Any], Any] | None = None,
    indent: int = 1,
    allow_nan: bool = False,
) -> None:
    """Write ``obj`` as JSON to ``path`` atomically (NaN/Inf refused unless
    ``allow_nan``: they are not JSON)."""
    write_text(path, json.dumps(obj, indent=indent, allow_nan=allow_nan, default=default))
