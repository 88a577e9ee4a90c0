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
#: The whole-body angle columns issue #16 names for frames.csv (the tests' spec, written
#: independently of ergotasks.human.wholebody), then the REBA part scores.
WHOLEBODY_ANGLE_COLUMNS = [
    "trunk_flexion_deg",
    "trunk_side_bending_deg",
    "trunk_twist_deg",
    "neck_flexion_deg",
    "neck_side_bending_deg",
    "knee_flexion_deg",
]
WHOLEBODY_SCORE_COLUMNS = ["reba_trunk", "reba_neck", "reba_legs", "reba_table_a", "reba_score"]


def _body_geometry():
    from ergotasks.human.trunk import BodyGeometry

    # close to the shared recording's skeleton, with an asymmetric twist so that no
    # coordinate is special
    return BodyGeometry(
        lumbar=np.array([0.01, 0.0, 0.236]),
        left_hip=np.array([0.0, 0.085, -0.01]),
        right_hip=np.array([0.005, -0.084, -0.01]),
        left_shoulder=np.array([-0.024, 0.183, 0.2435]),
        right_shoulder=np.array([-0.02, -0.18, 0.25]),
        neck=np.array([0.0, 0.003, 0.224]),
        head_length=0.18,
        thigh=0.4215,
        shank=0.4099,
        body_mass=74.0,
    )


#: The whole-body geometry of the trunk tests (test_trunk, test_posture_trunk, test_chain).
BODY_GEOMETRY = _body_geometry()


@pytest.fixture
def body_geometry():
    """:data:`BODY_GEOMETRY` (the whole-body tests' geometry)."""
    return BODY_GEOMETRY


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
