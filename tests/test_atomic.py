"""orvs.atomic: the new file appears whole or not at all, the old one survives a
failed write, the temporary name keeps the suffix (savefig, savez), mode 0644."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orvs import atomic


def test_write_text_bytes_json(tmp_path: Path) -> None:
    p = tmp_path / "sub" / "a.json"
    atomic.write_json(p, {"x": 1.5})
    assert json.loads(p.read_text()) == {"x": 1.5}
    assert p.stat().st_mode & 0o777 == 0o644
    atomic.write_bytes(p, b"\x00\x01", fsync=True)
    assert p.read_bytes() == b"\x00\x01"
    with pytest.raises(ValueError):
        atomic.write_json(p, {"x": float("nan")})
    assert p.read_bytes() == b"\x00\x01"  # the refused write left the old file
    atomic.write_json(p, {"x": float("nan")}, allow_nan=True)
    assert "NaN" in p.read_text()
    assert sorted(q.name for q in p.parent.iterdir()) == ["a.json"]  # no temporaries left


def test_a_failed_write_leaves_the_old_file(tmp_path: Path) -> None:
    p = tmp_path / "t.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError), atomic.replacing(p) as tmp:
        tmp.write_text("half")
        raise RuntimeError("cut")
    assert p.read_text() == "old" and sorted(x.name for x in tmp_path.iterdir()) == ["t.txt"]


def test_temporary_keeps_the_suffix(tmp_path: Path) -> None:
    p = tmp_path / "r.npz"
    with atomic.replacing(p) as tmp:
        assert tmp.suffix == ".npz" and tmp.parent == tmp_path
        np.savez(tmp, a=np.arange(3))  # numpy would append .npz to another name
    assert np.load(p)["a"].tolist() == [0, 1, 2]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.npz"]
