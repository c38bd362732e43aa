"""Shared fixtures. Tests run from the repository root (pytest's rootdir)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"


@pytest.fixture
def root() -> Path:
    return ROOT


@pytest.fixture
def configs_dir() -> Path:
    return CONFIGS
