"""QP back ends (ergotasks.control.qp) on random instances of the MPIC's QP family.

The family: a diagonal positive Hessian, unit-norm rows with upper bounds only (the soft MPIC
rows), a box on some variables, the bounds changing from solve to solve while H, g and C stay.
DAQP (a dual active-set method, exact at its optimum) is the cross-check; the ProxSuite back
end must agree with it to 1e-8 on every solve.
"""

from __future__ import annotations

import numpy as np
import pytest

from ergotasks.control.qp import (
    ActiveSetKKT,
    DaqpSolver,
    ProxsuiteSolver,
    QPProblem,
    QPSettings,
    make_solver,
)
from ergotasks.exceptions import InputError

N, M, NBOX = 13, 40, 6


def family(seed: int, active: bool, two_sided: bool = False) -> tuple[QPProblem, list]:
    """One random instance and 15 bound updates (l, u, lb, ub) drifting slowly.

    The point x_f is feasible for every update. ``active``: the unconstrained minimiser lies
    far outside, so rows and the box bind; otherwise all bounds are loose.
    """
    rng = np.random.default_rng(seed)
    h = np.diag(rng.uniform(0.2, 1.0, N))
    c = rng.normal(size=(M, N))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    x_f = rng.normal(scale=0.1, size=N)
    g = rng.normal(scale=3.0 if active else 0.01, size=N)
    slack0 = rng.uniform(0.0, 0.5, M) if active else rng.uniform(5.0, 6.0, M)
    updates = []
    for k in range(15):
        drift = 0.01 * k
        slack = slack0 + drift
        u = c @ x_f + slack
        lo = np.full(M, -np.inf)
        if two_sided:
            lo = c @ x_f - slack
            if active:
                lo[0] = u[0] = c[0] @ x_f  # an equality row
        width = 0.3 if active else 10.0
        lb = np.full(N, -np.inf)
        ub = np.full(N, np.inf)
        lb[:NBOX] = x_f[:NBOX] - width - drift
        ub[:NBOX] = x_f[:NBOX] + width
        updates.append((lo, u, lb, ub))
    lo, u, lb, ub = updates[0]
    return QPProblem(h, g, c, lo, u, lb, ub), updates


def kkt_residuals(p: QPProblem, x: np.ndarray) -> float:
    """Largest primal violation of x (rows and box)."""
    return p.violation(x)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("active", [True, False])
@pytest.mark.parametrize("two_sided", [False, True])
def test_proxsuite_agrees_with_daqp(seed, active, two_sided):
    prob, updates = family(seed, active, two_sided)
    px = make_solver("proxsuite", prob, QPSettings())
    dq = make_solver("daqp", prob, QPSettings(eps_abs=1e-12))
    n_active, warm = 0, 0
    for lo, u, lb, ub in updates:
        a = px.solve(l=lo, u=u, lb=lb, ub=ub)
        b = dq.solve(l=lo, u=u, lb=lb, ub=ub)
        assert a.status.ok and b.status.ok
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-8)
        p = px.problem
        assert kkt_residuals(p, a.x) < 1e-9
        cx = p.C @ b.x
        n_active += int(np.sum(p.u - cx < 1e-9) + np.sum(cx - p.l < 1e-9))
        n_active += int(np.sum(b.x - p.lb < 1e-9) + np.sum(p.ub - b.x < 1e-9))
        warm += a.warm_active_set
    if active:
        assert n_active > 0
    else:
        assert n_active == 0
    # the drift is slow: the previous active set is certified on some solves
    assert warm > 0


@pytest.mark.parametrize("seed", [0, 1])
def test_proxsuite_alone_agrees_with_daqp(seed):
    """Without the active-set certificate ProxSuite's own solution (eps_abs 1e-7, duality
    gap 1e-10) is what is returned; it agrees to its tolerance."""
    prob, updates = family(seed, True)
    px = make_solver("proxsuite", prob, QPSettings(active_set=False))
    dq = make_solver("daqp", prob, QPSettings(eps_abs=1e-12))
    for lo, u, lb, ub in updates:
        a = px.solve(l=lo, u=u, lb=lb, ub=ub)
        b = dq.solve(l=lo, u=u, lb=lb, ub=ub)
        assert a.status.ok and not a.warm_active_set
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-6)


