"""Tests of ergotasks.control: tasks, QP back ends and the bimanual MPIC."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ergotasks.control import (
    MPIC,
    CouplingTask,
    ForceTask,
    ImpedanceTask,
    MPCTask,
    MPICParams,
    QPSettings,
    ReferenceWindow,
    SolveStatus,
    StackLayout,
    TaskContext,
    block_lengths,
    double_integrator,
    equivalent_weight,
    impedance_law,
    make_solver,
    paper_tasks,
    pose_error,
)
from ergotasks.control.qp import DaqpSolver, ProxsuiteSolver, QPProblem, WorkingSetSolver
from ergotasks.exceptions import InputError

RNG = np.random.default_rng(20261213)


# ----------------------------------------------------------------------------- helpers
def min_jerk(times, duration, displacement):
    """Minimum-jerk rest-to-rest profile (Flash & Hogan 1985): (pos, vel, acc), (T, 2, dim)."""
    t = np.asarray(times, dtype=float).reshape(-1, 1, 1)
    s = np.clip(t / duration, 0.0, 1.0)
    inside = (t >= 0.0) & (t <= duration)
    d = np.asarray(displacement, dtype=float)[None]
    pos = d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    vel = np.where(inside, d * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration, 0.0)
    acc = np.where(inside, d * (60 * s - 180 * s**2 + 120 * s**3) / duration**2, 0.0)
    return pos, vel, acc


def displacement(dim, linear=0.4, angular=0.5):
    d = np.zeros((2, dim))
    d[:, 0] = linear
    d[:, 1] = 0.25 * linear
    if dim == 6:
        d[:, 3] = angular
    return d


def closed_loop(
    mpic, t_end, disp, duration=1.0, force=None, force_window=(0.5, 0.8), with_problems=False
):
    """Both arms as exact unit-mass double integrators driven by the MPIC (ZOH at dt).

    The external force acts on the plant and is measured perfectly. Returns a dict of
    arrays: errors (T, 2, dim), velocities (T, 2, dim), u (T, 2, dim), statuses, results and
    the QPs of the solved steps when ``with_problems``.
    """
    p = mpic.params
    m, dt = p.dim, p.dt
    pos = np.zeros((2, m))
    vel = np.zeros((2, m))
    force = np.zeros((2, m)) if force is None else np.asarray(force, float)

    def reference(times):
        _, v, a = min_jerk(times, duration, disp)
        return ReferenceWindow(v, a)

    errors, vels, us, results, problems = [], [], [], [], []
    for i in range(int(round(t_end / dt))):
        t = i * dt
        pr, vr, _ = min_jerk([t], duration, disp)
        state = np.concatenate([pos - pr[0], vel - vr[0]], axis=1)
        f = force if force_window[0] <= t < force_window[1] else np.zeros((2, m))
        res = mpic.step(t, state, f, reference)
        if with_problems and res.status in (SolveStatus.SOLVED, SolveStatus.OVER_TIME):
            problems.append((mpic.last_problem(), mpic.last_solution.copy(), res))
        u = np.zeros((2, m)) if res.fallback else res.u
        acc = u + f
        pos = pos + dt * vel + 0.5 * dt * dt * acc
        vel = vel + dt * acc
        errors.append(state[:, :m])
        vels.append(vel.copy())
        us.append(u)
        results.append(res)
    return {
        "errors": np.array(errors),
        "velocities": np.array(vels),
        "u": np.array(us),
        "results": results,
        "problems": problems,
    }


BOUNDED = dict(
    input_limit=30.0,
    velocity_limit=(0.8, 0.8, 0.8, 1.0, 1.0, 1.0),
    tube=0.02,
    force_gain=1.0,
)


def bounded_params(dim=6, **kw):
    base = dict(BOUNDED)
    if dim == 3:
        base["velocity_limit"] = 0.8
    base.update(kw)
    return MPICParams(dim=dim, **base)


PUSH6 = np.array([[25.0, -10.0, 5.0, 0.0, 0.0, 0.0], [0.0] * 6])


@pytest.fixture(scope="module")
def bounded_run():
    """Closed loop (pose, N = 20, dt = 1 ms) in which input, velocity and tube bounds bind."""
    mpic = MPIC(bounded_params())
    return mpic, closed_loop(mpic, 1.2, displacement(6), force=PUSH6, with_problems=True)


# ----------------------------------------------------------------------------- basics
@pytest.mark.parametrize("horizon,n_blocks", [(20, 5), (50, 6), (10, 4), (7, 7), (5, 9), (3, 1)])
def test_block_lengths(horizon, n_blocks):
    lengths = block_lengths(horizon, n_blocks)
    assert sum(lengths) == horizon
    assert len(lengths) == min(horizon, n_blocks)
    assert (lengths[0] == 1 or n_blocks == 1) and min(lengths) >= 1
    assert list(lengths) == sorted(lengths)


def test_double_integrator_exact():
    a, b = double_integrator(3, 0.01)
    x = RNG.normal(size=6)
    u = RNG.normal(size=3)
    xn = a @ x + b @ u
    np.testing.assert_allclose(xn[:3], x[:3] + 0.01 * x[3:] + 0.5e-4 * u, atol=1e-15)
    np.testing.assert_allclose(xn[3:], x[3:] + 0.01 * u, atol=1e-15)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(dim=4),
        dict(horizon=0),
        dict(dt=-1e-3),
        dict(move_blocks=(1, 2)),
        dict(stiffness=np.ones(5)),
        dict(weight_split=0.0),
        dict(input_limit=-1.0),
        dict(tube=0.0),
        dict(solver="osqp"),
        dict(constraint_mode="maybe"),
        dict(state_check="some"),
        dict(time_budget_s=-1.0),
        dict(mass=np.zeros(6)),
    ],
)
def test_params_reject_bad_values(kwargs):
    with pytest.raises(InputError):
        MPICParams(**kwargs)


def test_unstable_impedance_law_is_rejected():
    with pytest.raises(InputError, match="unstable"):
        MPIC(MPICParams(dim=3, dt=0.05, stiffness=4000.0, damping=10.0))


def test_no_bounds_and_no_fast_paths():
    mpic = MPIC(MPICParams(dim=3, horizon=4, fast_paths=False))
    assert mpic.problem.m == 0
    state = RNG.normal(size=(2, 6))
    res = mpic.step(0.0, state)
    assert res.status is SolveStatus.SOLVED
    np.testing.assert_allclose(res.u, res.u_impedance, atol=1e-9)


def test_step_rejects_bad_inputs():
    mpic = MPIC(MPICParams(dim=3, horizon=5))
    good = np.zeros((2, 6))
    with pytest.raises(InputError, match="state"):
        mpic.step(0.0, np.zeros((2, 4)))
    with pytest.raises(InputError, match="state"):
        mpic.step(0.0, np.full((2, 6), np.nan))
    with pytest.raises(InputError, match="force"):
        mpic.step(0.0, good, np.zeros(3))
    bad_ref = ReferenceWindow(np.zeros((5, 2, 3)), np.zeros((5, 2, 3)))
    with pytest.raises(InputError, match="reference"):
        mpic.step(0.0, good, None, bad_ref)


def test_pose_error():
    from scipy.spatial.transform import Rotation

    r_ref = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    delta = np.array([0.02, -0.01, 0.03])
    r = Rotation.from_rotvec(delta).as_matrix() @ r_ref
    e = pose_error([1.0, 2.0, 3.0], r, [0.5, 2.0, 2.0], r_ref)
    np.testing.assert_allclose(e, [0.5, 0.0, 1.0, *delta], atol=1e-12)
    with pytest.raises(InputError):
        pose_error([1.0, 2.0], r, [0.0, 0.0], r_ref)


# ----------------------------------------------------------------------------- tasks
def _context(n, n_u):
    return TaskContext(
        RNG.normal(size=(n, n_u)), RNG.normal(size=(n, n_u)), RNG.normal(size=(n, n_u))
    )


def _tasks(dim):
    lay = StackLayout(dim)
    w = lambda: RNG.uniform(0.5, 2.0, size=(2, dim))  # noqa: E731
    return lay, [
        ImpedanceTask(lay, RNG.uniform(50, 500, size=(2, dim)), RNG.uniform(5, 50, dim), w()),
        CouplingTask(lay, RNG.uniform(50, 500, size=dim), 30.0, w()),
        ForceTask(lay, RNG.uniform(0, 1, size=(2, dim)), w()),
    ]


@pytest.mark.parametrize("dim", [3, 6])
@pytest.mark.parametrize("which", [0, 1, 2])
def test_task_zero_at_target_and_weight_scaling(dim, which):
    lay, tasks = _tasks(dim)
    task = tasks[which]
    ctx = _context(4, lay.n_u)
    states = RNG.normal(size=(4, lay.n_x))
    target = task.target(states, ctx)
    assert task.cost(target, states, ctx) == pytest.approx(0.0, abs=1e-20)
    part = target + RNG.normal(size=target.shape)
    c1 = task.cost(part, states, ctx)
    task.weight = 3.0 * task.weight
    assert task.cost(part, states, ctx) == pytest.approx(3.0 * c1, rel=1e-12)
    assert c1 > 0


@pytest.mark.parametrize("dim", [3, 6])
def test_task_targets_are_the_paper_terms(dim):
    lay, (imp, cpl, frc) = _tasks(dim)
    ctx = _context(1, lay.n_u)
    x = RNG.normal(size=lay.n_x)
    e = x.reshape(2, 2 * dim)[:, :dim]
    ed = x.reshape(2, 2 * dim)[:, dim:]
    w = ctx.acceleration_ref[0].reshape(2, dim) - imp.stiffness * e - imp.damping * ed
    np.testing.assert_allclose(imp.target(x[None], ctx)[0], w.reshape(-1), atol=1e-12)
    rel = (e[0] - e[1], ed[0] - ed[1])
    pull = cpl.stiffness * rel[0] + cpl.damping * rel[1]
    np.testing.assert_allclose(
        cpl.target(x[None], ctx)[0], np.concatenate([-pull, pull]), atol=1e-12
    )
    f, fd = ctx.force[0], ctx.desired_force[0]
    s = -f + frc.force_gain.reshape(-1) * (f - fd)
    np.testing.assert_allclose(frc.target(x[None], ctx)[0], s, atol=1e-12)


@pytest.mark.parametrize("dim", [3, 6])
def test_elimination_of_w_v_s(dim):
    """min over (w, v, s) of the four-term cost is ||u - u*||^2_Qeq (mpic.md)."""
    lay, tasks = _tasks(dim)
    qu = RNG.uniform(0.5, 2.0, size=lay.n_u)
    ctx = _context(1, lay.n_u)
    x = RNG.normal(size=(1, lay.n_x))
    u = RNG.normal(size=lay.n_u)
    targets = [t.target(x, ctx)[0] for t in tasks]
    # Per component the minimisation is a tiny linear least-squares problem in (w, v, s).
    best = 0.0
    for c in range(lay.n_u):
        q = [t.weight_vector[c] for t in tasks]
        a = np.array(
            [
                [math.sqrt(q[0]), 0, 0],
                [0, math.sqrt(q[1]), 0],
                [0, 0, math.sqrt(q[2])],
                [math.sqrt(qu[c])] * 3,
            ]
        )
        b = np.array(
            [math.sqrt(q[i]) * targets[i][c] for i in range(3)] + [math.sqrt(qu[c]) * u[c]]
        )
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)
        best += float(np.sum((a @ sol - b) ** 2))
    qeq = equivalent_weight(tasks, qu)
    ustar = impedance_law(tasks, x, ctx)[0]
    assert best == pytest.approx(float(np.sum(qeq * (u - ustar) ** 2)), rel=1e-10)


def test_task_validation():
    lay = StackLayout(3)
    with pytest.raises(InputError):
        ImpedanceTask(lay, -1.0, 1.0)
    with pytest.raises(InputError):
        ImpedanceTask(lay, 1.0, 1.0, weight=0.0)
    with pytest.raises(InputError):
        CouplingTask(lay, 1.0, 1.0, matrix=np.ones((3, 5)))
    with pytest.raises(InputError):
        StackLayout(4)


# ----------------------------------------------------------------------------- prediction
@pytest.mark.parametrize("dim,blocks", [(3, None), (6, 5), (3, (2, 3, 5))])
def test_prediction_matches_rollout(dim, blocks):
    """The condensed closed-loop prediction equals a step-by-step rollout of the model."""
    n, dt = 10, 0.01
    mpic = MPIC(MPICParams(dim=dim, horizon=n, dt=dt, move_blocks=blocks, force_gain=0.3))
    state = RNG.normal(scale=0.05, size=(2, 2 * dim))
    force = RNG.normal(scale=3.0, size=(2, dim))
    ref = ReferenceWindow(RNG.normal(size=(n + 1, 2, dim)), RNG.normal(size=(n, 2, dim)))
    mpic.step(0.0, state, force, ref)
    x = RNG.normal(size=mpic.problem.n)
    plan = mpic.predict(x)
    a1, b1 = double_integrator(dim, dt)
    a, b = np.kron(np.eye(2), a1), np.kron(np.eye(2), b1)
    xk = state.reshape(-1)
    f = force.reshape(-1)
    for k in range(n):
        u = plan.inputs[k].reshape(-1)
        np.testing.assert_allclose(plan.states[k].reshape(-1), xk, atol=1e-12)
        # u_k is the impedance law at the predicted state plus the (blocked) delta_k
        law = mpic.impedance_law(xk.reshape(2, 2 * dim), force, ref.acceleration[k])
        assert np.max(np.abs(u - law.reshape(-1))) > 0  # delta is not zero
        xk = a @ xk + b @ (u - ref.acceleration[k].reshape(-1) + f)
    np.testing.assert_allclose(plan.states[n].reshape(-1), xk, atol=1e-12)


# ----------------------------------------------------------------------------- explicit QP
def _explicit_four_block(params, state, force, ref, desired=None):
    """Solve the paper's cost (eq. cost_function) with all four variable blocks (u, w, v, s)
    per step and hard bounds, built here independently of the MPIC's condensing."""
    m, n, dt = params.dim, params.horizon, params.dt
    n_u, n_x = 2 * m, 4 * m
    kp, kd = params.arm("stiffness").reshape(-1), params.arm("damping").reshape(-1)
    kf = params.arm("force_gain").reshape(-1)
    mass = params.arm("mass").reshape(-1)
    qi, qc, qf, qu = (
        params.arm(k).reshape(-1)
        for k in ("weight_impedance", "weight_coupling", "weight_force", "weight_split")
    )
    # gains on the stacked state X = [e_l, ed_l, e_r, ed_r]
    sel_e = np.zeros((n_u, n_x))
    sel_v = np.zeros((n_u, n_x))
    for arm in range(2):
        for i in range(m):
            sel_e[arm * m + i, 2 * arm * m + i] = 1.0
            sel_v[arm * m + i, 2 * arm * m + m + i] = 1.0
    g_i = np.diag(kp) @ sel_e + np.diag(kd) @ sel_v
    cm = np.hstack([np.eye(m), -np.eye(m)])
    g_c = (
        cm.T @ (params.coupling_stiffness * cm) @ sel_e
        + cm.T @ (params.coupling_damping * cm) @ sel_v
    )
    f = force.reshape(-1) / mass
    fd = np.zeros(n_u) if desired is None else desired.reshape(-1) / mass
    a1, b1 = double_integrator(m, dt)
    a, b = np.kron(np.eye(2), a1), np.kron(np.eye(2), b1)
    x0 = state.reshape(-1)
    acc = ref.acceleration[:n].reshape(n, n_u)
    # X_k = phi_k x0 + sum_j gam_kj (u_j - a_ref_j + f)   (open loop), k = 0..N
    phi = [np.linalg.matrix_power(a, k) for k in range(n + 1)]
    nz = 4 * n * n_u  # variables [U, W, V, S]

    def state_map(k):
        """(constant, matrix over z) of X_k."""
        mat = np.zeros((n_x, nz))
        const = phi[k] @ x0
        for j in range(k):
            blk = phi[k - 1 - j] @ b
            mat[:, j * n_u : (j + 1) * n_u] = blk
            const = const + blk @ (f - acc[j])
        return const, mat

    def var(block, k):
        mat = np.zeros((n_u, nz))
        mat[:, block * n * n_u + k * n_u : block * n * n_u + (k + 1) * n_u] = np.eye(n_u)
        return mat

    hess = np.zeros((nz, nz))
    grad = np.zeros(nz)

    def add(mat, const, weight):
        nonlocal hess, grad
        hess += 2.0 * mat.T @ (weight[:, None] * mat)
        grad += 2.0 * mat.T @ (weight * const)

    rows, lo, hi = [], [], []
    for k in range(n):
        cx, mx = state_map(k)
        add(var(1, k) + g_i @ mx, -acc[k] + g_i @ cx, qi)  # ||w + K_I X - a_ref||
        add(var(2, k) + g_c @ mx, g_c @ cx, qc)  # ||v + C^T K_C C X||
        add(var(3, k), f - kf * (f - fd), qf)  # ||s + F_e - K_F F~||
        add(var(0, k) - var(1, k) - var(2, k) - var(3, k), np.zeros(n_u), qu)
        rows.append(var(0, k))
        lim = params.arm("input_limit").reshape(-1)
        lo.append(-lim)
        hi.append(lim)
    vlim = params.arm("velocity_limit").reshape(-1)
    tube = params.arm("tube").reshape(-1)
    for k in range(1, n + 1):
        cx, mx = state_map(k)
        vr = ref.velocity[k].reshape(-1)
        rows += [sel_v @ mx, sel_e @ mx]
        lo += [-vlim - vr - sel_v @ cx, -tube - sel_e @ cx]
        hi += [vlim - vr - sel_v @ cx, tube - sel_e @ cx]
    c = np.vstack(rows)
    lo, hi = np.concatenate(lo), np.concatenate(hi)
    norm = np.linalg.norm(c, axis=1)
    c, lo, hi = c / norm[:, None], lo / norm, hi / norm
    solver = DaqpSolver(
        QPProblem(hess, grad, c, lo, hi, np.full(nz, -np.inf), np.full(nz, np.inf)),
        QPSettings(eps_abs=1e-12),
    )
    res = solver.solve()
    assert res.status is SolveStatus.SOLVED
    z = res.x
    slack = np.minimum(hi - c @ z, c @ z - lo)
    return z[: n * n_u].reshape(n, 2, m), int(np.sum(slack < 1e-9))


