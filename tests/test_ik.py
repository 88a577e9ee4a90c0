"""IK from markers: round trip, shared recording, invariance to facing and origin, bad frames."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ergotasks.exceptions import InputError, RecordingError
from ergotasks.human import JOINT_LIMITS, HumanModel, TorsoFrame
from ergotasks.human import ik as ik_module
from ergotasks.human.ik import (
    MAX_IK_RESIDUAL,
    closed_form_candidates,
    model_from_markers,
    solve_arm,
    solve_frame_ik,
    solve_ik,
    vertical_warning,
)
from ergotasks.human.torso import UP_AXES, up_vector
from ergotasks.io.recording import MARKER_NAMES, Recording, read_csv
from tests.conftest import DEMO_EXPECTED


def recording_from_q(
    model: HumanModel, q_l: np.ndarray, q_r: np.ndarray, torso: TorsoFrame
) -> Recording:
    markers = {}
    for side, q in (("left", q_l), ("right", q_r)):
        geom = model.arm(side)
        pts = geom.fk(q)
        n = q.shape[0]
        markers[f"{side}_shoulder"] = torso.to_world(np.broadcast_to(geom.shoulder, (n, 3)))
        markers[f"{side}_elbow"] = torso.to_world(pts.elbow)
        markers[f"{side}_wrist"] = torso.to_world(pts.wrist)
    return Recording(np.arange(q_l.shape[0]) / 120.0, markers, "synthetic")


def random_torso(rng: np.random.Generator, n: int) -> TorsoFrame:
    yaw = rng.uniform(-np.pi, np.pi, n)
    rot = Rotation.from_euler("z", yaw[:, None]).as_matrix()
    return TorsoFrame(rng.uniform(-3, 3, (n, 3)), rot)


def test_round_trip_random_configurations(rng: np.random.Generator) -> None:
    model = HumanModel.from_height(1.74)
    n = 2000
    q_l = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], (n, 4))
    q_r = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], (n, 4))
    rec = recording_from_q(model, q_l, q_r, random_torso(rng, n))
    res = solve_ik(rec, model=model)
    assert res.valid.all()
    assert np.max(res.residual) < 1e-9
    assert np.max(res.length_error) < 1e-9
    for q_true, q_ik in ((q_l, res.q_left), (q_r, res.q_right)):
        # Away from the model's degenerate directions the angles are unique inside the limits.
        regular = (np.abs(np.cos(q_true[:, 1])) > 1e-3) & (np.abs(np.cos(q_true[:, 3])) > 1e-3)
        np.testing.assert_allclose(q_ik[regular], q_true[regular], atol=1e-9)
        assert np.all(q_ik >= JOINT_LIMITS[:, 0] - 1e-12)
        assert np.all(q_ik <= JOINT_LIMITS[:, 1] + 1e-12)


def test_degenerate_directions_are_still_exact() -> None:
    model = HumanModel.from_height(1.74)
    q = np.array([[0.3, np.pi / 2, 0.2, 0.1], [0.3, 0.4, 0.2, -np.pi / 2]])
    rec = recording_from_q(model, q, q, TorsoFrame.identity())
    res = solve_ik(rec, model=model)
    assert res.valid.all()
    assert np.max(res.residual) < 1e-9


def test_two_closed_form_branches_reach_the_same_points(rng: np.random.Generator) -> None:
    model = HumanModel.from_height(1.74)
    q = rng.uniform(-1.0, 1.0, (100, 4))
    pts = model.left.fk(q)
    e, w = model.left.to_arm_frame(pts.elbow), model.left.to_arm_frame(pts.wrist)
    for cand in closed_form_candidates(e, w):
        back = model.left.fk(cand)
        np.testing.assert_allclose(back.wrist, pts.wrist, atol=1e-12)


def test_out_of_limit_posture_is_clamped_and_reported() -> None:
    model = HumanModel.from_height(1.74)
    q = np.array([[0.2, 0.3, 2.2, -0.5]])  # internal rotation q3 beyond its limit pi/2
    rec = recording_from_q(model, q, np.zeros((1, 4)), TorsoFrame.identity())
    res = solve_ik(rec, model=model, max_residual=None)
    assert res.valid.all() and not res.unreachable.any()
    assert res.refined[0, 0] and not res.refined[0, 1]
    assert res.active_limits[0, 0, 2]
    assert res.q_left[0, 2] == pytest.approx(JOINT_LIMITS[2, 1])
    assert res.residual_left[0] > 1e-3  # the markers cannot be reached within the limits
    assert "l_q3" in res.active_limit_labels()[0]


def test_shared_recording_matches_reference_values(demo_csv) -> None:
    rec = read_csv(demo_csv)
    res = solve_ik(rec)
    assert res.valid.all()
    assert np.max(res.residual) < 1e-6
    ref = json.loads(DEMO_EXPECTED.read_text())
    for frame in ref["frames"]:
        k = frame["frame"]
        np.testing.assert_allclose(res.q_left[k], frame["q_l"], atol=2e-6)
        np.testing.assert_allclose(res.q_right[k], frame["q_r"], atol=2e-6)


def test_rotated_and_shifted_recording_gives_same_angles(demo_csv) -> None:
    rec = read_csv(demo_csv)
    base = solve_ik(rec)
    rot = Rotation.from_euler("z", 2.1).as_matrix()
    moved = solve_ik(rec.transformed(rot, np.array([-4.0, 7.5, -1.2])))
    np.testing.assert_allclose(moved.q_left, base.q_left, atol=1e-9)
    np.testing.assert_allclose(moved.q_right, base.q_right, atol=1e-9)
    np.testing.assert_allclose(moved.residual, base.residual, atol=1e-9)


def test_bad_frames_are_flagged_with_reasons() -> None:
    model = HumanModel.from_height(1.74)
    q = np.tile([0.3, 0.4, 0.1, -0.8], (5, 1))
    rec = recording_from_q(model, q, q, TorsoFrame.identity())
    markers = {k: v.copy() for k, v in rec.markers.items()}
    markers["left_elbow"][1] = np.nan
    markers["right_wrist"][2] = markers["right_elbow"][2]  # zero-length forearm
    markers["left_wrist"][3] += np.array([0.0, 0.0, -0.2])  # forearm far too long
    markers["right_shoulder"][4] = markers["left_shoulder"][4]  # coincident shoulders
    res = solve_ik(Recording(rec.time, markers, "bad"), model=model)
    assert res.valid.tolist() == [True, False, False, False, False]
    assert "left_elbow" in res.reasons[1]
    assert "right forearm has zero length" in res.reasons[2]
    assert "left forearm" in res.reasons[3] and "differs" in res.reasons[3]
    assert "shoulders coincide" in res.reasons[4]
    assert np.all(np.isnan(res.q_left[1:])) and np.all(np.isnan(res.residual[1:]))
    assert np.isfinite(res.q_left[0]).all()


def test_model_from_markers_needs_a_usable_frame() -> None:
    nan = np.full((2, 3), np.nan)
    rec = Recording(
        np.arange(2.0),
        {
            m: nan
            for m in (
                "left_shoulder",
                "left_elbow",
                "left_wrist",
                "right_shoulder",
                "right_elbow",
                "right_wrist",
            )
        },
        "all-nan.csv",
    )
    with pytest.raises(RecordingError, match="all-nan.csv: no usable frame"):
        model_from_markers(rec)


def test_model_from_markers_measures_lengths(demo_csv) -> None:
    model = model_from_markers(read_csv(demo_csv))
    # Fixed skeleton of the recording (shared/data/README.md).
    for geom in model.arms:
        assert geom.upper_arm == pytest.approx(0.2748, abs=1e-4)
        assert geom.forearm == pytest.approx(0.2589, abs=1e-4)


def test_unreachable_frame_is_flagged_with_its_residual_and_limits() -> None:
    model = HumanModel.from_height(1.74)
    q = np.array([[0.2, 0.3, 2.2, -0.5], [0.2, 0.3, 0.4, -0.5]])  # frame 0: q3 beyond pi/2
    rec = recording_from_q(model, q, np.zeros((2, 4)), TorsoFrame.identity())
    res = solve_ik(rec, model=model)
    assert res.valid.tolist() == [False, True]
    assert res.unreachable.tolist() == [True, False]
    assert res.reasons[0].startswith(f"IK residual above {MAX_IK_RESIDUAL:g} m")
    assert res.residual[0] > MAX_IK_RESIDUAL and res.residual[1] < 1e-9
    assert np.all(np.isnan(res.q_left[0])) and np.isfinite(res.q_left[1]).all()
    assert res.active_limits[0, 0, 2]  # kept: it explains the residual
    loose = solve_ik(rec, model=model, max_residual=1.0)
    assert loose.valid.all()


@pytest.mark.parametrize("bad", [0.0, -0.01, np.nan, np.inf])
def test_max_residual_must_be_positive(bad: float) -> None:
    model = HumanModel.from_height(1.74)
    rec = recording_from_q(model, np.zeros((1, 4)), np.zeros((1, 4)), TorsoFrame.identity())
    with pytest.raises(InputError, match="max_residual"):
        solve_ik(rec, model=model, max_residual=bad)


#: A rotation taking the world z axis onto each named axis.
TO_AXIS = {
    "x": Rotation.from_euler("y", 90, degrees=True),
    "y": Rotation.from_euler("x", -90, degrees=True),
    "z": Rotation.identity(),
    "-x": Rotation.from_euler("y", -90, degrees=True),
    "-y": Rotation.from_euler("x", 90, degrees=True),
    "-z": Rotation.from_euler("x", 180, degrees=True),
}


@pytest.mark.parametrize("axis", UP_AXES)
def test_up_vector_names_the_axis(axis: str) -> None:
    np.testing.assert_allclose(TO_AXIS[axis].apply([0.0, 0.0, 1.0]), up_vector(axis), atol=1e-15)


@pytest.mark.parametrize("bad", ["w", "", "xy", "--z", "1,0,0"])
def test_up_vector_refuses_other_names(bad: str) -> None:
    with pytest.raises(InputError, match="vertical axis must be one of x, y, z, -x, -y, -z"):
        up_vector(bad)


@pytest.mark.parametrize("axis", [a for a in UP_AXES if a != "z"])
def test_recording_with_another_vertical(demo_csv, axis: str) -> None:
    full = read_csv(demo_csv)
    rec = Recording(full.time[::5], {k: v[::5] for k, v in full.markers.items()}, full.source)
    base = solve_ik(rec)
    turned = rec.transformed(TO_AXIS[axis].as_matrix(), np.array([0.3, -1.0, 2.0]))
    # Read with its own vertical, the same angles; read as z-up, refused, not silently wrong.
    right = solve_ik(turned, up=up_vector(axis))
    assert right.valid.all()
    np.testing.assert_allclose(right.q_left, base.q_left, atol=1e-9)
    np.testing.assert_allclose(right.q_right, base.q_right, atol=1e-9)
    assert vertical_warning(turned, up_vector(axis)) is None
    # Read as z-up: most frames unreachable, or (where the wrong frame still allows the
    # postures: arms "forward" instead of down) a warning that the elbows are not below the
    # shoulders. Never silently accepted.
    wrong = solve_ik(turned)
    assert np.all(wrong.residual[wrong.valid] <= MAX_IK_RESIDUAL)
    warning = vertical_warning(turned)
    assert wrong.unreachable.sum() > rec.n_frames // 2 or warning is not None
    if warning is not None:
        assert f"the vertical may be {axis}?" in warning
    assert vertical_warning(rec) is None


@pytest.mark.parametrize(("scale", "unit"), [(1000.0, "millimetres"), (100.0, "centimetres")])
def test_lengths_in_other_units_are_named(demo_csv, scale: float, unit: str) -> None:
    rec = read_csv(demo_csv)
    scaled = Recording(rec.time, {k: scale * v for k, v in rec.markers.items()}, "big.csv")
    with pytest.raises(RecordingError, match=rf"big.csv: the left upper arm is .* {unit}"):
        model_from_markers(scaled)


def test_too_short_segments_name_the_recording() -> None:
    model = HumanModel.from_height(1.74)
    rec = recording_from_q(model, np.zeros((1, 4)), np.zeros((1, 4)), TorsoFrame.identity())
    tiny = Recording(rec.time, {k: 0.01 * v for k, v in rec.markers.items()}, "tiny.csv")
    with pytest.raises(RecordingError, match=r"tiny.csv: left upper_arm length must be in"):
        model_from_markers(tiny)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_refinement_ends_first_order_stationary_inside_the_limits(seed: int) -> None:
    # Markers of postures up to 0.4 rad beyond the limits: the refined angles stay inside the
    # limits and satisfy the bounded least-squares optimality conditions (free joints: zero
    # gradient; joints at a bound: gradient pushing outward).
    from ergotasks.human import arm

    rng = np.random.default_rng(seed)
    geom = HumanModel.from_height(1.74).left
    lo, hi = JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]
    q_true = rng.uniform(lo - 0.4, hi + 0.4, (200, 4))
    pts = geom.fk(q_true)
    q, _, refined = solve_arm(geom, pts.elbow, pts.wrist)
    assert refined.sum() > 50
    assert np.all(q >= lo) and np.all(q <= hi)
    e, w = geom.to_arm_frame(pts.elbow), geom.to_arm_frame(pts.wrist)
    fk = arm.arm_fk(q, geom.upper_arm, geom.forearm)
    r = np.concatenate([fk.elbow - e, fk.wrist - w], axis=-1)
    jac = np.concatenate(
        [
            arm.elbow_jacobian(q, geom.upper_arm, geom.forearm),
            arm.wrist_jacobian(q, geom.upper_arm, geom.forearm),
        ],
        axis=-2,
    )
    grad = np.einsum("mki,mk->mi", jac, r)[refined]
    q = q[refined]
    at_lo, at_hi = q <= lo + 1e-12, q >= hi - 1e-12
    free = ~(at_lo | at_hi)
    assert np.max(np.abs(grad[free])) < 1e-6
    assert np.all(grad[at_lo] > -1e-6) and np.all(grad[at_hi] < 1e-6)


@pytest.mark.parametrize("seed", [4, 5])
def test_both_arms_in_one_pass_equal_each_arm_alone(seed: int) -> None:
    # solve_arms stacks the arms into one vectorised pass (what solve_ik uses); every angle,
    # residual and refinement flag equals solve_arm of each arm alone, including frames the
    # limits force into the refinement.
    from ergotasks.human.ik import solve_arms

    rng = np.random.default_rng(seed)
    model = HumanModel.from_height(1.74)
    lo, hi = JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]
    geoms, elbows, wrists = [], [], []
    for n, side in ((40, "left"), (25, "right")):
        geom = model.arm(side)
        pts = geom.fk(rng.uniform(lo - 0.3, hi + 0.3, (n, 4)))
        geoms.append(geom), elbows.append(pts.elbow), wrists.append(pts.wrist)
    together = solve_arms(geoms, elbows, wrists)
    assert sum(int(r.sum()) for _, _, r in together) > 10
    for geom, e, w, (q, res, ref) in zip(geoms, elbows, wrists, together, strict=True):
        q1, res1, ref1 = solve_arm(geom, e, w)
        assert np.array_equal(q, q1) and np.array_equal(res, res1) and np.array_equal(ref, ref1)


def _frame_markers(rec: Recording, k: int) -> dict[str, np.ndarray]:
    return {m: rec.markers[m][k] for m in MARKER_NAMES}


def _assert_frame_equals_row(frame, ref, k: int) -> None:
    assert frame.valid == bool(ref.valid[k]) and frame.reason == ref.reasons[k]
    q_ref = np.concatenate([ref.q_left[k], ref.q_right[k]])
    np.testing.assert_allclose(frame.q, q_ref, rtol=0, atol=1e-12)
    if frame.valid:
        np.testing.assert_allclose(frame.torso.rotation, ref.torso.rotation[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(frame.torso.origin, ref.torso.origin[k], rtol=0, atol=1e-12)


def _count_solve_ik(monkeypatch) -> list[int]:
    calls = [0]
    inner = ik_module.solve_ik

    def counting(*args, **kwargs):
        calls[0] += 1
        return inner(*args, **kwargs)

    monkeypatch.setattr(ik_module, "solve_ik", counting)
    return calls


def test_frame_ik_equals_solve_ik_on_the_shared_recording(demo_csv, monkeypatch) -> None:
    rec = read_csv(demo_csv)
    model = model_from_markers(rec)
    ref = solve_ik(rec, model)
    calls = _count_solve_ik(monkeypatch)
    for k in range(rec.n_frames):
        _assert_frame_equals_row(solve_frame_ik(_frame_markers(rec, k), model), ref, k)
    assert calls[0] == 0  # every frame of the recording took the closed form


def test_frame_ik_equals_solve_ik_on_random_special_and_bad_frames(rng, monkeypatch) -> None:
    model = HumanModel.from_height(1.74)
    n = 300
    q_l = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], (n, 4))
    q_r = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], (n, 4))
    special = {
        n: [0.3, np.pi / 2, 0.2, 0.1],  # upper arm straight forward (q1 free)
        n + 1: [0.3, 0.4, 0.2, -np.pi / 2],  # straight elbow (q3 free)
        n + 2: [0.2, 0.3, 2.2, -0.5],  # q3 beyond its limit: the bounded refinement
        n + 3: [JOINT_LIMITS[0, 0], 0.3, 0.1, -0.5],  # exactly on a limit
    }
    q_l = np.vstack([q_l, list(special.values()), np.tile([0.3, 0.4, 0.1, -0.8], (4, 1))])
    q_r = np.vstack([q_r, np.tile([0.1, 0.2, 0.0, -0.6], (8, 1))])
    rec = recording_from_q(model, q_l, q_r, random_torso(rng, q_l.shape[0]))
    markers = {k: v.copy() for k, v in rec.markers.items()}
    markers["left_elbow"][-4] = np.nan
    markers["right_wrist"][-3] = markers["right_elbow"][-3]  # zero-length forearm
    markers["left_wrist"][-2] += np.array([0.0, 0.0, -0.2])  # forearm far too long
    markers["right_shoulder"][-1] = markers["left_shoulder"][-1]  # coincident shoulders
    rec = Recording(rec.time, markers, "frames")
    ref = solve_ik(rec, model)
    assert ref.refined[n + 2, 0] and ref.unreachable[n + 2] and not ref.valid[-4:].any()
    calls = _count_solve_ik(monkeypatch)
    for k in range(rec.n_frames):
        before = calls[0]
        _assert_frame_equals_row(solve_frame_ik(_frame_markers(rec, k), model), ref, k)
        if k >= n:  # special and bad frames: solve_ik itself
            assert calls[0] == before + 1
    assert calls[0] < n // 10 + 8  # most random frames take the closed form
