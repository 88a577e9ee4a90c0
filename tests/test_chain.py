"""ergotasks.tasks.chain: the arm reading of a chain and the tasks on it.

On the generated URDF the chain tasks must be the existing tasks (same error, cost and
Jacobian, to 1e-9, v = q there); on the whole-body URDF and on a user's URDF
(tests/chain_models.py) every Jacobian is checked by central finite differences, and the
reading must reproduce the chain's posture (the model's elbows and wrists are the frames).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import ergotasks as et
from ergotasks.exceptions import InputError
from ergotasks.human import trunk as tr
from ergotasks.human.description import load_mujoco, load_pinocchio
from ergotasks.tasks.chain import (
    ArmFrames,
    ChainConstraint,
    ChainFrames,
    ChainTask,
    HumanChain,
    chain_tasks,
)
from tests.chain_models import (
    CHEST_AXES,
    LENGTHS,
    SHOULDERS,
    user_configurations,
    user_frames,
    user_urdf,
)
from tests.conftest import BODY_GEOMETRY

MODEL = et.HumanModel.from_height(1.74)
# In-limit postures away from the reading's singularities (cos q2, cos q4 >= 0.3).
POSTURES = [
    np.array([0.4, 0.5, 0.2, -0.3, 0.5, 0.6, -0.1, -0.2]),
    np.array([0.05, -0.3, -0.5, 0.6, 1.2, 0.9, 0.8, -1.1]),
    np.array([1.5, 1.1, 1.2, -0.9, 0.0, 0.0, 0.0, -np.pi / 6]),  # right arm on the kinks
]
BODY = BODY_GEOMETRY


def eq8_tasks() -> list[et.Task]:
    """Every ready-made task, in every variant that changes its formula."""
    out: list[et.Task] = []
    for variant in ("paper", "linear", "banded"):
        out += [
            et.ErgonomicsTask(1.3, variant, "epigraph"),
            et.ErgonomicsTask(0.7, variant, "smooth", 0.1),
        ]
    out += [
        et.ManipulabilityTask(0.05, 4.0, (0.1, -0.2, 1.0), "radius"),
        et.ManipulabilityTask(0.2, 3.0, (0.0, 0.0, 1.0), "axis"),
        et.PostureTask(0.5, np.array([0.3, 0.4, 0.1, -0.4, 0.2, 0.5, 0.0, -0.3])),
    ]
    return out


def smooth_tasks() -> list[et.Task]:
    """Tasks whose errors are smooth at the test postures (for finite differences)."""
    return [
        et.ErgonomicsTask(1.0, "banded", "smooth", 0.1),
        et.ManipulabilityTask(0.05, 4.0, (0.1, -0.2, 1.0), "radius"),
        et.PostureTask(0.5, np.zeros(8)),
    ]


@pytest.fixture(scope="module")
def generated() -> dict[str, HumanChain]:
    pmodel = load_pinocchio(MODEL).model
    return {
        r: HumanChain.from_pinocchio(pmodel, ChainFrames.generated(r == "joints"))
        for r in ("joints", "points")
    }


@pytest.fixture(scope="module")
def user_chain() -> HumanChain:
    return HumanChain.from_pinocchio(pin.buildModelFromXML(user_urdf()), user_frames())


@pytest.fixture(scope="module")
def body_chains() -> dict[str, HumanChain]:
    pmodel = load_pinocchio(BODY.human_model(0.3, 0.27), body=BODY).model
    return {
        r: HumanChain.from_pinocchio(pmodel, ChainFrames.generated(r == "joints"))
        for r in ("joints", "points")
    }


def body_configuration(q_arms: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([0.5 * rng.uniform(tr.JOINT_LIMITS[:, 0], tr.JOINT_LIMITS[:, 1]), q_arms])


def fd_jacobian(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of f at x along each coordinate (revolute joints: q = v)."""
    cols = []
    for i in range(x.size):
        d = np.zeros(x.size)
        d[i] = h
        cols.append((f(x + d) - f(x - d)) / (2 * h))
    return np.stack(cols, axis=-1)