def _constrained_case(dim):
    """A feasible step (dt = 10 ms, N = 8) where input and velocity bounds bind."""
    n, dt = 8, 0.01
    params = MPICParams(
        dim=dim,
        horizon=n,
        dt=dt,
        move_blocks=None,
        state_check="all",
        min_sensitivity=0.0,
        constraint_mode="hard",
        input_limit=12.0,
        velocity_limit=0.4,
        tube=0.012,
        force_gain=0.5,
        coupling_stiffness=150.0,
        coupling_damping=20.0,
        weight_impedance=RNG.uniform(0.5, 2, size=(2, dim)),
        weight_coupling=RNG.uniform(0.5, 2, size=dim),
        weight_force=1.5,
        weight_split=0.7,
    )
    state = np.zeros((2, 2 * dim))
    state[0, :3] = [-0.01, -0.005, 0.0]
    state[0, dim : dim + 3] = [0.0, -0.25, 0.0]
    state[1, :3] = [0.0, 0.003, 0.008]
    state[1, dim : dim + 3] = [-0.1, 0.0, 0.3]
    force = np.zeros((2, dim))
    force[0, 0] = 3.0
    vel = np.zeros((n + 1, 2, dim))
    vel[:, :, 0] = 0.38  # the reference runs close to the velocity limit
    acc = np.zeros((n, 2, dim))
    acc[:, :, 1] = 0.2
    return params, state, force, ReferenceWindow(vel, acc)


