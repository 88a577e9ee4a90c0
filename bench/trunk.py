"""Benchmark: the trunk posture problem (``optimize --trunk``), per state and per solve.

A synthetic flexed frame (no recording needed): a whole body near the shared recording's
skeleton, trunk flexed 36 deg, side-bent 11 deg and turned 4 deg, knees bent, the arms of a
carrying posture (as ``tests/test_posture_trunk.py``'s ``make_problem``).

Timed in this process:
  * one trunk state: :class:`TrunkState` at a new x, its trunk score, the exact cost and the
    step's QP (:func:`trunk_qp`), over ``--states`` points near x_init;
  * baseline: the arms-only eq. 8 of the same arms (:class:`PostureProblem`: state and exact
    cost at the same arm angles), the work a state of the arms' problem does;
  * one placo solve from x_init (both starts of :func:`solve_trunk`), ``--solves`` times.

Printed:
  RESULT trunk_state_ms <median wall time per trunk state> ms
  RESULT trunk_state_over_arms <trunk state / arms-only state> x
  RESULT trunk_solve_s <median placo solve> s
  RESULT trunk_solve_iterations <iterations of that solve>

Run: .venv/bin/python bench/trunk.py [--states N] [--solves N]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from ergotasks.human import trunk as tr
from ergotasks.human.torso import TorsoFrame
from ergotasks.posture import trunk as pt
from ergotasks.posture.problem import PostureProblem


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def flexed_frame() -> pt.TrunkPostureProblem:
    geometry = tr.BodyGeometry(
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
    q = np.zeros(tr.NQ)
    q[tr.JOINT_NAMES.index("pelvis_tilt")] = 0.05
    for side in ("left", "right"):
        q[tr.JOINT_NAMES.index(f"{side}_knee_flexion")] = 0.4
    q[[tr.JOINT_NAMES.index(n) for n in tr.TRUNK_JOINTS]] = np.radians([36.0, 11.0, 4.0])
    base = TorsoFrame(np.array([0.2, -0.1, 0.95]), _rz(0.3))
    body = pt.TrunkBody(geometry, q, base, TorsoFrame(np.array([0.01, 0.0, -0.02]), _rz(0.08)))
    model = geometry.human_model(0.3, 0.27)
    r_a, _ = body.arm_rotation_and_axes(body.theta_init)
    load = np.array([0.0, 0.0, 1.0])
    q_arms = np.array([0.5, 0.3, 0.2, -1.1, 0.6, 0.25, -0.1, -1.2])
    arms = PostureProblem(model, q_arms, load_direction=r_a.T @ base.rotation.T @ load)
    return pt.TrunkPostureProblem(arms, body, load)


def _median_ms(fun, points) -> float:
    times = []
    for x in points:
        t0 = time.perf_counter()
        fun(x)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=200)
    ap.add_argument("--solves", type=int, default=3)
    args = ap.parse_args()
    problem = flexed_frame()
    rng = np.random.default_rng(7)
    points = problem.q_init + rng.uniform(-0.05, 0.05, size=(args.states, problem.q_init.size))

    def trunk_state(x):
        st = pt.TrunkState(problem, x)
        problem._states.clear()
        problem._states[x.tobytes()] = st
        problem.cost(x)
        pt.trunk_qp(problem, st, 0.05)

    def arms_state(x):
        problem.arms.cost(x[:8].copy())

    trunk_ms = _median_ms(trunk_state, points)
    arms_ms = _median_ms(arms_state, points)
    print(f"trunk state {trunk_ms:.2f} ms, arms-only state {arms_ms:.3f} ms")
    solves, iters = [], []
    for _ in range(args.solves):
        p = flexed_frame()
        t0 = time.perf_counter()
        res = pt.solve_trunk(p, "placo")
        solves.append(time.perf_counter() - t0)
        iters.append(res.iterations)
        print(f"placo solve {solves[-1]:.2f} s, {res.iterations} iterations, {res.status}")
    print(f"RESULT trunk_state_ms {trunk_ms:.2f} ms")
    print(f"RESULT trunk_state_over_arms {trunk_ms / arms_ms:.1f} x")
    print(f"RESULT trunk_solve_s {float(np.median(solves)):.2f} s")
    print(f"RESULT trunk_solve_iterations {int(np.median(iters))}")


if __name__ == "__main__":
    main()