# ----------------------------------------------------------------------- the generated URDF
@pytest.mark.parametrize("reading", ["joints", "points"])
@pytest.mark.parametrize("k", range(len(POSTURES)))
def test_reading_of_the_generated_urdf_is_its_joints(generated, reading: str, k: int) -> None:
    state = generated[reading].state(POSTURES[k])
    np.testing.assert_allclose(state.q, POSTURES[k], atol=1e-12)
    np.testing.assert_allclose(state.angles_jacobian, np.eye(8), atol=1e-9)
    ref = et.PostureState.at(MODEL, POSTURES[k])
    np.testing.assert_allclose(state.arms.wrists, ref.wrists, atol=1e-12)
    np.testing.assert_allclose(state.frame_wrists, ref.wrists, atol=1e-12)


def test_reading_model_is_the_generating_model(generated) -> None:
    chain = generated["points"]
    for side in ("left", "right"):
        mine, ref = chain.model.arm(side), MODEL.arm(side)
        np.testing.assert_allclose(mine.shoulder, ref.shoulder, atol=1e-12)
        assert mine.upper_arm == pytest.approx(ref.upper_arm, abs=1e-12)
        assert mine.forearm == pytest.approx(ref.forearm, abs=1e-12)


@pytest.mark.parametrize("reading", ["joints", "points"])
@pytest.mark.parametrize("k", range(len(POSTURES)))
@pytest.mark.parametrize("t", range(len(eq8_tasks())))
def test_chain_task_is_the_existing_task_on_the_generated_urdf(
    generated, reading: str, k: int, t: int
) -> None:
    task = eq8_tasks()[t]
    chain_task = ChainTask(task)
    state = generated[reading].state(POSTURES[k])
    ref = et.PostureState.at(MODEL, POSTURES[k])
    assert chain_task.cost(state) == pytest.approx(task.cost(ref), abs=1e-9)
    np.testing.assert_allclose(chain_task.compute_error(state), task.compute_error(ref), atol=1e-9)
    np.testing.assert_allclose(
        chain_task.compute_jacobian(state), task.compute_jacobian(ref), atol=1e-9
    )
    np.testing.assert_allclose(chain_task.gradient(state), task.gradient(ref), atol=1e-9)
    obj, ref_obj = chain_task.compute_qp_objective(state), task.compute_qp_objective(ref)
    np.testing.assert_allclose(obj.H, ref_obj.H, atol=1e-9)
    np.testing.assert_allclose(obj.c, ref_obj.c, atol=1e-9)


@pytest.mark.parametrize("k", range(len(POSTURES)))
def test_wrist_band_on_the_generated_urdf(generated, k: int) -> None:
    ref = et.PostureState.at(MODEL, POSTURES[k])
    band = et.WristBandConstraint(ref.wrist_distance + 0.004, 0.01)
    state = generated["points"].state(POSTURES[k])
    mine, theirs = ChainConstraint(band).compute_half_spaces(state), band.compute_half_spaces(ref)
    np.testing.assert_allclose(mine.A, theirs.A, atol=1e-9)
    np.testing.assert_allclose(mine.b, theirs.b, atol=1e-12)
    tight = et.WristBandConstraint(ref.wrist_distance + 0.004, 0.001)
    assert ChainConstraint(tight).violation(state) == pytest.approx(0.003, abs=1e-12)


def test_mujoco_chain_equals_the_pinocchio_chain(generated) -> None:
    mj = load_mujoco(MODEL)
    data = mujoco.MjData(mj)
    for reading in ("joints", "points"):
        chain = HumanChain.from_mujoco(mj, ChainFrames.generated(reading == "joints"))
        for q in POSTURES:
            data.qpos[:] = q
            mujoco.mj_kinematics(mj, data)
            mujoco.mj_comPos(mj, data)
            mine, ref = chain.state(data), generated[reading].state(q)
            np.testing.assert_allclose(mine.q, ref.q, atol=1e-12)
            np.testing.assert_allclose(mine.angles_jacobian, ref.angles_jacobian, atol=1e-9)
            np.testing.assert_allclose(mine.frame_wrists, ref.frame_wrists, atol=1e-12)


