"""The co-carry servo kernel (ergotasks.sim.kernel): its arm model against pinocchio, log3
against pinocchio's, the compiled functions against the same functions run as plain Python
(on random states and in a short closed loop), the affine servo law against the MPIC's."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from ergotasks.control import MPIC, TorqueLaw
from ergotasks.control.tasks import paper_tasks
from ergotasks.exceptions import InputError, ModelError
from ergotasks.robot import CuriModel
from ergotasks.sim import (
    CoCarryConfig,
    Disturbance,
    default_mpic_params,
    default_task,
    kernel,
    run_cocarry,
)
from ergotasks.sim.cocarry import _affine_servo_law
from ergotasks.sim.kernel import arm_torque
from ergotasks.sim.plant import PlantModel

N_RANDOM = 20
KERNELS = [
    "python",
    pytest.param(
        "numba",
        marks=pytest.mark.skipif(not kernel.numba_available(), reason="numba not available"),
    ),
]


def _funcs(name: str):
    return kernel.PLAIN if name == "python" else kernel.compiled()


@pytest.fixture(scope="module")
def curi(tmp_path_factory: pytest.TempPathFactory) -> CuriModel:
    return CuriModel(cache_dir=tmp_path_factory.mktemp("curi-kernel"))


@pytest.fixture(scope="module")
def chains(curi: CuriModel) -> np.ndarray:
    fids = list(curi.ee_frame_id)
    return np.stack(
        [kernel.arm_chain(curi.model, list(range(1 + 7 * a, 8 + 7 * a)), fids[a]) for a in (0, 1)]
    )


def _random_state(curi: CuriModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.array(curi.limits.q_min), np.array(curi.limits.q_max)
    return rng.uniform(lo, hi), rng.normal(scale=1.5, size=14)


@pytest.mark.parametrize("which", KERNELS)
def test_arm_model_equals_pinocchio(curi, chains, which: str, rng) -> None:
    """M, C qd + g, the ee Jacobian, J_dot qd and the ee pose of each arm at random states
    equal pinocchio's (crba, nonLinearEffects, LOCAL_WORLD_ALIGNED frame quantities)."""
    f = _funcs(which)
    m, d = curi.model, curi.model.createData()
    grav = np.array(m.gravity.linear)
    for _ in range(N_RANDOM):
        q, v = _random_state(curi, rng)
        mass = pin.crba(m, d, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        nle = pin.nonLinearEffects(m, d, q, v)
        pin.computeJointJacobians(m, d, q)
        pin.forwardKinematics(m, d, q, v, np.zeros(14))
        pin.updateFramePlacements(m, d)
        for a in range(2):
            fid, s = curi.ee_frame_id[a], slice(7 * a, 7 * a + 7)
            jac, jd, pos, rot = np.zeros((6, 7)), np.zeros(6), np.zeros(3), np.zeros((3, 3))
            mm, bias = np.zeros((7, 7)), np.zeros(7)
            f.arm_dynamics(chains[a], q[s].copy(), v[s].copy(), grav, jac, jd, pos, rot, mm, bias)
            acc = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(mm, mass[s, s], atol=1e-10)
            np.testing.assert_allclose(bias, nle[s], atol=1e-10)
            np.testing.assert_allclose(
                jac, pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[:, s], atol=1e-12
            )
            np.testing.assert_allclose(jd, np.r_[acc.linear, acc.angular], atol=1e-10)
            np.testing.assert_allclose(pos, d.oMf[fid].translation, atol=1e-12)
            np.testing.assert_allclose(rot, d.oMf[fid].rotation, atol=1e-12)


def test_arm_chain_needs_revolute_z_joints() -> None:
    model = pin.Model()
    parent = 0
    for k in range(7):
        joint = pin.JointModelRX() if k == 3 else pin.JointModelRZ()
        parent = model.addJoint(parent, joint, pin.SE3.Identity(), f"j{k}")
    with pytest.raises(ModelError, match="j3: JointModelRX, the kernel needs RZ"):
        kernel.arm_chain(model, list(range(1, 8)), 0)


ANGLES = [0.0, 1e-9, 1e-5, 1e-3, 0.3, 2.0, np.pi - 0.05, np.pi - 1e-3, np.pi - 1e-7]


@pytest.mark.parametrize("which", KERNELS)
@pytest.mark.parametrize("angle", ANGLES)
def test_log3_equals_pinocchio(which: str, angle: float, rng) -> None:
    f = _funcs(which)
    for _ in range(5):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        rot = Rotation.from_rotvec(angle * axis).as_matrix()
        out = np.zeros(3)
        f.log3(rot, out)
        np.testing.assert_allclose(out, pin.log3(rot), atol=1e-9 if angle > 3.1 else 1e-12)
        np.testing.assert_allclose(Rotation.from_rotvec(out).as_matrix(), rot, atol=1e-12)


@pytest.mark.skipif(not kernel.numba_available(), reason="numba not available")
def test_compiled_functions_equal_the_plain_ones(curi, chains, rng) -> None:
    """Each compiled function (and the loop replacements of the small dense products and
    solves) equals the plain-Python one on random inputs to 1e-12 (relative)."""
    py, nb = kernel.PLAIN, kernel.compiled()
    grav = np.array(curi.model.gravity.linear)
    for _ in range(N_RANDOM):
        q, v = _random_state(curi, rng)
        outs = []
        for f in (py, nb):
            res = [np.zeros((6, 7)), np.zeros(6), np.zeros(3), np.zeros((3, 3))]
            res += [np.zeros((7, 7)), np.zeros(7)]
            f.arm_dynamics(chains[1], q[7:].copy(), v[7:].copy(), grav, *res)
            outs.append(res)
        for a, b in zip(*outs, strict=True):
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
        jac, mm = outs[0][0], outs[0][4]
        minv = np.linalg.inv(mm)
        jm = jac @ minv
        lam_inv = jm @ jac.T
        args = (jac, jm, lam_inv, rng.normal(size=6), rng.normal(size=6), q[:7], v[:7])
        args += (rng.normal(size=7), rng.normal(size=7), 5.0, 2.0, rng.uniform(1, 3, 6))
        args += (rng.uniform(0, 1, 7), rng.uniform(0, 1, 7), 0.01)
        for lam in (True, False):
            got = [np.zeros(7), np.zeros(7)]
            arm_torque(lam, *args, True, got[0])
            nb.arm_torque(lam, *args, True, got[1])
            np.testing.assert_allclose(got[1], got[0], rtol=1e-12, atol=1e-12)
        pts = [rng.normal(size=(2, 3)) for _ in range(4)]
        hf = [np.zeros((2, 3)), np.zeros((2, 3))]
        py.hand_forces(*pts, 0.3, 40.0, 300.0, 40.0, hf[0])
        nb.hand_forces(*pts, 0.3, 40.0, 300.0, 40.0, hf[1])
        np.testing.assert_allclose(hf[1], hf[0], rtol=1e-14)
        a7 = rng.normal(size=(7, 7))
        b7 = rng.normal(size=7)
        glb = nb.servo_pre.py_func.__globals__
        np.testing.assert_allclose(glb["inv"](a7), np.linalg.inv(a7), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(glb["solve"](a7, b7), np.linalg.solve(a7, b7), rtol=1e-10)
        np.testing.assert_allclose(glb["matmul"](a7, a7.T), a7 @ a7.T, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(glb["matvec"](a7.T, b7), a7.T @ b7, rtol=1e-13, atol=1e-14)


def test_torque_law_is_the_kernel_function(rng) -> None:
    """TorqueLaw.torque is arm_torque per arm (one definition of the law)."""
    law = TorqueLaw("lambda", np.ones((2, 6)), rng.normal(size=14), 5.0, 2.0,
                    friction_viscous=np.ones(14), friction_coulomb=np.ones(14))  # fmt: skip
    jac = rng.normal(size=(2, 6, 7))
    a = rng.normal(size=(2, 7, 7))
    minv = a @ np.swapaxes(a, 1, 2) + np.eye(7)
    lam_inv = law.update(jac, minv)
    u, jd = rng.normal(size=(2, 6)), rng.normal(size=(2, 6))
    q, v, bias = (rng.normal(size=14) for _ in range(3))
    tau = law.torque(u, jd, q, v, bias)
    # the closed form of the lambda law, per arm, written out
    for k in range(2):
        s = slice(7 * k, 7 * k + 7)
        tau0 = 5.0 * (law.q_rest[s] - q[s]) - 2.0 * v[s]
        lam = np.linalg.inv(lam_inv[k])
        want = jac[k].T @ lam @ (u[k] - jd[k] - jac[k] @ minv[k] @ tau0) + tau0 + bias[s]
        want += v[s] + np.tanh(v[s] / 0.01)
        np.testing.assert_allclose(tau[s], want, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize(
    "params",
    [
        default_mpic_params(),
        default_mpic_params(force_gain=0.4, coupling=False, mass=(2.0, 2.0, 2.0, 0.1, 0.1, 0.1)),
        default_mpic_params(force_feedback=False),
    ],
)
def test_affine_servo_law_equals_the_mpic_servo_law(params, rng) -> None:
    mpic = MPIC(params)
    law, gain = _affine_servo_law(mpic)
    for _ in range(N_RANDOM):
        x, a, f, w, fd = rng.normal(size=24), *(rng.normal(size=12) for _ in range(4))
        want = mpic.servo_law(x, a, f, w, fd)
        got = law @ np.r_[1.0, a, f, w, fd] - gain @ x
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_affine_servo_law_is_not_assumed_for_other_tasks() -> None:
    from ergotasks.control import MPCTask, StackLayout

    class Constant(MPCTask):
        def gain(self):
            return np.zeros((12, 24))

        def offset(self, context):
            return np.ones_like(context.acceleration_ref)

    p = default_mpic_params()
    assert _affine_servo_law(MPIC(p, tasks=[*paper_tasks(p), Constant(StackLayout(6))])) is None


def test_a_user_task_with_affine_offsets_runs_in_the_affine_law(rng) -> None:
    from ergotasks.control import MPCTask, StackLayout

    class Drift(MPCTask):  # a constant offset and a pull along the reference acceleration
        def gain(self):
            return np.zeros((12, 24))

        def offset_coefficients(self):
            return self._coefficients(acceleration_ref=0.3, constant=np.linspace(-1.0, 1.0, 12))

    p = default_mpic_params()
    mpic = MPIC(p, tasks=[*paper_tasks(p), Drift(StackLayout(6))])
    law, gain = _affine_servo_law(mpic)
    x, a, f, w, fd = rng.normal(size=24), *(rng.normal(size=12) for _ in range(4))
    want = mpic.servo_law(x, a, f, w, fd)
    np.testing.assert_allclose(law @ np.r_[1.0, a, f, w, fd] - gain @ x, want, atol=1e-12)


def test_noise_draws_are_the_calls_in_sequence() -> None:
    plant = PlantModel.realistic(seed=3)
    a, b = plant.sensor(), plant.sensor()
    zero = np.zeros((2, 6))
    calls = np.array([a(zero) for _ in range(1500)])
    np.testing.assert_array_equal(b.bias + b.draws(1500), calls)


def test_unknown_servo_kernel_raises(curi) -> None:
    task = default_task(curi)
    with pytest.raises(InputError, match="servo_kernel='fortran'"):
        run_cocarry(curi, task.object_init, task.object_target, servo_kernel="fortran")


#: A short closed loop with every branch of the kernel: noise, delay, observer, friction, a
#: push on the arm and on the object, a load-share change, an injected QP time-out.
LOOP_CASES = {
    "realistic": CoCarryConfig(
        duration=0.25,
        plant=PlantModel.realistic(),
        disturbances=(
            Disturbance("push", 0.05, 0.1, target="left", force=(0.0, 0.0, -30.0)),
            Disturbance("push", 0.1, 0.1, target="object", force=(5.0, 0.0, 0.0, 0.0, 0.0, 1.0)),
            Disturbance("load_share", 0.12, 0.05, share=0.9),
            Disturbance("qp_timeout", 0.2, 0.02),
        ),
    ),
    "paper_constraint": CoCarryConfig(
        duration=0.15, torque_law="paper", wrench_source="constraint", joint_limits=True
    ),
}


@pytest.mark.skipif(not kernel.numba_available(), reason="numba not available")
@pytest.mark.parametrize("case", sorted(LOOP_CASES))
def test_compiled_loop_equals_the_plain_loop(curi, case: str) -> None:
    task = default_task(curi)
    cfg = LOOP_CASES[case]
    res = {
        k: run_cocarry(curi, task.object_init, task.object_target, cfg, servo_kernel=k)
        for k in ("python", "numba")
    }
    py, nb = res["python"], res["numba"]
    assert py.ok and nb.ok, (py.status, nb.status)
    for name in ("ee_pose", "q", "tau", "tau_command", "wrist_wrench", "human_force", "u",
                 "object_pose", "mpc_u"):  # fmt: skip
        a, b = getattr(py, name), getattr(nb, name)
        scale = max(1.0, float(np.abs(a).max()))
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * scale, err_msg=name)
    for key in ("torque_clipped_steps", "fallback_steps", "mpc_status_counts"):
        assert nb.summary[key] == py.summary[key], key
    np.testing.assert_array_equal(nb.fallback, py.fallback)
    np.testing.assert_array_equal(nb.human_share, py.human_share)


@pytest.mark.parametrize("value, plain", [("1", True), ("0", False), ("", False)])
def test_environment_selects_the_fallback(monkeypatch, value: str, plain: bool) -> None:
    monkeypatch.setenv("ERGOTASKS_NO_NUMBA", value)
    if not plain and not kernel.numba_available():
        pytest.skip("numba not available")
    assert (kernel.active() is kernel.PLAIN) == plain
    assert kernel.active().name == ("python" if plain else "numba")


@pytest.mark.skipif(not kernel.numba_available(), reason="numba not available")
def test_cache_is_ready_after_a_compiled_run(curi) -> None:
    pycache = Path(kernel.__file__).parent / "__pycache__"
    if not os.access(pycache, os.W_OK):
        pytest.skip("numba caches elsewhere when the package folder is read-only")
    task = default_task(curi)
    run_cocarry(curi, task.object_init, task.object_target, LOOP_CASES["realistic"],
                servo_kernel="numba")  # fmt: skip
    assert kernel.cache_ready()
