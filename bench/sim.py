"""Benchmark: the simulated co-carry with the MPIC in the loop (ergotasks.sim).

Runs the default task (box moved ~11 cm and turned 10 deg over 3 s, 3.5 s simulated at 1 kHz,
MPIC every 10 ms, impedance law at 1 kHz in between) several times and reports the real-time
factor (simulated time / wall time of the control loop, and of the whole call including the
scene generation and the human skeleton), then where the loop's time goes, then MPIC step and
QP solve times on a run where bounds bind (a 30 N push with a 5 mm tube and 0.1 m/s velocity
limit), for DAQP and ProxSuite, and the MPIC at every step (1 kHz) for comparison.

The ratios to ``mj_step`` are given in wall time (``sim_loop_vs_mj_step``,
``sim_loop_mpic_1khz_vs_mj_step``) and in process CPU time (``..._cpu``): on a loaded machine the
wall time also counts the time the process waited for a core, which varies between the
baseline and the loop; the CPU-time ratio does not.

The servo step runs in the compiled kernel (``ergotasks.sim.kernel``, numba) unless numba is
missing or ``ERGOTASKS_NO_NUMBA=1``; one run of the same task with the kernel's plain-Python
fallback (``servo_kernel="python"``, the same functions uncompiled) gives
``sim_loop_vs_mj_step_python`` and ``sim_kernel_speedup_cpu`` (fallback / kernel CPU time per
step) in the same process. ``sim_kernel_first_call`` is the first call's wall time (the compile,
or loading numba's cache, plus a 20 ms run).

Everything runs on the realistic plant (``ergotasks.sim.plant``: friction, armature, sensor
noise, bias and delay), as the scenarios do.

Run: .venv/bin/python bench/sim.py [REPEATS]
"""

from __future__ import annotations

import statistics
import sys
import time

import mujoco
import numpy as np

from ergotasks.robot import CuriModel
from ergotasks.sim import (
    CoCarryConfig,
    Disturbance,
    build_scene,
    default_human_points,
    default_mpic_params,
    default_task,
    kernel,
    run_cocarry,
)
from ergotasks.sim.plant import PlantModel

REAL = PlantModel.realistic()

PUSH = Disturbance("push", 1.0, 0.5, target="left", force=(0.0, 0.0, -30.0))


