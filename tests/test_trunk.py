"""Whole-body kinematic model (ergotasks.human.trunk): FK, Jacobians, fit to the recording."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ergotasks.exceptions import InputError, RecordingError
from ergotasks.human import trunk as tr
from ergotasks.human import wholebody as wb
from ergotasks.io.recording import read_csv
from ergotasks.io.synthetic import synthetic_cocarry
from tests.conftest import BODY_GEOMETRY, FULLBODY_CSV, require_shared

GEOMETRY = BODY_GEOMETRY


def random_q(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(tr.JOINT_LIMITS[:, 0], tr.JOINT_LIMITS[:, 1], size=(n, tr.NQ))


def _col(name: str) -> int:
    return tr.JOINT_NAMES.index(name)


# ------------------------------------------------------------------------- forward kinematics


def test_zero_configuration_places_the_points_at_their_offsets() -> None:
    pts = tr.forward_kinematics(GEOMETRY, np.zeros(tr.NQ))
    g = GEOMETRY
    np.testing.assert_allclose(pts["pelvis"], 0.0)
    np.testing.assert_allclose(pts["spine"], g.lumbar)
    np.testing.assert_allclose(pts["neck"], g.lumbar + g.neck)
    np.testing.assert_allclose(pts["head_top"], g.lumbar + g.neck + [0, 0, g.head_length])
    np.testing.assert_allclose(pts["left_shoulder"], g.lumbar + g.left_shoulder, atol=1e-15)
    np.testing.assert_allclose(pts["right_shoulder"], g.lumbar + g.right_shoulder, atol=1e-15)
    np.testing.assert_allclose(pts["left_ankle"], g.left_hip - [0, 0, g.thigh + g.shank])


@pytest.mark.parametrize("angle_deg", [-20.0, 15.0, 30.0, 70.0])
def test_each_trunk_joint_rotates_about_its_axis(angle_deg: float) -> None:
    """Pure flexion tilts the lumbar-to-neck axis forward by the angle, pure lateral bending
    to the left, pure axial rotation turns the shoulder line to the left (closed form)."""
    g = dataclasses.replace(GEOMETRY, neck=np.array([0.0, 0.0, 0.224]))
    a = math.radians(angle_deg)
    for joint, expected in (
        ("trunk_flexion", [math.sin(a), 0.0, math.cos(a)]),
        ("trunk_lateral_bending", [0.0, math.sin(a), math.cos(a)]),
    ):
        q = np.zeros(tr.NQ)
        q[_col(joint)] = a
        pts = tr.forward_kinematics(g, q)
        np.testing.assert_allclose(
            pts["neck"] - pts["spine"], 0.224 * np.array(expected), atol=1e-15
        )
    q = np.zeros(tr.NQ)
    q[_col("trunk_axial_rotation")] = a
    pts = tr.forward_kinematics(g, q)
    line = pts["left_shoulder"] - pts["right_shoulder"]
    line0 = g.left_shoulder - g.right_shoulder
    turn = math.atan2(line[1], line[0]) - math.atan2(line0[1], line0[0])
    assert math.remainder(turn - a, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert line[2] == pytest.approx(line0[2], abs=1e-15)


@pytest.mark.parametrize("knee_deg", [0.0, 45.0, 90.0, 133.0])
@pytest.mark.parametrize("side", tr.SIDES)
def test_knee_joint_angle_is_the_knee_flexion_metric(knee_deg: float, side: str) -> None:
    q = random_q(1, seed=3)[0]
    q[_col(f"{side}_knee_flexion")] = math.radians(knee_deg)
    pts = tr.forward_kinematics(GEOMETRY, q)
    metric = wb.knee_flexion(pts[f"{side}_hip"], pts[f"{side}_knee"], pts[f"{side}_ankle"])
    assert float(metric) == pytest.approx(knee_deg, abs=1e-9)


@pytest.mark.parametrize("side", tr.SIDES)
def test_positive_hip_angles_move_the_knee_forward_and_outward(side: str) -> None:
    sign = 1.0 if side == "left" else -1.0
    base = tr.forward_kinematics(GEOMETRY, np.zeros(tr.NQ))[f"{side}_knee"]
    q = np.zeros(tr.NQ)
    q[_col(f"{side}_hip_flexion")] = 0.3
    assert tr.forward_kinematics(GEOMETRY, q)[f"{side}_knee"][0] > base[0] + 0.1
    q = np.zeros(tr.NQ)
    q[_col(f"{side}_hip_abduction")] = 0.3
    assert sign * (tr.forward_kinematics(GEOMETRY, q)[f"{side}_knee"][1] - base[1]) > 0.1


def test_vectorised_over_leading_axes() -> None:
    q = random_q(6, seed=1).reshape(2, 3, tr.NQ)
    pts = tr.forward_kinematics(GEOMETRY, q)
    jac = tr.point_jacobians(GEOMETRY, q)
    one = tr.forward_kinematics(GEOMETRY, q[1, 2])
    assert pts["neck"].shape == (2, 3, 3) and jac["neck"].shape == (2, 3, 3, tr.NQ)
    np.testing.assert_allclose(pts["head_top"][1, 2], one["head_top"], atol=1e-15)


@pytest.mark.parametrize("point", tr.POINT_NAMES)
def test_point_jacobians_match_finite_differences(point: str) -> None:
    q = random_q(40, seed=11)
    jac = tr.point_jacobians(GEOMETRY, q)[point]
    h = 1e-6
    fd = np.stack(
        [
            (
                tr.forward_kinematics(GEOMETRY, q + h * e)[point]
                - tr.forward_kinematics(GEOMETRY, q - h * e)[point]
            )
            / (2 * h)
            for e in np.eye(tr.NQ)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(jac, fd, atol=1e-8)


def test_jacobian_columns_vanish_for_joints_not_above_the_point() -> None:
    jac = tr.point_jacobians(GEOMETRY, random_q(5, seed=2))
    legs = [i for i, n in enumerate(tr.JOINT_NAMES) if "hip" in n or "knee" in n]
    neck = [_col("neck_flexion"), _col("neck_lateral_bending")]
    assert not np.any(jac["left_shoulder"][..., legs + neck])
    assert not np.any(jac["left_ankle"][..., [i for i in legs if "right" in tr.JOINT_NAMES[i]]])
    assert not np.any(jac["pelvis"])


def test_bad_inputs() -> None:
    with pytest.raises(InputError, match=r"shape \(\.\.\., 15\)"):
        tr.forward_kinematics(GEOMETRY, np.zeros(4))
    with pytest.raises(InputError, match="thigh"):
        dataclasses.replace(GEOMETRY, thigh=-1.0)
    with pytest.raises(InputError, match="unknown body point"):
        GEOMETRY.point_offset("elbow")


def test_joint_limits_table() -> None:
    """AAOS ranges (module docstring) and the pelvis bounds, in JOINT_NAMES order."""
    deg = dict(zip(tr.JOINT_NAMES, np.degrees(tr.JOINT_LIMITS).round(9).tolist(), strict=True))
    assert deg["trunk_flexion"] == [-25.0, 80.0]
    assert deg["trunk_lateral_bending"] == [-35.0, 35.0]
    assert deg["trunk_axial_rotation"] == [-45.0, 45.0]
    assert deg["neck_flexion"] == [-45.0, 45.0]
    assert deg["left_knee_flexion"] == deg["right_knee_flexion"] == [0.0, 135.0]
    assert deg["left_hip_flexion"] == [-30.0, 120.0]
    assert tr.JOINT_NAMES[:2] == ("pelvis_obliquity", "pelvis_tilt")
    assert tr.TRUNK_JOINTS == tr.JOINT_NAMES[10:13]


# ------------------------------------------------------------------------- fit to the recording


@pytest.fixture(scope="module")
def fit() -> tuple:
    rec = read_csv(require_shared(FULLBODY_CSV))
    return rec, tr.fit_recording(rec)


def test_fit_places_every_joint_of_the_recording(fit: tuple) -> None:
    """The skeleton is rigid with fixed lengths: the fit reproduces all 15 joint centres to
    the file's rounding (1e-6 m per coordinate; measured max 2.6e-6 m)."""
    rec, res = fit
    assert res.residual.max() < 1e-5
    world = res.points_world()
    for name in tr.POINT_NAMES:
        recorded = rec.markers[name] if name in rec.markers else rec.extra[name]
        np.testing.assert_allclose(world[name], recorded, atol=1e-5, err_msg=name)