# ----------------------------------------------------------------------- the whole body
@pytest.mark.parametrize("reading", ["joints", "points"])
@pytest.mark.parametrize("k", range(2))
def test_whole_body_reading_is_relative_to_the_thorax(body_chains, reading: str, k: int) -> None:
    x = body_configuration(POSTURES[k], seed=k)
    state = body_chains[reading].state(x)
    np.testing.assert_allclose(state.q, POSTURES[k], atol=1e-12)
    np.testing.assert_allclose(state.angles_jacobian[:, : tr.NQ], 0.0, atol=1e-9)
    np.testing.assert_allclose(state.angles_jacobian[:, tr.NQ :], np.eye(8), atol=1e-9)
    np.testing.assert_allclose(state.frame_wrists, state.arms.wrists, atol=1e-12)


@pytest.mark.parametrize("k", range(2))
@pytest.mark.parametrize("t", range(len(smooth_tasks())))
def test_whole_body_task_jacobians_by_finite_differences(body_chains, k: int, t: int) -> None:
    chain = body_chains["points"]
    task = ChainTask(smooth_tasks()[t])
    x = body_configuration(POSTURES[k], seed=10 + k)
    numeric = fd_jacobian(lambda y: task.compute_error(chain.state(y)), x)
    np.testing.assert_allclose(task.compute_jacobian(chain.state(x)), numeric, atol=1e-7)


# ----------------------------------------------------------------------- a user's URDF
USER_Q = user_configurations(4, seed=3)


def test_user_chain_model_has_the_urdf_geometry(user_chain) -> None:
    for side in ("left", "right"):
        a = user_chain.model.arm(side)
        assert (a.upper_arm, a.forearm) == pytest.approx(LENGTHS[side], abs=1e-12)
        np.testing.assert_allclose(a.shoulder, SHOULDERS[side], atol=1e-12)
    rot = user_chain.state(USER_Q[0]).points.rotation  # ergotasks torso axes in the world
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    assert CHEST_AXES.shape == (3, 3)


@pytest.mark.parametrize("k", range(len(USER_Q)))
def test_user_reading_reproduces_the_posture(user_chain, k: int) -> None:
    """The 4-DoF angles read from the frames put the model's elbows and wrists on the frames."""
    state = user_chain.state(USER_Q[k])
    pts = state.points
    elbows = (pts.points[:, 1] - pts.origin) @ pts.rotation
    np.testing.assert_allclose(state.arms.elbows, elbows, atol=1e-12)
    np.testing.assert_allclose(state.arms.wrists, state.frame_wrists, atol=1e-12)
    assert np.all(np.abs(np.cos(state.q[[1, 3, 5, 7]])) > 0.1)  # away from the singularities


@pytest.mark.parametrize("k", range(len(USER_Q)))
def test_user_reading_jacobian_by_finite_differences(user_chain, k: int) -> None:
    numeric = fd_jacobian(lambda y: user_chain.state(y).q, USER_Q[k])
    np.testing.assert_allclose(user_chain.state(USER_Q[k]).angles_jacobian, numeric, atol=1e-7)


@pytest.mark.parametrize("k", range(len(USER_Q)))
@pytest.mark.parametrize("t", range(len(smooth_tasks())))
def test_user_task_jacobians_by_finite_differences(user_chain, k: int, t: int) -> None:
    task = ChainTask(smooth_tasks()[t])
    numeric = fd_jacobian(lambda y: task.compute_error(user_chain.state(y)), USER_Q[k])
    np.testing.assert_allclose(
        task.compute_jacobian(user_chain.state(USER_Q[k])), numeric, atol=1e-7
    )
    grad = fd_jacobian(lambda y: np.array([task.cost(user_chain.state(y))]), USER_Q[k])[0]
    np.testing.assert_allclose(task.gradient(user_chain.state(USER_Q[k])), grad, atol=1e-6)


