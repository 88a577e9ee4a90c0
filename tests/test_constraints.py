"""Tests of ergotasks.control.constraints: user-composed MPIC constraints and joint limits."""

from __future__ import annotations

import dataclasses
import runpy
from pathlib import Path

import numpy as np
import pytest

from ergotasks.control import (
    MPIC,
    ConstraintContext,
    ErrorBox,
    JointTerms,
    MPCConstraint,
    MPCJointLimits,
    MPICParams,
    SolveStatus,
    StackLayout,
    TorqueLaw,
)
from ergotasks.control.constraints import APPROACH
from ergotasks.exceptions import InputError

RNG = np.random.default_rng(20261217)
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "custom_mpc_constraint.py"


class _SpeedCap(MPCConstraint):
    """Defined here, unknown to the code: the left hand's x speed error after h stays <= cap."""

    name = "speed_cap"

    def __init__(self, cap: float, h: float = 0.01) -> None:
        self.cap, self.h = cap, h

    @property
    def n_rows(self) -> int:
        return 1

    def rows(self, context: ConstraintContext):
        row = np.zeros(context.layout.n_u)
        row[0] = 1.0
        rate = context.layout.select_rate @ context.state
        free = row @ (rate + self.h * context.drift)
        return (self.h * row)[None], np.array([-np.inf]), np.array([self.cap - free])