def _stats(name: str, st: dict[str, float]) -> None:
    if not st.get("n"):
        print(f"RESULT {name}_n 0 steps")
        return
    print(f"RESULT {name}_n {st['n']} steps")
    for key in ("median", "p95", "max"):
        print(f"RESULT {name}_{key} {st[key]:.1f} us")


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    robot = CuriModel()
    task = default_task(robot)
    human = {"human": task.human, "human_frame": task.human_frame}
    kern = kernel.active().name
    t0 = time.perf_counter()
    run_cocarry(robot, task.object_init, task.object_target, CoCarryConfig(duration=0.02))
    print(f"# servo kernel: {kern}")
    print(f"RESULT sim_kernel_first_call {time.perf_counter() - t0:.2f} s")
    run_cocarry(robot, task.object_init, task.object_target, CoCarryConfig(duration=0.2))

    # MuJoCo alone on the same scene (passive, same plant), the baseline of the ratios.
    scene = build_scene(
        robot,
        CoCarryConfig().box,
        task.object_init,
        robot.q_home,
        default_human_points(CoCarryConfig().box),
        grasp_solref=(0.05, 1.0),
    )
    REAL.apply(scene.model, scene.joints.dof_adr)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(3500):
        mujoco.mj_step(scene.model, scene.data)
    mj_step_us = 1e6 * (time.perf_counter() - t0) / 3500
    mj_step_cpu_us = 1e6 * (time.process_time() - c0) / 3500

    rtf, rtf_total, res = [], [], None
    for _ in range(repeats):
        res = run_cocarry(
            robot, task.object_init, task.object_target, CoCarryConfig(plant=REAL), **human
        )
        rtf.append(res.summary["real_time_factor"])
        rtf_total.append(res.summary["simulated_time_s"] / res.summary["wall_time_s"])
    s = res.summary
    print(
        f"# default task: status {s['status']}, max tracking {s['max_tracking_error_m']:.2e} m,"
        f" final {s['final_position_error_m']:.2e} m, relative "
        f"{s['max_relative_pose_error_m']:.2e} m / {s['max_relative_angle_deg']:.3f} deg, "
        f"torque ratio {s['max_torque_ratio']:.2f}, MPIC {s['mpc_status_counts']}"
    )
    print(f"RESULT sim_real_time_factor {statistics.median(rtf):.2f} x")
    print(f"RESULT sim_real_time_factor_min {min(rtf):.2f} x")
    print(f"RESULT sim_real_time_factor_whole_call {statistics.median(rtf_total):.2f} x")
    per_step = 1e6 * s["loop_wall_time_s"] / 3500
    print(f"RESULT sim_loop_per_step {per_step:.1f} us")
    print(f"RESULT sim_mj_step {mj_step_us:.1f} us")
    print(f"RESULT sim_loop_vs_mj_step {per_step / mj_step_us:.1f} x")
    per_step_cpu = 1e6 * s["loop_cpu_time_s"] / 3500
    print(f"RESULT sim_loop_cpu_per_step {per_step_cpu:.1f} us")
    print(f"RESULT sim_mj_step_cpu {mj_step_cpu_us:.1f} us")
    print(f"RESULT sim_loop_vs_mj_step_cpu {per_step_cpu / mj_step_cpu_us:.1f} x")
    if kern != "python":
        r = run_cocarry(
            robot,
            task.object_init,
            task.object_target,
            CoCarryConfig(plant=REAL),
            servo_kernel="python",
            **human,
        )
        py_step = 1e6 * r.summary["loop_wall_time_s"] / 3500
        py_cpu = 1e6 * r.summary["loop_cpu_time_s"] / 3500
        print(f"RESULT sim_loop_per_step_python {py_step:.1f} us")
        print(f"RESULT sim_loop_vs_mj_step_python {py_step / mj_step_us:.1f} x")
        print(f"RESULT sim_loop_vs_mj_step_python_cpu {py_cpu / mj_step_cpu_us:.1f} x")
        print(f"RESULT sim_kernel_speedup_cpu {py_cpu / per_step_cpu:.1f} x")
    mpc_share = float(np.sum(res.mpc_step_time_s)) / s["loop_wall_time_s"]
    print(f"RESULT sim_loop_share_mpic {100 * mpc_share:.1f} %")
    _stats("mpic_step_time_default", s["mpc_step_time_us"])

    for solver in ("daqp", "proxsuite"):
        mp = default_mpic_params(
            solver=solver, tube=(0.005,) * 3 + (0.05,) * 3, velocity_limit=(0.1,) * 3 + (0.5,) * 3
        )
        cfg = CoCarryConfig(mpic=mp, disturbances=(PUSH,), plant=REAL)
        r = run_cocarry(robot, task.object_init, task.object_target, cfg)
        rs = r.summary
        print(
            f"# bounds binding ({solver}): status {rs['status']}, qp solves {rs['qp_solves']}, "
            f"{rs['mpc_status_counts']}, max tracking {rs['max_tracking_error_m']:.4f} m, "
            f"fallbacks {rs['fallbacks']}"
        )
        print(f"RESULT sim_real_time_factor_bounds_{solver} {rs['real_time_factor']:.2f} x")
        _stats(f"mpic_qp_solve_time_{solver}", rs["mpc_solve_time_us"])
        _stats(f"mpic_step_time_{solver}", rs["mpc_step_time_us"])

    cfg = CoCarryConfig(mpc_period=1e-3, mpic=default_mpic_params(dt=1e-3), plant=REAL)
    r = run_cocarry(robot, task.object_init, task.object_target, cfg)
    print(f"RESULT sim_real_time_factor_mpic_1khz {r.summary['real_time_factor']:.2f} x")
    per_step_1k = 1e6 * r.summary["loop_wall_time_s"] / 3500
    print(f"RESULT sim_loop_per_step_mpic_1khz {per_step_1k:.1f} us")
    print(f"RESULT sim_loop_mpic_1khz_vs_mj_step {per_step_1k / mj_step_us:.1f} x")
    cpu_1k = 1e6 * r.summary["loop_cpu_time_s"] / 3500
    print(f"RESULT sim_loop_mpic_1khz_vs_mj_step_cpu {cpu_1k / mj_step_cpu_us:.1f} x")
    _stats("mpic_step_time_1khz", r.summary["mpc_step_time_us"])


if __name__ == "__main__":
    main()
