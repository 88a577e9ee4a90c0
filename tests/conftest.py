"""Shared test fixtures: paths to ../shared data and a deterministic random generator."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
DEMO_CSV = SHARED / "data" / "cocarry_demo_subject1.csv"
DEMO_EXPECTED = SHARED / "data" / "cocarry_demo_subject1.expected.json"
FULLBODY_CSV = SHARED / "data" / "cocarry_demo_subject1_fullbody.csv"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


def require_shared(path: Path) -> Path:
    """``path`` under ../shared; a skip locally when it is missing, a failure under CI."""
    if not path.is_file():
        if os.environ.get("CI"):
            pytest.fail(f"CI run without the shared data: {path} is missing")
        pytest.skip(f"shared data not found at {path}")
    return path


@pytest.fixture
def demo_csv() -> Path:
    return require_shared(DEMO_CSV)