def _push_run(constraints, mode="soft", solver="proxsuite", seconds=0.6):
    """Left hand (unit double integrator, position MPIC) pushed by a measured 20 N along x."""
    params = MPICParams(
        dim=3,
        horizon=10,
        dt=1e-3,
        coupling=False,
        force_gain=1.0,
        constraint_mode=mode,
        solver=solver,
    )
    mpic = MPIC(params, constraints=constraints)
    force = np.array([[20.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    x = np.zeros((2, 6))
    rates, errors, results = [], [], []
    for i in range(int(round(seconds / params.dt))):
        res = mpic.step(i * params.dt, x, force=force)
        acc = res.u + force
        x[:, :3] += params.dt * x[:, 3:] + 0.5 * params.dt**2 * acc
        x[:, 3:] += params.dt * acc
        rates.append(x[0, 3])
        errors.append(x[0, 0])
        results.append(res)
    return np.array(errors), np.array(rates), results, mpic


@pytest.mark.parametrize("mode", ["soft", "hard"])
def test_unknown_constraint_is_honoured_in_the_closed_loop(mode):
    """A constraint class the package does not know caps the pushed hand's speed."""
    _, free_rates, _, _ = _push_run(None)
    # critically damped at 20 rad/s: peak speed F / (m omega e) = 0.37 m/s
    assert free_rates.max() > 0.3
    _, rates, results, mpic = _push_run([_SpeedCap(0.1)], mode)
    assert rates.max() <= 0.1 + 1e-9
    assert any(r.active_bounds.constraint == 1 for r in results)
    assert mpic.stats.fallbacks == 0


def test_constraint_rows_agree_between_back_ends():
    _, rates_px, _, _ = _push_run([_SpeedCap(0.1)], solver="proxsuite", seconds=0.3)
    _, rates_dq, _, _ = _push_run([_SpeedCap(0.1)], solver="daqp", seconds=0.3)
    np.testing.assert_allclose(rates_px, rates_dq, atol=1e-7)


def test_inactive_constraint_changes_nothing():
    """A row that never binds: every step takes the closed-form path, u is the law (without
    constraints the law comes from the one-product tick, with them from the task sum: the
    same numbers up to rounding)."""
    errors, _, results, _ = _push_run([_SpeedCap(100.0)], seconds=0.2)
    assert {r.status for r in results} == {SolveStatus.UNCONSTRAINED}
    free, _, _, _ = _push_run(None, seconds=0.2)
    np.testing.assert_allclose(errors, free, rtol=1e-13, atol=0)


def test_example_wall_stops_the_hand():
    """examples/custom_mpc_constraint.py: the pushed hand stops at the wall (20 mm), 50 mm
    without it (F / K_p); with c = 1/4 the approach is critically damped (no overshoot)."""
    out = runpy.run_path(str(EXAMPLE))["main"]()
    assert out["with"][:, 0].max() <= 0.02 + 1e-7
    assert out["with"][-1, 0] == pytest.approx(0.02, abs=1e-4)
    assert out["without"][-1, 0] == pytest.approx(0.05, rel=1e-3)


def test_error_box_rows():
    lay = StackLayout(3)
    box = ErrorBox(lay, -0.01, [0.02, 0.03, np.inf], lookahead=0.05)
    state = RNG.normal(size=lay.n_x) * 0.01
    drift = RNG.normal(size=lay.n_u)
    g, lo, hi = box.rows(ConstraintContext(state, drift, lay, 1e-3))
    u = RNG.normal(size=lay.n_u)
    pred = (
        lay.select_error @ state
        + 0.05 * (lay.select_rate @ state)
        + APPROACH * 0.05**2 * (u + drift)
    )
    np.testing.assert_allclose(g @ u - lo, pred + 0.01, atol=1e-15)
    np.testing.assert_allclose((g @ u - hi)[:2], pred[:2] - [0.02, 0.03], atol=1e-15)
    assert np.isinf(hi[2]) and np.isinf(hi[5])


def test_error_box_holds_the_pushed_hand():
    box = ErrorBox(StackLayout(3), -np.inf, 0.015, lookahead=0.02)
    errors, _, _, _ = _push_run([box], seconds=0.8)
    assert errors.max() <= 0.015 + 1e-7
    assert errors[-1] == pytest.approx(0.015, abs=1e-4)


# ----------------------------------------------------------------------------- joints
def _arm_dynamics(n=7):
    """A random well-conditioned arm: Jacobian (6, n), SPD inertia (n, n)."""
    jac = RNG.normal(size=(6, n))
    a = RNG.normal(size=(n, n))
    mass = a @ a.T + n * np.eye(n)
    return jac, mass


@pytest.fixture(scope="module")
def robot_terms():
    """Two random arms under the lambda torque law; (law, jdot_qd, q, v, bias, minv)."""
    jacs, minvs = [], []
    for _ in range(2):
        j, m = _arm_dynamics()
        jacs.append(j)
        minvs.append(np.linalg.inv(m))
    q0 = RNG.normal(size=14) * 0.3
    law = TorqueLaw("lambda", np.full((2, 6), 2.0), q0, 5.0, 2.0)
    law.update(np.stack(jacs), np.stack(minvs))
    minv = np.zeros((14, 14))
    minv[:7, :7], minv[7:, 7:] = minvs
    return law, RNG.normal(size=(2, 6)), q0 + 0.05, RNG.normal(size=14), RNG.normal(size=14), minv


@pytest.mark.parametrize("name", ["lambda", "paper"])
def test_torque_law_affine_map(robot_terms, name):
    """TorqueLaw.affine gives tau = T u + t_0 of TorqueLaw.torque for any u."""
    law, jdqd, q, v, bias, minv = robot_terms
    other = TorqueLaw(name, law.mass, law.q_rest, law.kn, law.dn)
    other.update(law._jac, np.stack([minv[:7, :7], minv[7:, 7:]]))
    t_map, t0 = other.affine(jdqd, q, v, bias)
    for _ in range(3):
        u = RNG.normal(size=(2, 6)) * 5.0
        np.testing.assert_allclose(
            t_map @ u.reshape(-1), other.torque(u, jdqd, q, v, bias) - t0, atol=1e-9
        )


def _joint_terms(robot_terms):
    law, jdqd, q, v, bias, minv = robot_terms
    t_map, t0 = law.affine(jdqd, q, v, bias)
    return JointTerms(q, v, minv, bias, t_map, t0)


def test_joint_limits_rows(robot_terms):
    joints = _joint_terms(robot_terms)
    lim = MPCJointLimits(
        q_min=joints.q - 0.1, q_max=joints.q + 0.2, v_max=np.full(14, 2.0), tau_max=np.full(14, 30)
    )
    lay = StackLayout(6)
    g, lo, hi = lim.rows(ConstraintContext(np.zeros(lay.n_x), np.zeros(lay.n_u), lay, 0.01, joints))
    assert g.shape == (42, 12) and lim.n_rows == 42
    u = RNG.normal(size=12)
    tau = joints.torque_map @ u + joints.torque_offset
    qdd = joints.minv @ (tau - joints.bias)
    h, hp = lim.lookahead, lim.position_lookahead
    np.testing.assert_allclose(
        (g @ u)[:14] - lo[:14], joints.v * hp + APPROACH * hp * hp * qdd + 0.1, atol=1e-12
    )
    np.testing.assert_allclose((g @ u)[14:28] - hi[14:28], joints.v + h * qdd - 2.0, atol=1e-12)
    np.testing.assert_allclose((g @ u)[28:] - hi[28:], tau - 30.0, atol=1e-12)


@pytest.mark.parametrize("mode", ["soft", "hard"])
def test_joint_torque_limit_binds_in_the_mpic(robot_terms, mode):
    """A large error asks for torques beyond the limits; with MPCJointLimits the MPIC's u keeps
    every joint torque within them (the impedance law alone exceeds them)."""
    joints = _joint_terms(robot_terms)
    tau_max = np.abs(joints.torque_offset) + 5.0
    # input bounds as in the simulation: the QP's variables (and the soft slack) are then in
    # units of the input limit, in which the default soft penalty is exact
    params = MPICParams(
        dim=6, horizon=5, dt=0.01, constraint_mode=mode, input_limit=(60.0,) * 3 + (600.0,) * 3
    )
    mpic = MPIC(params, constraints=[MPCJointLimits(tau_max=tau_max)])
    state = np.zeros((2, 12))
    state[0, :3] = [0.05, -0.03, 0.02]
    res = mpic.step(0.0, state, joints=joints)
    tau_law = joints.torque_map @ res.u_impedance.reshape(-1) + joints.torque_offset
    tau = joints.torque_map @ res.u.reshape(-1) + joints.torque_offset
    assert np.max(np.abs(tau_law) - tau_max) > 1.0
    assert np.max(np.abs(tau) - tau_max) <= 1e-3  # solver tolerance (eps_abs on unit rows)
    assert res.status is SolveStatus.SOLVED and res.active_bounds.constraint > 0


def test_joint_limits_need_the_robot_state():
    params = MPICParams(dim=6, horizon=5, dt=0.01)
    mpic = MPIC(params, constraints=[MPCJointLimits(tau_max=np.full(14, 10.0))])
    with pytest.raises(InputError, match="joints=JointTerms"):
        mpic.step(0.0, np.zeros((2, 12)))


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(q_min=np.zeros(3)),
        dict(),
        dict(v_max=np.ones(3), tau_max=np.ones(4)),
        dict(q_min=np.ones(3), q_max=np.zeros(3)),
        dict(v_max=-np.ones(3)),
        dict(v_max=np.ones(3), lookahead=0.0),
    ],
)
def test_joint_limits_validation(kwargs):
    with pytest.raises(InputError):
        MPCJointLimits(**kwargs)


class _BadShape(_SpeedCap):
    def rows(self, context):
        g, lo, hi = super().rows(context)
        return g[:, :2], lo, hi


def test_constraint_validation():
    params = MPICParams(dim=3, horizon=5, dt=1e-3)
    with pytest.raises(InputError, match="MPCConstraint"):
        MPIC(params, constraints=[object()])
    with pytest.raises(InputError, match="expected"):
        MPIC(params, constraints=[_BadShape(0.1)]).step(0.0, np.zeros((2, 6)))
    with pytest.raises(InputError, match="lower < upper"):
        ErrorBox(StackLayout(3), 0.1, 0.05)


def test_last_problem_holds_the_constraint_rows():
    """last_problem() is the QP that was solved: its solution satisfies the user's row."""
    _, _, results, mpic = _push_run([_SpeedCap(0.1)], mode="hard", seconds=0.3)
    assert results[-1].status is SolveStatus.SOLVED
    prob = mpic.last_problem()
    assert prob.m == mpic.problem.m
    assert prob.violation(mpic.last_solution) < 1e-7
    moved = dataclasses.replace(mpic.params)  # unchanged params: same structure
    assert moved == mpic.params