@pytest.mark.parametrize("dim", [3, 6])
@pytest.mark.parametrize("solver", ["daqp", "proxsuite"])
def test_explicit_four_block_qp_equals_eliminated_form(dim, solver):
    params, state, force, ref = _constrained_case(dim)
    params = dataclasses.replace(
        params,
        solver=solver,
        qp=QPSettings(eps_abs=1e-12, duality_gap=1e-13, working_set=None),
    )
    u_explicit, n_active = _explicit_four_block(params, state, force, ref)
    assert n_active >= 2  # the bounds bind
    mpic = MPIC(params)
    res = mpic.step(0.0, state, force, ref, with_plan=True)
    assert res.status is SolveStatus.SOLVED
    assert res.active_bounds.any
    np.testing.assert_allclose(res.plan.inputs, u_explicit, atol=1e-8)
    np.testing.assert_allclose(res.u, u_explicit[0], atol=1e-8)
    assert np.max(np.abs(res.u - res.u_impedance)) > 1e-3  # the MPC changed the law


@pytest.mark.parametrize("dim", [3, 6])
def test_soft_constraints_equal_hard_when_feasible(dim):
    params, state, force, ref = _constrained_case(dim)
    qp = QPSettings(eps_abs=1e-12, working_set=None)
    hard = MPIC(dataclasses.replace(params, solver="daqp", qp=qp))
    soft = MPIC(
        dataclasses.replace(params, solver="daqp", qp=qp, constraint_mode="soft", soft_penalty=1e3)
    )
    r_hard = hard.step(0.0, state, force, ref)
    r_soft = soft.step(0.0, state, force, ref)
    assert r_soft.active_bounds.violation == pytest.approx(0.0, abs=1e-10)
    np.testing.assert_allclose(r_soft.u, r_hard.u, atol=1e-8)


