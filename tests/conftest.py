"""Shared fixtures: repository paths."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def logs_dir() -> Path:
    d = SHARED / "data" / "logs"
    if not d.is_dir():
        pytest.fail(f"real autopilot logs expected at {d}")
    return d