def _active_set(p: QPProblem, x: np.ndarray, tol: float = 1e-9):
    """Active rows of [C; I] at x with their side (True: upper)."""
    fx = np.concatenate([p.C @ x, x])
    lo = np.concatenate([p.l, p.lb])
    hi = np.concatenate([p.u, p.ub])
    up = hi - fx < tol
    dn = (fx - lo < tol) & ~up
    act = np.flatnonzero(up | dn)
    return act, up[act]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_certificate_accepts_only_the_optimal_active_set(seed):
    prob, _ = family(seed, True)
    ref = DaqpSolver(prob, QPSettings(eps_abs=1e-12)).solve().x
    holder = make_solver("closed_form", prob, QPSettings())  # any solver holds the data
    kkt = ActiveSetKKT(holder)
    act, upper = _active_set(prob, ref)
    assert act.size >= 2
    x = kkt.certify(act, upper)
    assert x is not None
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-10)
    # one active bound left out: that bound is violated
    assert kkt.certify(act[1:], upper[1:]) is None
    # an inactive row forced onto its bound: its multiplier has the wrong sign
    fx = np.concatenate([prob.C @ ref, ref])
    slack = np.concatenate([prob.u, prob.ub]) - fx
    extra = int(np.flatnonzero(slack > 1e-3)[0])
    more = np.sort(np.append(act, extra))
    side = np.isin(more, act[upper]) | (more == extra)
    assert kkt.certify(more, side) is None
    # the unconstrained minimiser (empty set) is infeasible here
    assert kkt.certify(np.zeros(0, int), np.zeros(0, bool)) is None


@pytest.mark.parametrize("name", ["proxsuite", "daqp"])
def test_rows_may_change_count(name):
    """Extra inequality rows of changing count (e.g. joint limits that come and go)."""
    prob, updates = family(4, True)
    solver = make_solver(name, prob, QPSettings())
    lo, u, lb, ub = updates[1]
    solver.solve(l=lo, u=u, lb=lb, ub=ub)
    rng = np.random.default_rng(9)
    for extra in (5, 0, 12):
        rows = rng.normal(size=(extra, N))
        rows /= np.linalg.norm(rows, axis=1, keepdims=True)
        c = np.vstack([prob.C, rows])
        lo_c = np.concatenate([lo, np.full(extra, -np.inf)])
        u_c = np.concatenate([u, np.full(extra, 0.05)])
        a = solver.solve(C=c, l=lo_c, u=u_c, lb=lb, ub=ub)
        ref = DaqpSolver(QPProblem(prob.H, prob.g, c, lo_c, u_c, lb, ub), QPSettings(eps_abs=1e-12))
        b = ref.solve()
        assert a.status.ok and b.status.ok
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-8)
    assert solver.m == M + 12


def test_update_shape_errors():
    prob, _ = family(0, True)
    solver = ProxsuiteSolver(prob, QPSettings())
    with pytest.raises(InputError, match="pass l and u"):
        solver.solve(C=np.zeros((M + 1, N)))
    with pytest.raises(InputError, match="shape"):
        solver.solve(u=np.zeros(M - 1))
    with pytest.raises(InputError, match="cannot update"):
        solver.solve(H=np.eye(N))


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(kkt_tol=0.0),
        dict(active_set_eps=-1.0),
        dict(mu_in=-1.0),
        dict(active_set_changes=-1),
        dict(active_set_changes=1.5),
    ],
)
def test_settings_validation(kwargs):
    with pytest.raises(InputError):
        QPSettings(**kwargs)


def _is_kkt_point(p: QPProblem, x: np.ndarray, tol: float = 1e-9) -> bool:
    """KKT conditions checked from scratch: feasibility, and multipliers of the rows active at
    x (least squares on H x + g + F_a^T y = 0) with the right signs and a zero residual."""
    act, upper = _active_set(p, x, tol)
    f = np.vstack([p.C, np.eye(p.n)])[act]
    grad = p.H @ x + p.g
    y = np.linalg.lstsq(f.T, -grad, rcond=None)[0] if act.size else np.zeros(0)
    stationary = np.max(np.abs(grad + f.T @ y)) < 1e-7
    signs = np.all(np.where(upper, y, -y) >= -1e-7)
    return bool(p.violation(x) < tol and stationary and signs)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("guess", ["dropped", "extra", "both"])