@pytest.mark.parametrize("horizon", [1, 5, 20])
@pytest.mark.parametrize("scalar_weights", [True, False])
def test_no_active_bound_reproduces_impedance_law(horizon, scalar_weights):
    """mpic.md finding: without a binding bound the MPC is the impedance law, for any N."""
    dim = 3
    w = (lambda: 2.0) if scalar_weights else (lambda: RNG.uniform(0.2, 5.0, size=(2, dim)))
    params = MPICParams(
        dim=dim,
        horizon=horizon,
        dt=0.01,
        move_blocks=None,
        state_check="all",
        min_sensitivity=0.0,
        constraint_mode="hard",
        input_limit=1e3,
        velocity_limit=1e2,
        tube=1e2,
        force_gain=0.4,
        weight_impedance=w(),
        weight_coupling=w(),
        weight_force=w(),
        weight_split=w(),
        fast_paths=False,
        solver="proxsuite",
        qp=QPSettings(eps_abs=1e-12, working_set=None),
    )
    state = RNG.normal(scale=0.02, size=(2, 2 * dim))
    force = RNG.normal(scale=2.0, size=(2, dim))
    ref = ReferenceWindow(
        RNG.normal(size=(horizon + 1, 2, dim)), RNG.normal(size=(horizon, 2, dim))
    )
    mpic = MPIC(params)
    res = mpic.step(0.0, state, force, ref, with_plan=True)
    assert res.status is SolveStatus.SOLVED  # the QP was solved, not skipped
    assert not res.active_bounds.any
    np.testing.assert_allclose(res.u, res.u_impedance, atol=1e-9)
    # and the explicit four-block problem (no bound binds) gives the impedance-law rollout
    u_explicit, n_active = _explicit_four_block(params, state, force, ref)
    assert n_active == 0
    for k in range(horizon):
        law = mpic.impedance_law(res.plan.states[k], force, ref.acceleration[k])
        np.testing.assert_allclose(u_explicit[k], law, atol=1e-8)


def test_closed_form_solver_is_the_impedance_law():
    params, state, force, ref = _constrained_case(3)
    res = MPIC(dataclasses.replace(params, solver="closed_form")).step(0.0, state, force, ref)
    np.testing.assert_allclose(res.u, res.u_impedance, atol=0)
    assert np.max(np.abs(res.u)) > params.input_limit  # bounds are ignored