def test_fit_geometry_is_the_skeleton_of_the_readme(fit: tuple) -> None:
    g = fit[1].geometry
    assert np.linalg.norm(g.lumbar) == pytest.approx(0.236, abs=1e-3)
    assert np.linalg.norm(g.neck) == pytest.approx(0.224, abs=1e-3)
    assert g.head_length == pytest.approx(0.18, abs=1e-3)
    assert g.thigh == pytest.approx(0.422, abs=1e-3)
    assert g.shank == pytest.approx(0.410, abs=1e-3)


def test_fit_angles_are_inside_the_limits_and_match_the_metrics(fit: tuple) -> None:
    rec, res = fit
    assert np.all(res.q >= tr.JOINT_LIMITS[:, 0]) and np.all(res.q <= tr.JOINT_LIMITS[:, 1])
    angles = wb.body_angles(wb.recording_points(rec))
    for side, metric in (("left", angles.knee_flexion_left), ("right", angles.knee_flexion_right)):
        np.testing.assert_allclose(
            np.degrees(res.q[:, _col(f"{side}_knee_flexion")]), metric, atol=1e-3
        )
    # frame 960: the body's own angles give the recorded trunk flexion through the FK
    pts = {k: v[960] for k, v in res.points_world().items()}
    assert float(wb.body_angles(pts).trunk_flexion) == pytest.approx(36.127, abs=1e-3)