def test_search_returns_only_the_optimum(seed, guess):
    """From the optimal active set with a bound left out, an inactive row forced on, or
    both (nearly as many active rows as variables here, so the search may give up): a point
    the search returns is a KKT point (checked here) equal to DAQP's."""
    prob, _ = family(seed, True)
    ref = DaqpSolver(prob, QPSettings(eps_abs=1e-12)).solve().x
    kkt = ActiveSetKKT(make_solver("closed_form", prob, QPSettings()))
    act, upper = _active_set(prob, ref)
    assert act.size >= 2
    fx = np.concatenate([prob.C @ ref, ref])
    slack = np.concatenate([prob.u, prob.ub]) - fx
    extra = int(np.flatnonzero(slack > 1e-3)[0])
    if guess in ("dropped", "both"):
        act, upper = act[1:], upper[1:]
    if guess in ("extra", "both"):
        act, upper = np.append(act, extra), np.append(upper, True)
    assert kkt.search(act, upper, 0) is None  # the guess itself is not optimal
    found = kkt.search(act, upper, 15)
    if found is not None:
        x, _, _, changes = found
        assert changes >= 1
        assert _is_kkt_point(prob, x)
        np.testing.assert_allclose(x, ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize("start", ["empty", "all", "half"])
def test_search_solves_a_box_projection(start):
    """min 1/2 |x - t|^2 s.t. lb <= x <= ub, C x <= u (C's rows slack at the answer): the
    optimum is clip(t, lb, ub); the search reaches it from any active set of the box."""
    rng = np.random.default_rng(7)
    n = 12
    t = rng.normal(scale=2.0, size=n)
    lb, ub = np.full(n, -1.0), np.full(n, 1.0)
    c = rng.normal(size=(5, n))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    u = np.full(5, 1e3)
    prob = QPProblem(np.eye(n), -t, c, np.full(5, -np.inf), u, lb, ub)
    kkt = ActiveSetKKT(make_solver("closed_form", prob, QPSettings()))
    box = 5 + np.arange(n)
    guesses = {
        "empty": (np.zeros(0, dtype=int), np.zeros(0, dtype=bool)),
        "all": (box, np.ones(n, dtype=bool)),
        "half": (box[::2], t[::2] < 0),  # every other bound, on the wrong side where t < 0
    }
    found = kkt.search(*guesses[start], 4)
    assert found is not None
    np.testing.assert_allclose(found[0], np.clip(t, lb, ub), rtol=0, atol=1e-12)
    assert kkt.search(*guesses[start], 0) is None


def test_proxsuite_back_end_follows_a_changing_active_set_without_proxsuite():
    """A bound update makes two more variables clip and releases one: the back end's
    active-set search answers (ProxSuite's workspace is not called) with the projection."""
    rng = np.random.default_rng(3)
    n = 10
    t = rng.normal(scale=2.0, size=n)
    c = rng.normal(size=(4, n))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    lb, ub = np.full(n, -1.0), np.full(n, 1.0)
    prob = QPProblem(np.eye(n), -t, c, np.full(4, -np.inf), np.full(4, 1e3), lb, ub)
    px = ProxsuiteSolver(prob, QPSettings())
    assert px.solve().status.ok
    calls = []
    original = px._update
    px._update = lambda *a, **k: (calls.append(1), original(*a, **k))[1]
    inside = np.flatnonzero((t > -0.8) & (t < 1.0))  # ub - 0.1 stays above lb
    clipped = np.flatnonzero(t > 1.0)
    assert inside.size >= 2 and clipped.size >= 1
    ub2 = ub.copy()
    ub2[inside[:2]] = t[inside[:2]] - 0.1
    ub2[clipped[0]] = t[clipped[0]] + 0.1
    res = px.solve(ub=ub2)
    assert res.status.ok and res.warm_active_set and res.iterations >= 1
    assert not calls
    np.testing.assert_allclose(res.x, np.clip(t, lb, ub2), rtol=0, atol=1e-12)