@pytest.mark.parametrize("k", range(len(USER_Q)))
def test_user_wrist_band_by_finite_differences(user_chain, k: int) -> None:
    """A = dg/dv with g = -b: the band rows differentiate the chain's wrist distance."""
    c = ChainConstraint(et.WristBandConstraint(0.4, 0.01))
    numeric = fd_jacobian(lambda y: -c.compute_half_spaces(user_chain.state(y)).b, USER_Q[k])
    np.testing.assert_allclose(
        c.compute_half_spaces(user_chain.state(USER_Q[k])).A, numeric, atol=1e-7
    )
    state = user_chain.state(USER_Q[k])
    distance = float(np.linalg.norm(state.frame_wrists[0] - state.frame_wrists[1]))
    assert c.violation(state) == pytest.approx(max(abs(distance - 0.4) - 0.01, 0.0), abs=1e-12)


def test_joints_reading_with_signs_and_offsets() -> None:
    """A renamed copy of the generated URDF with one axis flipped, read through its joints."""
    from ergotasks.human.description import human_urdf

    text = human_urdf(MODEL)
    for side in ("left", "right"):
        for i in range(1, 5):
            text = text.replace(f'"{side}_q{i}"', f'"{side[0]}_joint_{i}"')
    start = text.index('name="l_joint_1"')
    axis = text.index("<axis", start)
    end = text.index("/>", axis)
    assert 'xyz="1.0 0.0 0.0"' in text[axis:end]  # the left q1 axis, +x
    text = text[:axis] + '<axis xyz="-1 0 0"' + text[end:]
    pmodel = pin.buildModelFromXML(text)
    names = [tuple(f"{s}_joint_{i}" for i in range(1, 5)) for s in ("l", "r")]
    left = ArmFrames("left_shoulder", "left_elbow", "left_wrist", names[0], (-1, 1, 1, 1))
    right = ArmFrames("right_shoulder", "right_elbow", "right_wrist", names[1])
    chain = HumanChain.from_pinocchio(pmodel, ChainFrames(left, right, "torso"))
    q = POSTURES[0]
    theta = q * np.array([-1, 1, 1, 1, 1, 1, 1, 1])  # the flipped joint turns the other way
    state = chain.state(theta)
    np.testing.assert_allclose(state.q, q, atol=1e-12)
    expected = np.eye(8)
    expected[0, 0] = -1.0
    np.testing.assert_allclose(state.angles_jacobian, expected, atol=1e-12)
    np.testing.assert_allclose(state.arms.wrists, state.frame_wrists, atol=1e-12)
    offsets = (0.1, -0.2, 0.0, 0.3)
    shifted = ArmFrames(
        "left_shoulder", "left_elbow", "left_wrist", names[0], (-1, 1, 1, 1), offsets
    )
    moved = HumanChain.from_pinocchio(pmodel, ChainFrames(shifted, right, "torso")).state(theta)
    np.testing.assert_allclose(moved.q[:4], q[:4] + offsets, atol=1e-12)


# ----------------------------------------------------------------------- bad input
def test_unknown_frame_names_the_frame_and_the_valid_ones() -> None:
    frames = user_frames()
    bad = ChainFrames(ArmFrames("l_acromion", "l_elbo", "l_styloid"), frames.right, "chest")
    with pytest.raises(InputError, match=r"frame 'l_elbo' is not in the pinocchio model; valid"):
        HumanChain.from_pinocchio(pin.buildModelFromXML(user_urdf()), bad)