# ----------------------------------------------------------------------------- closed loop
def test_closed_loop_bounds_bind_and_hold(bounded_run):
    mpic, run = bounded_run
    results = run["results"]
    statuses = {r.status for r in results}
    assert SolveStatus.SOLVED in statuses and SolveStatus.UNCONSTRAINED in statuses
    assert sum(bool(np.any(r.active_bounds.input_now)) for r in results) > 10
    assert sum(r.active_bounds.tube > 0 for r in results) > 10
    assert sum(r.active_bounds.velocity > 0 for r in results) > 10
    assert np.all(np.abs(run["u"]) <= 30.0 + 1e-9)
    # the pushed arm stays near the tube (soft: small violation), 6 cm without the MPC
    assert np.max(np.abs(run["errors"][:, 0, :3])) < 0.02 * 1.5
    assert mpic.stats.steps == len(results)
    assert mpic.stats.qp_solves == sum(
        r.status in (SolveStatus.SOLVED, SolveStatus.OVER_TIME) for r in results
    )


def test_proxsuite_matches_daqp_on_closed_loop_qps(bounded_run):
    mpic, run = bounded_run
    problems = run["problems"]
    assert len(problems) > 50
    daqp = make_solver("daqp", problems[0][0], QPSettings(eps_abs=1e-10))
    worst = 0.0
    for prob, x_px, _ in problems:
        r = daqp.solve(l=prob.l, u=prob.u, lb=prob.lb, ub=prob.ub)
        assert r.status is SolveStatus.SOLVED
        u_px = mpic.command_from_solution(x_px)
        u_dq = mpic.command_from_solution(r.x)
        worst = max(worst, float(np.max(np.abs(u_px - u_dq))))
    # every answer is a certified KKT point (the previous active set, the active-set search
    # or ProxSuite's active set), as exact as DAQP's
    assert worst < 1e-8
    assert all(r.status.ok for _, _, r in problems)


def test_working_set_matches_full_rows(bounded_run):
    _, run = bounded_run
    problems = [p for p, _, _ in run["problems"][::5]]
    settings = QPSettings(eps_abs=1e-9, working_set=8)
    ws = make_solver("proxsuite", problems[0], settings)
    assert isinstance(ws, WorkingSetSolver)
    full = ProxsuiteSolver(problems[0], QPSettings(eps_abs=1e-9))
    for prob in problems:
        a = ws.solve(l=prob.l, u=prob.u, lb=prob.lb, ub=prob.ub)
        b = full.solve(l=prob.l, u=prob.u, lb=prob.lb, ub=prob.ub)
        assert a.status.ok and b.status.ok
        assert prob.violation(a.x) < 1e-7
        np.testing.assert_allclose(a.x, b.x, atol=1e-6)
    assert max(r.passes for r in ws.records) >= 1


@pytest.mark.parametrize("dim", [3, 6])
def test_tracks_min_jerk_with_step_disturbance(dim):
    """K_F = 0: the measured push is rejected; the error stays sub-millimetre."""
    params = MPICParams(dim=dim, horizon=20, dt=1e-3, force_gain=0.0, input_limit=60.0)
    push = np.zeros((2, dim))
    push[0, :3] = [25.0, -10.0, 5.0]
    push[1, 2] = -15.0
    mpic = MPIC(params)
    run = closed_loop(mpic, 1.5, displacement(dim), force=push)
    err = run["errors"]
    assert np.max(np.abs(err)) < 1e-3
    assert np.max(np.abs(err[-1])) < 1e-5
    assert mpic.stats.fallbacks == 0


@pytest.mark.parametrize("dim", [3, 6])
def test_compliant_push_settles_at_impedance_offset(dim):
    """K_F = 1, no bounds: the push displaces the arm by F / (K_I + K_C) along the push."""
    params = MPICParams(dim=dim, horizon=10, dt=1e-3, force_gain=1.0, coupling=False)
    push = np.zeros((2, dim))
    push[0, 0] = 20.0
    run = closed_loop(MPIC(params), 1.2, np.zeros((2, dim)), force=push, force_window=(0.0, 10.0))
    assert run["errors"][-1, 0, 0] == pytest.approx(20.0 / 400.0, rel=1e-3)


def test_coupling_reduces_relative_error():
    """Position case, dt = 10 ms, N = 20, step push on the left arm only."""
    push = np.array([[20.0, -8.0, 5.0], [0.0, 0.0, 0.0]])
    worst = {}
    for coupling in (True, False):
        params = MPICParams(
            dim=3,
            horizon=20,
            dt=0.01,
            force_gain=1.0,
            coupling=coupling,
            stiffness=400.0,
            damping=40.0,
            coupling_stiffness=800.0,
            coupling_damping=80.0,
        )
        run = closed_loop(MPIC(params), 1.0, np.zeros((2, 3)), force=push, force_window=(0.1, 0.6))
        rel = run["errors"][:, 0] - run["errors"][:, 1]
        worst[coupling] = float(np.max(np.linalg.norm(rel, axis=1)))
    assert worst[False] >= 3.0 * worst[True]


# ----------------------------------------------------------------------------- fallback
def _binding_state(dim=6):
    state = np.zeros((2, 2 * dim))
    state[0, 0] = 0.019
    state[0, dim] = 0.9  # beyond the velocity limit, heading out of the tube
    return state


@pytest.mark.parametrize("solver", ["proxsuite", "daqp"])
def test_fallback_on_iteration_limit(solver):
    """Without a previous plan the fallback is the clipped impedance law, never u = 0."""
    params = bounded_params(solver=solver, qp=QPSettings(max_iter=1, working_set=32))
    mpic = MPIC(params)
    res = mpic.step(0.0, _binding_state(), PUSH6)
    assert res.status is SolveStatus.MAX_ITER_REACHED
    assert res.fallback and res.fallback_command == "clipped_law"
    np.testing.assert_array_equal(res.u, np.clip(res.u_impedance, -30.0, 30.0))
    assert np.any(res.u != 0.0)
    assert mpic.stats.fallbacks == 1 and mpic.log[-1].fallback
    assert mpic.stats.fallback_causes == {"max_iter_reached": 1}
    assert mpic.stats.fallback_commands == {"clipped_law": 1}


