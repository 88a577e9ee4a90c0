"""Benchmark of the bimanual MPIC: ProxSuite solve time per step beside DAQP on the same QPs.

Closed loop: both arms as unit-mass Cartesian double integrators (pose, 6 per arm), exact ZOH
at dt = 1 ms, tracking a 1 s minimum-jerk reference (0.4 m + 0.1 m, 0.5 rad) with a step push
on the left hand (25, -10, 5) N from 0.5 s to 0.8 s, compliant force feedback (K_F = 1), so the
input box (30 m/s^2), the velocity limits (0.8 m/s, 1 rad/s) and the 2 cm tube bind. For every
step on which the MPIC solved a QP, the same QP (``MPIC.last_problem()``, all rows) is also
solved by a warm-started DAQP workspace. Solve times are wall times of update + solve, in
microseconds; only steps with a QP count (the others take the closed-form paths; the
whole-step time of all steps is reported separately). ``mpic_cpu_p99`` is the same p99 in
thread CPU time: it leaves out the time the process was preempted, so a large gap between
the two means another process competed for the cores.

ProxSuite back end (:class:`ergotasks.control.qp.ProxsuiteSolver`): a QP step first checks
whether the previous solution's active set is still optimal (KKT certificate on all rows),
then tries up to 8 changes of it (active-set search, each point certified); only if neither
gives a certified optimum is ProxSuite called (loose tolerance, its active set certified, a
tight solve last). A comment line says which path answered what share of the QP steps and what
they cost ("iterations" are ProxSuite's, or the search's active-set changes);
``N20_proxsuite_always`` turns the certificate off, so its ratio to DAQP is that of ProxSuite
on every QP. ``mpic_tick_*``: the unconstrained tick against the bare product of its matrix
(:func:`tick_benchmark`).

Statistics: each configuration runs ``REPEATS`` times; a RESULT is the median over the runs
of the per-run statistic (median or p99), so that one run disturbed by another process on
the 2-core machine does not decide it; the pooled p99 and the worst run are printed as
comments. As for a real-time control process, BLAS/OpenMP threads are limited to one (set
before numpy is imported; measured: with the default two threads, steps stall for one
scheduler tick, ~4.3 ms) and the garbage collector is off during a run.

Run: ``.venv/bin/python bench/mpic.py``. Prints ``RESULT <name> <value> <unit>`` lines.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import gc  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from ergotasks.control import (  # noqa: E402
    MPIC,
    MPICParams,
    QPSettings,
    ReferenceWindow,
    SolveStatus,
)
from ergotasks.control.qp import make_solver  # noqa: E402

REPEATS = 5
T_END = 1.5
DT = 1e-3


def min_jerk(times, duration, disp):
    """Rest-to-rest minimum-jerk velocity and acceleration, shape (T, 2, dim)."""
    t = np.asarray(times, dtype=float).reshape(-1, 1, 1)
    s = np.clip(t / duration, 0.0, 1.0)
    inside = (t >= 0.0) & (t <= duration)
    pos = disp * (10 * s**3 - 15 * s**4 + 6 * s**5)
    vel = np.where(inside, disp * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration, 0.0)
    acc = np.where(inside, disp * (60 * s - 180 * s**2 + 120 * s**3) / duration**2, 0.0)
    return pos, vel, acc


def scenario_params(dim: int, horizon: int, **kw) -> MPICParams:
    vlim = (0.8, 0.8, 0.8, 1.0, 1.0, 1.0)[:dim]
    base = dict(
        dim=dim,
        horizon=horizon,
        dt=DT,
        input_limit=30.0,
        velocity_limit=vlim,
        tube=0.02,
        force_gain=1.0,
        time_budget_s=DT,
    )
    base.update(kw)
    return MPICParams(**base)


def run(params: MPICParams, cross_check: bool = True) -> dict:
    m = params.dim
    disp = np.zeros((2, m))
    disp[:, 0], disp[:, 1] = 0.4, 0.1
    if m == 6:
        disp[:, 3] = 0.5
    push = np.zeros((2, m))
    push[0, :3] = [25.0, -10.0, 5.0]
    mpic = MPIC(params)
    pos, vel = np.zeros((2, m)), np.zeros((2, m))

    def reference(times):
        _, v, a = min_jerk(times, 1.0, disp)
        return ReferenceWindow(v, a)

    daqp = None
    px_t, px_cpu, dq_t, du, step_t, iters, warm = [], [], [], [], [], [], []
    for i in range(int(round(T_END / params.dt))):
        t = i * params.dt
        pr, vr, _ = min_jerk([t], 1.0, disp)
        state = np.concatenate([pos - pr[0], vel - vr[0]], axis=1)
        f = push if 0.5 <= t < 0.8 else np.zeros((2, m))
        res = mpic.step(t, state, f, reference)
        step_t.append(res.step_time_s * 1e6)
        if res.status in (SolveStatus.SOLVED, SolveStatus.OVER_TIME, SolveStatus.MAX_ITER_REACHED):
            px_t.append(res.solve_time_s * 1e6)
            px_cpu.append(mpic.solver.records[-1].cpu_time_us)
            iters.append(res.iterations)
            warm.append(mpic.solver.records[-1].warm_active_set)
            if cross_check:
                prob = mpic.last_problem()
                if daqp is None:
                    daqp = make_solver("daqp", prob, QPSettings())
                rd = daqp.solve(l=prob.l, u=prob.u, lb=prob.lb, ub=prob.ub)
                dq_t.append(rd.solve_time_s * 1e6)
                du.append(
                    float(
                        np.max(
                            np.abs(
                                mpic.command_from_solution(rd.x)
                                - mpic.command_from_solution(mpic.last_solution)
                            )
                        )
                    )
                )
        u = np.zeros((2, m)) if res.fallback else res.u
        acc = u + f
        pos = pos + params.dt * vel + 0.5 * params.dt**2 * acc
        vel = vel + params.dt * acc
    return dict(
        px=px_t,
        cpu=px_cpu,
        dq=dq_t,
        du=du,
        step=step_t,
        iters=iters,
        warm=warm,
        stats=mpic.stats,
        n=mpic.problem.n,
        m=mpic.problem.m,
    )


def repeated(params: MPICParams, repeats: int = REPEATS, cross_check: bool = True) -> list:
    runs = []
    for _ in range(repeats):
        gc.collect()
        gc.disable()
        try:
            runs.append(run(params, cross_check))
        finally:
            gc.enable()
    return runs


def _median_of(runs: list, key: str, q: float) -> float:
    return float(np.median([np.percentile(r[key], q) for r in runs if r[key]]))


def report(tag: str, runs: list) -> None:
    r0 = runs[0]
    px_all = np.concatenate([r["px"] for r in runs])
    iters = np.concatenate([r["iters"] for r in runs])
    fallbacks = [r["stats"].fallbacks for r in runs]
    qp = sum(r["stats"].qp_solves for r in runs)
    steps = sum(r["stats"].steps for r in runs)
    med = _median_of(runs, "px", 50)
    p99 = _median_of(runs, "px", 99)
    worst_p99 = max(np.percentile(r["px"], 99) for r in runs)
    print(
        f"# {tag}: QP variables {r0['n']}, rows {r0['m']}, QP on {qp} of {steps} steps "
        f"({len(runs)} runs), iterations median {np.median(iters):.0f} max "
        f"{iters.max()}; pooled p99 {np.percentile(px_all, 99):.0f} us, worst-run p99 "
        f"{worst_p99:.0f} us, max {px_all.max():.0f} us; fallbacks per run {fallbacks}"
    )
    warm = np.concatenate([r["warm"] for r in runs]).astype(bool)
    if warm.any():
        same, searched = warm & (iters == 0), warm & (iters > 0)
        called = px_all[~warm]
        line = (
            f"# {tag}: QP steps answered by the previous active set {same.mean():.1%}, by the "
            f"active-set search {searched.mean():.1%}, by ProxSuite {(~warm).mean():.1%}"
        )
        if searched.any():
            line += (
                f"; search median {np.median(px_all[searched]):.0f} us, "
                f"{np.mean(iters[searched]):.1f} changes"
            )
        if called.size:
            line += f"; ProxSuite median {np.median(called):.0f} us, max {called.max():.0f} us"
        print(line)
    print(f"RESULT mpic_median_us_{tag} {med:.1f} us")
    print(f"RESULT mpic_p99_us_{tag} {p99:.1f} us")
    print(f"RESULT mpic_cpu_p99_us_{tag} {_median_of(runs, 'cpu', 99):.1f} us")
    print(f"RESULT mpic_step_p99_us_{tag} {_median_of(runs, 'step', 99):.1f} us")
    if all(r["dq"] for r in runs):
        dq_med = _median_of(runs, "dq", 50)
        print(f"RESULT daqp_median_us_{tag} {dq_med:.1f} us")
        print(f"RESULT daqp_p99_us_{tag} {_median_of(runs, 'dq', 99):.1f} us")
        print(f"RESULT mpic_vs_daqp_{tag} {med / dq_med:.2f} x")
        print(f"RESULT mpic_daqp_max_du_{tag} {max(max(r['du']) for r in runs):.2e} m/s^2")


def tick_benchmark(rounds: int = 15, calls: int = 400) -> None:
    """The unconstrained MPIC tick (no bound binds: status UNCONSTRAINED) against the bare
    product of its matrix, ``W v`` (``MPIC._build_fast_check``, the columns W uses), and
    against the same step with the task offsets summed task by task (tasks with a general
    offset: the full step, which every tick took before the offsets were folded into W).
    Inputs as in ``bench/sim.py``'s tick: state, wrench, reference window, desired wrench,
    f_e. Interleaved rounds, median of the per-call wall time (thread CPU time as a comment).
    """
    from ergotasks.control import MPCTask, paper_tasks

    class General(MPCTask):
        def __init__(self, inner):
            super().__init__(inner.layout, inner.weight)
            self._inner = inner

        def gain(self):
            return self._inner.gain()

        def offset(self, context):
            return self._inner.offset(context)

    params = scenario_params(6, 20)
    fast = MPIC(params)
    general = MPIC(params, tasks=[General(t) for t in paper_tasks(params)])
    rng = np.random.default_rng(1)
    n = params.horizon
    window = ReferenceWindow(
        0.01 * rng.standard_normal((n + 1, 2, 6)), 0.1 * rng.standard_normal((n, 2, 6))
    )
    state = 1e-4 * rng.standard_normal((2, 12))
    wrench, fd, fe = (rng.standard_normal((2, 6)) for _ in range(3))
    w = fast._w_fast
    v = rng.standard_normal(w.shape[1])

    def tick(mpic):
        return lambda: mpic.step(
            0.0, state, wrench, window, desired_force=fd, force_acceleration=fe
        )

    cases = {"tick": tick(fast), "task_sum": tick(general), "product": lambda: w @ v}
    assert fast.step(0.0, state, wrench, window, fd, False, fe).status is SolveStatus.UNCONSTRAINED
    wall = {k: [] for k in cases}
    cpu = {k: [] for k in cases}
    gc.collect()
    gc.disable()
    try:
        for _ in range(rounds):
            for k, fn in cases.items():
                c0, t0 = time.thread_time(), time.perf_counter()
                for _ in range(calls):
                    fn()
                wall[k].append((time.perf_counter() - t0) / calls * 1e6)
                cpu[k].append((time.thread_time() - c0) / calls * 1e6)
    finally:
        gc.enable()
    med = {k: float(np.median(wall[k])) for k in cases}
    med_cpu = {k: float(np.median(cpu[k])) for k in cases}
    print(
        f"# unconstrained tick: W {w.shape[0]}x{w.shape[1]}; thread CPU medians: tick "
        f"{med_cpu['tick']:.1f} us, product {med_cpu['product']:.1f} us, task by task "
        f"{med_cpu['task_sum']:.1f} us"
    )
    print(f"RESULT mpic_tick_unconstrained_us {med['tick']:.1f} us")
    print(f"RESULT mpic_tick_product_us {med['product']:.1f} us")
    print(f"RESULT mpic_tick_vs_product {med['tick'] / med['product']:.2f} x")
    print(f"RESULT mpic_tick_task_sum_us {med['task_sum']:.1f} us")


def main() -> None:
    t0 = time.perf_counter()
    tick_benchmark()
    for horizon in (10, 20, 50):
        report(f"N{horizon}", repeated(scenario_params(6, horizon)))
    report("N20_position", repeated(scenario_params(3, 20)))
    # ProxSuite on every QP step: no certificate of the previous active set (step 1 of
    # ProxsuiteSolver), so the ratio to DAQP of ProxSuite itself.
    always = scenario_params(6, 20, qp=QPSettings(active_set=False))
    report("N20_proxsuite_always", repeated(always))
    # The naive set-up for comparison: no move blocking, every step checked, all rows to
    # ProxSuite on every QP (no certificate of the previous active set); no time budget, so
    # that its closed loop is the same.
    naive = scenario_params(
        6,
        20,
        move_blocks=None,
        state_check="all",
        min_sensitivity=0.0,
        qp=QPSettings(active_set=False),
        time_budget_s=None,
    )
    report("N20_naive", repeated(naive, repeats=1))
    print(f"# total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