def test_unknown_joint_and_bad_axes_are_refused() -> None:
    pmodel = pin.buildModelFromXML(user_urdf())
    frames = user_frames()
    named = ArmFrames("l_acromion", "l_epicondyle", "l_styloid", ("a", "b", "c", "d"))
    with pytest.raises(InputError, match=r"joint 'a' is not in the pinocchio model"):
        HumanChain.from_pinocchio(
            pmodel,
            ChainFrames(
                named, ArmFrames("r_acromion", "r_epicondyle", "r_styloid", ("a",) * 4), "chest"
            ),
        )
    with pytest.raises(InputError, match="torso_axes must be a"):
        ChainFrames(frames.left, frames.right, "chest", np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(InputError, match="ChainTask wraps an ergotasks Task"):
        chain_tasks([object()])
    with pytest.raises(InputError, match=r"configuration must have shape \(8,\)"):
        HumanChain.from_pinocchio(pmodel, frames).state(np.zeros(3))


@pytest.mark.parametrize("reading", ["joints", "points"])
def test_mujoco_whole_body_equals_pinocchio(body_chains, reading: str) -> None:
    """The MuJoCo source on the whole-body MJCF (the torso turns with the trunk joints)."""
    mj = load_mujoco(BODY.human_model(0.3, 0.27), body=BODY)
    chain = HumanChain.from_mujoco(mj, ChainFrames.generated(reading == "joints"))
    data = mujoco.MjData(mj)
    for k in range(2):
        x = body_configuration(POSTURES[k], seed=20 + k)
        data.qpos[:] = x
        mujoco.mj_kinematics(mj, data)
        mujoco.mj_comPos(mj, data)
        mine, ref = chain.state(data), body_chains[reading].state(x)
        np.testing.assert_allclose(mine.q, ref.q, atol=1e-12)
        np.testing.assert_allclose(mine.angles_jacobian, ref.angles_jacobian, atol=1e-9)
        np.testing.assert_allclose(mine.points.angular, ref.points.angular, atol=1e-9)
        assert np.abs(ref.points.angular).max() > 0.1  # the torso does turn with the trunk


def test_mujoco_bodies_as_frames(generated) -> None:
    """Frames named by MuJoCo bodies where the model has no site: the upper-arm body's origin is
    the shoulder, the forearm's the elbow (tests the body branch of the MuJoCo source)."""
    mj = load_mujoco(MODEL)
    arms = [ArmFrames(f"{s}_upper_arm", f"{s}_forearm", f"{s}_wrist") for s in ("left", "right")]
    chain = HumanChain.from_mujoco(mj, ChainFrames(arms[0], arms[1], "torso"))
    assert chain.points_at.objs[0] == [("body", 2), ("body", 3), ("site", 2)]
    data = mujoco.MjData(mj)
    for q in POSTURES:
        data.qpos[:] = q
        mujoco.mj_kinematics(mj, data)
        mujoco.mj_comPos(mj, data)
        mine, ref = chain.state(data), generated["points"].state(q)
        np.testing.assert_allclose(mine.q, ref.q, atol=1e-12)
        np.testing.assert_allclose(mine.angles_jacobian, ref.angles_jacobian, atol=1e-9)
    with pytest.raises(InputError, match="'left_hand' is neither a site nor a body"):
        bad = ArmFrames("left_upper_arm", "left_forearm", "left_hand")
        HumanChain.from_mujoco(mj, ChainFrames(bad, arms[1], "torso"))


def test_free_flyer_jacobians_by_finite_differences() -> None:
    """The user's URDF on a free-flyer (as placo loads every robot): v has the base's 6
    velocities, differences are taken with pin.integrate; moving the base changes no arm angle."""
    pmodel = pin.buildModelFromXML(user_urdf(), pin.JointModelFreeFlyer())
    chain = HumanChain.from_pinocchio(pmodel, user_frames())
    rng = np.random.default_rng(5)
    x = pin.integrate(pmodel, pin.neutral(pmodel), np.concatenate([rng.normal(size=6), USER_Q[1]]))
    state = chain.state(x)
    tasks = [ChainTask(t) for t in smooth_tasks()]
    band = ChainConstraint(et.WristBandConstraint(0.4, 0.01))

    def along(f, i: int, h: float = 1e-6) -> np.ndarray:
        d = np.zeros(pmodel.nv)
        d[i] = h
        return (f(pin.integrate(pmodel, x, d)) - f(pin.integrate(pmodel, x, -d))) / (2 * h)

    for f, analytic in [
        (lambda y: chain.state(y).q, state.angles_jacobian),
        *[
            (lambda y, t=t: t.compute_error(chain.state(y)), t.compute_jacobian(state))
            for t in tasks
        ],
        (lambda y: -band.compute_half_spaces(chain.state(y)).b, band.compute_half_spaces(state).A),
    ]:
        numeric = np.stack([along(f, i) for i in range(pmodel.nv)], axis=-1)
        np.testing.assert_allclose(analytic, numeric, atol=1e-7)
    np.testing.assert_allclose(state.angles_jacobian[:, :6], 0.0, atol=1e-9)
    np.testing.assert_allclose(
        state.q, chain.state(np.concatenate([pin.neutral(pmodel)[:7], USER_Q[1]])).q, atol=1e-12
    )