@pytest.mark.parametrize("solver", ["proxsuite", "daqp"])
def test_fallback_shifts_the_previous_plan(solver):
    """A failed step one prediction step after a solved one, at the predicted state, returns
    the plan's predicted input u_1 (the shifted plan closed at the current state); N steps
    later the plan is used up and the clipped law is returned."""
    lim = 100.0  # binds at k = 0 on the left arm, leaves the right arm's plan inside the box
    qp = QPSettings(eps_abs=1e-10, working_set=32)
    mpic = MPIC(bounded_params(input_limit=lim, solver=solver, qp=qp))
    dt = mpic.params.dt
    res0 = mpic.step(0.0, _binding_state(), PUSH6, with_plan=True)
    assert res0.status is SolveStatus.SOLVED and res0.active_bounds.any
    plan = res0.plan
    res1 = mpic.step(dt, plan.states[1], PUSH6, fail=SolveStatus.INJECTED_TIMEOUT)
    assert res1.fallback and res1.fallback_command == "shifted_plan"
    # the command is always clipped to the input box (the predicted inputs are soft rows)
    want = np.clip(plan.inputs[1], -lim, lim)
    np.testing.assert_allclose(res1.u, want, atol=1e-9)
    # ... and here differs from the clipped law, so the test tells the two apart
    assert np.max(np.abs(want - np.clip(res1.u_impedance, -lim, lim))) > 1e-3
    late = mpic.step(mpic.horizon * dt, plan.states[1], PUSH6, fail=SolveStatus.OVER_TIME)
    assert late.fallback_command == "clipped_law"
    np.testing.assert_array_equal(late.u, np.clip(late.u_impedance, -lim, lim))
    assert mpic.stats.fallback_causes == {"injected_timeout": 1, "over_time": 1}
    with pytest.raises(InputError, match="failure status"):
        mpic.step(0.0, plan.states[1], fail=SolveStatus.SOLVED)


def test_fallback_on_time_budget():
    mpic = MPIC(bounded_params(time_budget_s=0.0))
    res = mpic.step(0.0, _binding_state(), PUSH6)
    assert res.status is SolveStatus.OVER_TIME and res.fallback
    assert mpic.stats.over_time == 1 and mpic.stats.fallbacks == 1
    # no QP, no budget: the impedance law at rest is not a fallback
    res = mpic.step(0.001, np.zeros((2, 12)))
    assert res.status is SolveStatus.UNCONSTRAINED and not res.fallback
    assert mpic.stats.fallbacks == 1


def test_saturated_fast_path_is_the_qp_optimum():
    """Only the box on u_0 binds: the clipped law is returned without a QP and equals it."""
    dim = 3
    common = dict(
        dim=dim,
        horizon=5,
        dt=0.05,
        move_blocks=None,
        coupling=False,
        input_limit=5.0,
        velocity_limit=5.0,
        tube=1.0,
    )
    state = np.zeros((2, 2 * dim))
    state[0, dim] = 0.25  # u*_0 = -10, beyond the limit; u*_1 is back inside
    fast = MPIC(MPICParams(**common)).step(0.0, state)
    slow = MPIC(MPICParams(**common, fast_paths=False, qp=QPSettings(eps_abs=1e-11))).step(
        0.0, state
    )
    assert fast.status is SolveStatus.SATURATED and slow.status is SolveStatus.SOLVED
    assert fast.active_bounds.input_now[0, 0] == -1
    assert fast.u[0, 0] == pytest.approx(-5.0)
    np.testing.assert_allclose(fast.u, slow.u, atol=1e-8)


def test_qp_problem_validation():
    h = np.eye(2)
    with pytest.raises(InputError):
        QPProblem(
            h, np.zeros(3), np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(2), np.zeros(2)
        )
    with pytest.raises(InputError):
        make_solver(
            "nope",
            QPProblem(
                h, np.zeros(2), np.zeros((0, 2)), np.zeros(0), np.zeros(0), -np.ones(2), np.ones(2)
            ),
        )
    with pytest.raises(InputError):
        QPSettings(max_iter=0)


# ----------------------------------------------------------------------------- task stack
def test_paper_tasks_are_the_default_stack():
    """MPIC(params) and MPIC(params, tasks=paper_tasks(params)) are the same controller."""
    params = bounded_params()
    a, b = MPIC(params), MPIC(params, tasks=paper_tasks(params))
    assert [t.name for t in a.tasks] == ["impedance", "coupling", "force"]
    state = _binding_state()
    ra, rb = a.step(0.0, state, PUSH6), b.step(0.0, state, PUSH6)
    np.testing.assert_array_equal(ra.u, rb.u)
    np.testing.assert_array_equal(a.gain, b.gain)


def test_tasks_must_fit_the_layout():
    with pytest.raises(InputError, match="MPCTask"):
        MPIC(MPICParams(dim=6), tasks=[ImpedanceTask(StackLayout(3), 1.0, 1.0)])
    with pytest.raises(InputError, match="at least one"):
        MPIC(MPICParams(dim=6), tasks=[])


def test_schema_and_simulation_share_the_gains():
    """One set of co-carrying gains: the scenario schema's and the simulation's defaults."""
    from ergotasks.control.mpic import COCARRY_GAINS
    from ergotasks.scenario.schema import GainsSpec
    from ergotasks.sim import default_mpic_params

    gains, params = GainsSpec(), default_mpic_params()
    for name, value in COCARRY_GAINS.items():
        assert getattr(gains, name) == value, name
        np.testing.assert_array_equal(getattr(params, name), value)
    assert MPICParams().coupling_stiffness == COCARRY_GAINS["coupling_stiffness"]


class _ConstantPush(MPCTask):
    """A task the package does not know: ask the left arm for a constant acceleration a."""

    name = "constant_push"

    def __init__(self, layout, a):
        super().__init__(layout, 1.0)
        self._a = np.zeros(layout.n_u)
        self._a[0] = a

    def gain(self):
        return np.zeros((self.layout.n_u, self.layout.n_x))

    def offset(self, context):
        return np.broadcast_to(self._a, context.acceleration_ref.shape)


def test_unknown_task_acts_in_the_closed_loop():
    """A user task (defined here) enters the law and the MPC: the arm settles at a / K_p."""
    params = MPICParams(dim=3, horizon=10, dt=1e-3, coupling=False, input_limit=60.0)
    mpic = MPIC(params, tasks=[*paper_tasks(params), _ConstantPush(StackLayout(3), 2.0)])
    run = closed_loop(mpic, 1.0, np.zeros((2, 3)))
    # impedance 400 1/s^2, 40 1/s: critically damped at 20 rad/s, e^-20 after 1 s
    assert run["errors"][-1, 0, 0] == pytest.approx(2.0 / 400.0, rel=1e-6)
    assert np.max(np.abs(run["errors"][-1, 1])) < 1e-12