def test_fit_rejects_recordings_without_the_body() -> None:
    rec, _, _ = synthetic_cocarry(duration=0.1)
    with pytest.raises(RecordingError, match="body fit needs joints pelvis"):
        tr.fit_recording(rec)


# ------------------------------------------------------------------------- continuous trunk score


@pytest.mark.parametrize("seed", range(3))
def test_trunk_score_gradient_matches_finite_differences(seed: int) -> None:
    from ergotasks.metrics.trunk_score import TRUNK_KNOTS_DEG

    q = random_q(80, seed=30 + seed)
    flex = wb.body_angles(tr.forward_kinematics(GEOMETRY, q)).trunk_flexion
    q = q[np.min(np.abs(flex[:, None] - np.array(TRUNK_KNOTS_DEG)), axis=1) > 1e-3]  # off kinks
    score = tr.trunk_score(GEOMETRY, q)
    h = 1e-7
    fd = np.stack(
        [
            (tr.trunk_score(GEOMETRY, q + h * e).value - tr.trunk_score(GEOMETRY, q - h * e).value)
            / (2 * h)
            for e in np.eye(tr.NQ)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(score.gradient, fd, atol=1e-6)


def test_trunk_score_on_the_recording_is_below_the_discrete_score(fit: tuple) -> None:
    """Frame 960 (trunk flexed 36 deg, side-bent 11 deg): discrete trunk score 4; the
    continuous one is below it and above 3 (the flexion band 20-60 deg gives b in (2, 3])."""
    rec, res = fit
    score = tr.trunk_score(res.geometry, res.q)
    discrete = wb.group_a_scores(wb.body_angles(wb.recording_points(rec))).trunk
    assert np.all(score.value <= discrete + 1e-9)
    assert 2.0 < score.value[960] < 4.0
    moved = res.q[960].copy()
    moved[_col("trunk_flexion")] -= 0.1  # straightening the back lowers the score
    assert tr.trunk_score(res.geometry, moved).value < score.value[960]
    assert score.gradient[960, _col("trunk_flexion")] > 0


def test_torso_world_places_the_arm_model_shoulders(fit: tuple) -> None:
    rec, res = fit
    torso = res.torso_world()
    arms = res.geometry.human_model(0.2748, 0.2589)
    for side in tr.SIDES:
        world = torso.to_world(np.broadcast_to(arms.arm(side).shoulder, (rec.n_frames, 3)))
        np.testing.assert_allclose(world, rec.marker(side, "shoulder"), atol=1e-5)
    q = res.q.copy()
    q[:, _col("trunk_flexion")] = 0.0  # another trunk: the torso follows it
    moved = res.torso_world(q)
    np.testing.assert_allclose(
        moved.to_world(np.broadcast_to(arms.left.shoulder, (rec.n_frames, 3))),
        res.points_world(q)["left_shoulder"],
        atol=1e-12,
    )