def test_example_object_orientation_task():
    """examples/custom_mpc_task.py: the object settles at K_o theta / (K_p + K_o)."""
    import runpy
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "custom_mpc_task.py"
    out = runpy.run_path(str(path))["main"]()
    # slowest pole of the overdamped object mode ~ -11.7 1/s: e^-11.7 ~ 1e-5 after 1 s
    np.testing.assert_allclose(out["with"], out["expected"], rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(out["without"], 0.0, atol=1e-12)


@pytest.mark.parametrize("kf", [1.0, 0.5])
@pytest.mark.parametrize("inertia", [1.0, 2.5])
def test_force_gain_sets_the_apparent_stiffness(kf, inertia):
    """A plant of inertia Lambda (not the nominal mass 1 kg): with f_e = F / Lambda given as
    force_acceleration, a constant push F settles at K_F F / (m K_p) whatever Lambda."""
    params = MPICParams(dim=3, horizon=5, dt=0.01, coupling=False, force_gain=kf)
    mpic = MPIC(params)
    force = np.array([[10.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    x = np.zeros((2, 6))
    dt = 1e-3
    for i in range(1500):
        res = mpic.step(i * dt, x, force=force, force_acceleration=force / inertia)
        x[:, 3:] += dt * (res.u + force / inertia)
        x[:, :3] += dt * x[:, 3:]
    # critically damped 20 rad/s mode: settled to 1e-9 relative after 1.5 s
    assert x[0, 0] == pytest.approx(kf * 10.0 / 400.0, rel=1e-6)


def _force_loop(mass, inertia, force_gain=1.0, delay=1, seconds=2.0, seed=0):
    """One hand (x only) of inertia Lambda holding a 3 kg box through a grasp spring, with a
    0.76 kg tool inside its wrist sensor; the human holds the box's far side (300 N/m,
    40 N s/m) and a 20 N push acts on the box from 0.2 s. The sensor reads the grasp force
    minus the tool's inertial force, ``delay`` steps late, with 0.1 N noise; the MPIC's law
    (co-carrying gains, x column) runs at 1 kHz. Returns (times, hand x, box x, statics)."""
    from ergotasks.control.mpic import COCARRY_GAINS

    g = COCARRY_GAINS
    params = MPICParams(
        dim=3,
        horizon=2,
        dt=1e-3,
        coupling=False,
        stiffness=g["stiffness"][:3],
        damping=g["damping"][:3],
        force_gain=force_gain,
        mass=mass,
    )
    mpic = MPIC(params)
    rng = np.random.default_rng(seed)
    dt = 1e-3
    n = int(round(seconds / dt))
    m_tool, k_g, c_g, m_box, k_h, c_h, push = 0.76, 1.1e4, 60.0, 3.0, 300.0, 40.0, 20.0
    x = v = xb = vb = 0.0
    readings = [0.0] * (delay + 1)
    xs, xbs = np.empty(n), np.empty(n)
    zero = np.zeros(6)
    for i in range(n):
        f_meas = readings[0] + 0.1 * rng.standard_normal()
        wr = np.zeros(6)
        wr[0] = f_meas / mass
        fa = np.zeros(6)
        fa[0] = f_meas / inertia
        state = np.zeros(12)
        state[0], state[3] = x, v
        u = mpic.servo_law(state, zero, fa, wr, zero)[0]
        f_c = k_g * (xb - x) + c_g * (vb - v)  # grasp force on the hand
        a = (inertia * u + f_c) / (inertia + m_tool)
        f_s = f_c - m_tool * a  # what the sensor sees
        ab = (-f_c - k_h * xb - c_h * vb + (push if i * dt >= 0.2 else 0.0)) / m_box
        v += dt * a
        x += dt * v
        vb += dt * ab
        xb += dt * vb
        readings = readings[1:] + [f_s]
        xs[i], xbs[i] = x, xb
    # statics: x = K_F f_c / (m K_p), f_c = k_g (xb - x), push = f_c + k_h xb
    k_app = mass * g["stiffness"][0] / force_gain
    f_c = push * (1.0 / k_h) / (1.0 / k_h + 1.0 / k_app + 1.0 / k_g)
    return xs, xbs, (f_c / k_app, (push - f_c) / k_h)


@pytest.mark.parametrize("inertia", [6.0, 9.0, 12.0])
def test_force_feedback_default_is_stable_under_noise_and_delay(inertia):
    """COCARRY_GAINS' horizontal force feedback (K_F = 1, m = 6 kg) with a 1 ms delayed,
    noisy sensor and the tool's inertia in the reading, for the range of CURI's Cartesian
    inertia along x and y (6-9 kg at home, 12 kg margin): the hand settles where the gains
    say, x = K_F f / (m K_p). The noise moves it by ~0.1 N / 1200 N/m, under 0.1 mm
    against 15 mm of displacement, hence the 2 % tolerance."""
    xs, xbs, (x_hand, x_box) = _force_loop(6.0, inertia)
    assert np.all(np.isfinite(xs)) and np.max(np.abs(xs)) < 0.1
    assert np.mean(xs[-200:]) == pytest.approx(x_hand, rel=0.02)
    assert np.mean(xbs[-200:]) == pytest.approx(x_box, rel=0.02)
    assert 5e-3 < x_box < 0.1  # the 20 N push moves the box 5-100 mm (issue 13)


@pytest.mark.parametrize("delay", [1, 2])
def test_force_feedback_with_a_light_apparent_mass_diverges(delay):
    """The same loop with an apparent mass below the tool's inertia inside the sensor
    (0.5 kg: loop gain K_F m_tool / m = 1.5 > 1) diverges: the test can fail. (In this
    single-hand model 0.6 kg is still stable; in MuJoCo, where both hands feed back the
    same squeeze, 1 kg and 3 kg were not: COCARRY_GAINS' comment.)"""
    xs, _, _ = _force_loop(0.5, 6.0, delay=delay, seconds=1.0)
    assert not (np.all(np.isfinite(xs)) and np.max(np.abs(xs)) < 0.1)


# ----------------------------------------------------------------------------- one-product tick
class _General(MPCTask):
    """A paper task behind a general offset (no OffsetCoefficients): the MPIC then sums the
    offsets every step instead of folding them into one product."""

    def __init__(self, inner):
        super().__init__(inner.layout, inner.weight)
        self.name = f"general_{inner.name}"
        self._inner = inner

    def gain(self):
        return self._inner.gain()

    def offset(self, context):
        return np.array(self._inner.offset(context))


def _twin_mpics(**kw):
    params = bounded_params(**kw)
    fast = MPIC(params)
    general = MPIC(params, tasks=[_General(t) for t in paper_tasks(params)])
    return fast, general


@pytest.mark.parametrize("force_acceleration", [False, True])
def test_one_product_tick_equals_the_task_sum(force_acceleration):
    """The folded tick (one product) and the task-by-task step agree on every step of a
    closed loop in which bounds bind and release: status, command, law, plan, QP."""
    fast, general = _twin_mpics()
    assert fast._w_fast is not None and general._w_fast is None
    m, dt = 6, fast.params.dt
    disp = displacement(m)
    pos, vel = np.zeros((2, m)), np.zeros((2, m))

    def reference(times):
        _, v, a = min_jerk(times, 1.0, disp)
        return ReferenceWindow(v, a)

    statuses = set()
    for i in range(700):
        t = i * dt
        pr, vr, _ = min_jerk([t], 1.0, disp)
        state = np.concatenate([pos - pr[0], vel - vr[0]], axis=1)
        f = PUSH6 if 0.5 <= t < 0.6 else np.zeros((2, m))
        fd = np.full((2, m), 0.5)
        fa = 0.9 * f if force_acceleration else None
        a = fast.step(t, state, f, reference, desired_force=fd, force_acceleration=fa)
        b = general.step(t, state, f, reference, desired_force=fd, force_acceleration=fa)
        assert a.status is b.status
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.u_impedance, b.u_impedance, rtol=0, atol=1e-9)
        statuses.add(a.status)
        if i % 50 == 0:
            pa, pb = fast.predict(), general.predict()
            np.testing.assert_allclose(pa.states, pb.states, rtol=0, atol=1e-12)
            np.testing.assert_allclose(fast.last_problem().u, general.last_problem().u, atol=1e-9)
            x = np.concatenate([[0.0], np.full(fast.problem.n - 1, 0.01)])
            np.testing.assert_allclose(
                fast.command_from_solution(x), general.command_from_solution(x), atol=1e-9
            )
        servo = (state.reshape(-1), RNG.normal(size=12), RNG.normal(size=12), f.reshape(-1), fd)
        servo = (*servo[:4], fd.reshape(-1))
        np.testing.assert_allclose(
            fast.servo_law(*servo), general.servo_law(*servo), rtol=0, atol=1e-9
        )
        u = np.zeros((2, m)) if a.fallback else a.u
        acc = u + f
        pos = pos + dt * vel + 0.5 * dt * dt * acc
        vel = vel + dt * acc
    assert {SolveStatus.UNCONSTRAINED, SolveStatus.SOLVED} <= statuses
    assert fast.stats.unconstrained == general.stats.unconstrained > 100


@pytest.mark.parametrize(
    "bad",
    [
        dict(state=np.full((2, 12), np.inf)),
        dict(force=np.array([[np.nan] * 6, [0.0] * 6])),
        dict(desired_force=np.full((2, 6), np.inf)),
        dict(force_acceleration=np.full((2, 6), np.nan)),
        dict(reference="nan"),
        dict(state=np.zeros((12, 2))),
        dict(force=np.zeros((6, 2))),
    ],
)
def test_one_product_tick_rejects_bad_inputs(bad):
    """The one-product tick hands malformed or non-finite inputs to the full step, which
    names them; no silently wrong command."""
    mpic = MPIC(bounded_params())
    n = mpic.horizon
    kw = dict(state=np.zeros((2, 12)), force=None, desired_force=None, force_acceleration=None)
    ref = ReferenceWindow(np.zeros((n + 1, 2, 6)), np.zeros((n, 2, 6)))
    if bad.pop("reference", None):
        vel = np.zeros((n + 1, 2, 6))
        vel[n, 1, 4] = np.nan  # the last sample of one component only
        ref = ReferenceWindow(vel, np.zeros((n, 2, 6)))
    kw.update(bad)
    state = kw.pop("state")
    with pytest.raises(InputError):
        mpic.step(0.0, state, reference=ref, **kw)
    assert mpic.step(0.0, np.zeros((2, 12))).status is SolveStatus.UNCONSTRAINED


def test_offset_coefficients_must_fit_the_layout():
    class Bad(ImpedanceTask):
        def offset_coefficients(self):
            c = super().offset_coefficients()
            return c._replace(constant=np.ones(5))

    lay = StackLayout(3)
    with pytest.raises(InputError, match="offset_coefficients"):
        MPIC(MPICParams(dim=3), tasks=[Bad(lay, 100.0, 20.0)])


def test_plan_after_a_one_product_tick_ignores_later_changes_to_the_inputs():
    """predict() after an unconstrained tick is computed from the tick's own copy of the
    inputs: the caller reusing its arrays does not change it."""
    mpic = MPIC(bounded_params())
    n = mpic.horizon
    state = np.full((2, 12), 1e-4)
    force = np.full((2, 6), 0.5)
    vel = np.full((n + 1, 2, 6), 0.01)
    ref = ReferenceWindow(vel, np.full((n, 2, 6), 0.1))
    assert mpic.step(0.0, state, force, ref).status is SolveStatus.UNCONSTRAINED
    expected = MPIC(bounded_params())
    expected.step(0.0, state.copy(), force.copy(), ReferenceWindow(vel.copy(), ref[1].copy()))
    state[:] = 1.0
    force[:] = 9.0
    vel[:] = 3.0
    np.testing.assert_allclose(mpic.predict().states, expected.predict().states, atol=1e-15)
    np.testing.assert_allclose(mpic.last_problem().u, expected.last_problem().u, atol=1e-15)
