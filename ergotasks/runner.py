"""The scenario runner: the whole pipeline of the paper on one scenario, or on a folder of them.

Stages (each reported on the progress callback): resolve the subject and the scene, assess the
initial posture, optimise it (eq. 8), generate the object and robot targets (paper Sec. II-C),
check that CURI reaches them, build the reference, simulate the co-carry with the MPIC in
MuJoCo, estimate muscle activations, and write ``report.json``, the plots and ``scene.html``.
"""

from __future__ import annotations

import csv
import io
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ergotasks.exceptions import ErgotasksError, ScenarioError
from ergotasks.human.arm import SIDES
from ergotasks.io.output import OutputDir, atomic_write
from ergotasks.metrics.ergonomics import VARIANTS, arm_score
from ergotasks.metrics.manipulability import directional_manipulability, force_ellipsoid
from ergotasks.metrics.reba import arm_reba
from ergotasks.posture.backends import optimize_posture
from ergotasks.posture.problem import PostureProblem, PostureResult
from ergotasks.posture.state import LEFT, RIGHT
from ergotasks.scenario.loader import NAME_RULE

Progress = Callable[[str], None]


def stderr_progress(message: str) -> None:
    """Default progress printer of the command line."""
    print(message, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class RunOptions:
    """What to run and write.

    Attributes:
        simulate: Run the MuJoCo co-carry (also needs the scenario's ``simulation.enabled``).
        muscles: Estimate muscle activations (also needs ``outputs.muscles``).
        plots: Write the PNG plots (also needs ``outputs.plots``).
        scene_html: Write ``scene.html`` (also needs ``outputs.scene_html``).
        duration: Override of the simulated duration [s].
        meshcat: Show the scene live on a local Meshcat server and print its URL.
    """

    simulate: bool = True
    muscles: bool = True
    plots: bool = True
    scene_html: bool = True
    duration: float | None = None
    meshcat: bool = False


def _to_json(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return _to_json(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, Path):
        return str(value)
    return value


def posture_assessment(problem: PostureProblem, q: np.ndarray) -> dict[str, Any]:
    """Scores (every variant), REBA arm scores and manipulability of posture q (8,)."""
    st = problem.state(q)
    out: dict[str, Any] = {"q_deg": {"left": np.degrees(q[LEFT]), "right": np.degrees(q[RIGHT])}}
    for variant in VARIANTS:
        left, right = float(arm_score(q[LEFT], variant)), float(arm_score(q[RIGHT], variant))
        out[variant] = {"left": left, "right": right, "worst": max(left, right)}
    out["reba"] = {}
    for side, sl in (("left", LEFT), ("right", RIGHT)):
        r = arm_reba(q[sl])
        out["reba"][side] = {
            "upper_arm": int(r.upper_arm),
            "lower_arm": int(r.lower_arm),
            "table_b": int(r.table_b),
        }
    manip = {}
    for side, arm_state in (("left", st.left), ("right", st.right)):
        ell = force_ellipsoid(arm_state.jacobian)
        entry = {"semi_axes": ell.semi_axes, "near_singular": bool(ell.near_singular)}
        for reading in ("radius", "axis"):
            entry[reading] = float(
                directional_manipulability(
                    arm_state.jacobian, problem.load_direction, reading
                ).value
            )
        manip[side] = entry
    out["manipulability"] = manip
    out["wrist_distance_m"] = st.wrist_distance
    return out


class ScenarioRun:
    """One scenario through the pipeline; stage results are kept as attributes."""

    def __init__(self, scenario: Any, out_dir: Path, options: RunOptions, progress: Progress):
        self.scenario = scenario
        self.out = Path(out_dir)
        self.options = options
        self.progress = progress
        self.timing: dict[str, float] = {}
        self.report: dict[str, Any] = {
            "status": "running",
            "scenario": scenario.to_dict(),
            "source": str(scenario.source),
        }
        self.warnings: list[str] = []

    def _stage(self, name: str, fun: Callable[[], Any]) -> Any:
        self.progress(f"{self.scenario.name}: {name}...")
        t0 = time.perf_counter()
        try:
            return fun()
        finally:
            self.timing[name] = time.perf_counter() - t0

    # ------------------------------------------------------------------ stages
    def resolve(self) -> None:
        from ergotasks.scenario import resolve

        self.resolved = resolve(self.scenario)
        self.subject = self.resolved.subject
        self.report["scene"] = self.resolved.to_dict()

    def optimise(self) -> None:
        opt = self.scenario.optimization
        self.problem = PostureProblem(self.subject.model, self.subject.q, **opt.problem_kwargs())
        if opt.trunk:
            self._optimise_trunk()
            return self._report_posture(*self._trunk_assessments())
        self.posture: PostureResult = optimize_posture(self.problem, opt.backend)
        torso = self.subject.torso
        self.posture_dict = self.posture.to_dict(torso)
        init = posture_assessment(self.problem, self.posture.q_init)
        opt_a = posture_assessment(self.problem, self.posture.q_opt)
        self._report_posture(init, opt_a)

    def human_frame(self, q: np.ndarray) -> Any:
        """The arm model's torso frame in the scene at posture q: the subject's, or with
        ``optimization.trunk`` the one the trunk angles q[8:11] put on the thorax."""
        if len(q) == 8:
            return self.subject.torso
        from ergotasks.tasks.trunk import TRUNK_COLUMNS

        return self.subject.body.arm_frame(np.asarray(q)[TRUNK_COLUMNS])

    def _optimise_trunk(self) -> None:
        """``optimization.trunk``: the trunk problem (:mod:`ergotasks.posture.trunk`) of the
        subject's body, the arms' eq. 8 with the load direction given in the scene frame."""
        from ergotasks.posture.trunk import (
            TRUNK_DEFAULTS,
            TrunkPostureProblem,
            solve_trunk,
            trunk_result_dict,
        )

        opt = self.scenario.optimization
        weight = TRUNK_DEFAULTS["trunk_weight"] if opt.trunk_weight is None else opt.trunk_weight
        self.trunk_problem = TrunkPostureProblem(
            self.problem, self.subject.body, np.array(opt.load_direction), trunk_weight=weight
        )
        self.posture = solve_trunk(self.trunk_problem, opt.backend)
        self.posture_dict = trunk_result_dict(self.posture)
        d = self.posture_dict
        self.report["trunk"] = {
            "reba_score_init": d["reba_score_init"],
            "reba_score_opt": d["reba_score_opt"],
            "reba_init": d["reba_init"],
            "reba_opt": d["reba_opt"],
            "trunk_deg": {
                "initial": {k: float(np.degrees(v)) for k, v in d["q_init"]["trunk"].items()},
                "optimized": {k: float(np.degrees(v)) for k, v in d["q_opt"]["trunk"].items()},
            },
            "trunk_score_init": d["trunk_score_init"],
            "trunk_score_opt": d["trunk_score_opt"],
            "trunk_weight": weight,
            "simulated_torso": "the optimised torso frame, fixed during the carry",
        }

    def _trunk_assessments(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """:func:`posture_assessment` of the arms at the initial and the optimised trunk (the
        load direction in the arm frame turns with the trunk)."""
        from dataclasses import replace

        out = []
        for x in (self.posture.q_init, self.posture.q_opt):
            u = self.trunk_problem.state(x).load_direction
            out.append(posture_assessment(replace(self.problem, load_direction=u), x[:8]))
        return out[0], out[1]

    def _report_posture(self, init: dict[str, Any], opt_a: dict[str, Any]) -> None:
        variant = self.problem.variant
        self.report["ergonomics"] = {
            "variant": variant,
            "initial": init[variant]["worst"],
            "optimized": opt_a[variant]["worst"],
            "per_arm": {"initial": init[variant], "optimized": opt_a[variant]},
            "all_variants": {
                v: {"initial": init[v]["worst"], "optimized": opt_a[v]["worst"]} for v in VARIANTS
            },
            "reba": {"initial": init["reba"], "optimized": opt_a["reba"]},
        }
        reading = self.problem.reading
        self.report["manipulability"] = {
            "reading": reading,
            "m0": self.problem.m0,
            "load_direction": self.problem.load_direction,
            "initial": {s: init["manipulability"][s][reading] for s in SIDES},
            "optimized": {s: opt_a["manipulability"][s][reading] for s in SIDES},
            "ellipsoids": {"initial": init["manipulability"], "optimized": opt_a["manipulability"]},
        }
        self.report["posture"] = self.posture_dict
        if not self.posture.ok:
            self.warnings.append(
                f"posture optimisation: {self.posture.status}: {self.posture.message}"
            )

    def targets(self) -> None:
        from ergotasks.posegen import generate_robot_targets

        def wrists(q: np.ndarray) -> np.ndarray:
            pts = self.subject.model.fk(q[LEFT], q[RIGHT])
            frame = self.human_frame(q)  # the new shoulders with optimization.trunk
            return frame.to_world(np.stack([pts["left"].wrist, pts["right"].wrist]))

        self.wrist_init = wrists(self.posture.q_init)
        self.wrist_opt = wrists(self.posture.q_opt)
        ee = self.resolved.robot_ee_init
        self.pose_targets = generate_robot_targets(
            self.wrist_init, self.wrist_opt, self.resolved.object_pose, ee
        )
        t = self.pose_targets
        self.report["robot_targets"] = {
            "object_pose_init": self.resolved.object_pose,
            "object_pose": t.object_pose,
            "ee_left_init": ee[0],
            "ee_right_init": ee[1],
            "ee_left": t.ee_left,
            "ee_right": t.ee_right,
            "rotation_angle_deg": float(np.degrees(t.angle)),
            "rotation_axis": t.axis,
            "case": t.case,
            "wrist_distance_change_m": t.wrist_distance_change,
            "object_displacement_m": float(
                np.linalg.norm(t.object_pose[:3, 3] - self.resolved.object_pose[:3, 3])
            ),
        }

    def reach(self) -> None:
        from ergotasks.robot import CuriModel, CuriParams
        from ergotasks.robot.ik import CuriIK

        spec = self.scenario.robot
        params = CuriParams.default().replace(**spec.curi_params_kwargs())
        self.robot = CuriModel(params)
        ik = CuriIK(self.robot)
        ee = self.resolved.robot_ee_init
        if spec.base_auto:
            ik = self._place_base(ik)
        # Restarts from random postures guard against local minima of the IK (a miss after
        # them is reported as unreachable, with the shortfall).
        init = ik.solve({"left": ee[0], "right": ee[1]}, restarts=3)
        target = ik.solve(
            {"left": self.pose_targets.ee_left, "right": self.pose_targets.ee_right},
            q0=init.q,
            restarts=3,
        )
        self.q_robot_init, self.q_robot_target = init.q, target.q
        misses = [a for r in (init, target) for a in r.arms if a is not None and not a.reachable]
        self.report["robot_targets"]["reachability"] = {
            "initial": init.describe(),
            "target": target.describe(),
            "initial_reachable": bool(init.reachable),
            "target_reachable": bool(target.reachable),
            "position_shortfall_m": max((a.position_error for a in misses), default=0.0),
            "orientation_shortfall_rad": max((a.orientation_error for a in misses), default=0.0),
        }
        if self.scenario.simulation.enabled:  # otherwise the robot only stands in for a partner
            for label, res in (("initial", init), ("target", target)):
                if not res.reachable:
                    why = res.describe().replace("\n", "; ")
                    self.warnings.append(f"robot {label} end-effector poses: {why}")

    def _place_base(self, ik: Any) -> Any:
        """``robot: {base: auto}``: move CURI's base for reachability and torque margin
        (:mod:`ergotasks.robot.placement`); rebuilds the robot there, returns its IK."""
        import dataclasses

        from ergotasks.robot import CuriModel, CuriParams
        from ergotasks.robot.ik import CuriIK
        from ergotasks.robot.placement import place_base

        spec = self.scenario.robot
        obj = self.scenario.object
        t = self.pose_targets
        hand_force = 0.5 * (1.0 - obj.human_load_share) * obj.mass * 9.81
        placed = place_base(
            self.robot, ik, self.resolved.robot_ee_init, (t.ee_left, t.ee_right), hand_force
        )
        position = np.asarray(spec.base_position, dtype=float) + placed.offset
        self.report["robot_targets"]["base"] = {
            "auto": True,
            "position": position,
            "yaw": spec.base_yaw,
            "offset": placed.offset,
            "reachable": placed.reachable,
            "torque_margin": placed.torque_margin,
            "candidates": placed.candidates,
        }
        kwargs = spec.curi_params_kwargs()
        kwargs["torso_position"] = tuple(float(x) for x in position)
        self.robot = CuriModel(CuriParams.default().replace(**kwargs))
        base = np.array(self.resolved.robot_base, dtype=float)
        base[:3, 3] = position
        self.resolved = dataclasses.replace(self.resolved, robot_base=base)
        return CuriIK(self.robot)

    # ------------------------------------------------------------------ driver
    def run(self) -> dict[str, Any]:
        """Every stage, writing into :attr:`out`; returns the report (``run_scenario`` writes
        it, last)."""
        t0 = time.perf_counter()
        try:
            self._run_stages()
        finally:
            self.timing["total"] = time.perf_counter() - t0
            self.report["timing"] = self.timing
            self.report["warnings"] = self.warnings
        self.report["status"] = "warnings" if self.warnings else "ok"
        if self.unreachable:
            self.report["status"] = f"failed: simulation {self.unreachable}"
        return self.report

    @property
    def unreachable(self) -> str | None:
        """Why the simulation could not run (CURI cannot reach the targets), else None."""
        return getattr(self, "_unreachable", None)

    def _run_stages(self) -> None:
        self._stage("resolve subject and scene", self.resolve)
        self._stage("optimise posture", self.optimise)
        self._stage("generate robot targets", self.targets)
        self._stage("check robot reachability", self.reach)
        reach = self.report["robot_targets"]["reachability"]
        reachable = reach["initial_reachable"] and reach["target_reachable"]
        if not self.options.simulate:
            self.report["simulation"] = {"status": "skipped: disabled by --no-sim"}
        elif not self.scenario.simulation.enabled:
            self.report["simulation"] = {"status": "skipped: disabled by the scenario"}
        elif not reachable:
            self.report["simulation"] = {
                "status": "failed: CURI cannot reach the initial or the generated hand poses: "
                f"short by {reach['position_shortfall_m']:.3f} m, "
                f"{reach['orientation_shortfall_rad']:.3f} rad (robot_targets.reachability); "
                "set robot: {base: auto}, move robot.base or change the grasps"
            }
            self._unreachable = str(self.report["simulation"]["status"])
        else:
            self._stage("simulate co-carrying (MPIC in MuJoCo)", self.simulate)
        if self.options.muscles and self.scenario.outputs.muscles:
            self._stage("estimate muscle activations", self.muscles)
        else:
            self.report["muscles"] = {"status": "skipped"}
        if self.options.plots and self.scenario.outputs.plots:
            self._stage("plot", self.plots)
        if self.options.scene_html and self.scenario.outputs.scene_html:
            self._stage("write scene.html", self.scene)

    # The stages below are filled in further down the module.
    def simulate(self) -> None:
        simulate_stage(self)

    def muscles(self) -> None:
        muscles_stage(self)

    def plots(self) -> None:
        plots_stage(self)

    def scene(self) -> None:
        scene_stage(self)


def _sim_disturbances(spec: Any) -> tuple:
    from ergotasks.sim import Disturbance

    out = []
    for d in spec.disturbances:
        if d.type == "push":
            out.append(
                Disturbance("push", d.time, d.duration, target=d.target, force=tuple(d.force))
            )
        elif d.type == "load_share":
            # A share change holds to the end of the run unless a duration is given.
            duration = d.duration if d.duration > 0 else max(spec.duration - d.time, 1e-3)
            out.append(Disturbance("load_share", d.time, duration, share=d.share))
        else:
            out.append(Disturbance("qp_timeout", d.time, d.duration))
    return tuple(out)


def simulate_stage(run: ScenarioRun) -> None:
    """MuJoCo co-carry with the MPIC in the loop (see :mod:`ergotasks.sim`).

    The robot follows the minimum-jerk reference of the object from its initial to its
    generated pose (the hands rigidly attached); with ``reference.type: toppra`` the TOPPRA
    joint-space reference is computed and reported, and its duration sets the transfer time.
    """
    from ergotasks.control import MPICParams
    from ergotasks.sim import BoxObject, CoCarryConfig, kernel, run_cocarry
    from ergotasks.sim.plant import PlantModel

    if kernel.numba_available() and not kernel.cache_ready():
        run.progress(
            f"{run.scenario.name}: compiling the simulation's servo kernel (numba; once per "
            "machine and ergotasks version, about a minute)"
        )

    sc = run.scenario
    obj, ctrl, sim, ref = sc.object, sc.controller, sc.simulation, sc.reference
    duration = run.options.duration if run.options.duration is not None else sim.duration
    transfer = ref.duration
    if ref.type == "toppra":
        transfer = max(transfer, toppra_stage(run))
    rg = run.resolved.robot_grasps
    mpic_params = MPICParams(**ctrl.mpic_params_kwargs())
    requested = transfer
    if ref.speed_fraction > 0:
        from ergotasks.sim.cocarry import speed_limited_duration

        obj0 = run.resolved.object_pose
        transfer = speed_limited_duration(
            obj0,
            run.pose_targets.object_pose,
            (obj0 @ rg.left.matrix, obj0 @ rg.right.matrix),
            transfer,
            mpic_params.arm("velocity_limit"),
            ref.speed_fraction,
        )
    config = CoCarryConfig(
        box=BoxObject(size=tuple(obj.size), mass=obj.mass),
        robot_grasps=(rg.left.matrix, rg.right.matrix),
        human_grasps=np.array([run.resolved.human_grasps.left, run.resolved.human_grasps.right]),
        human_load_share=obj.human_load_share,
        duration=duration,
        dt=sim.dt,
        reference_duration=transfer,
        reference_start=ref.start_time,
        mpic=mpic_params,
        mpc_period=ctrl.dt,
        disturbances=_sim_disturbances(sim),
        plant=PlantModel.named(sim.plant),
        score_variant=sc.optimization.variant,
    )
    q0, q1 = run.posture.q_init, run.posture.q_opt
    result = run_cocarry(
        run.robot,
        run.resolved.object_pose,
        run.pose_targets,
        config,
        q_init=run.q_robot_init,
        human=run.subject.model,
        human_frame=run.human_frame(q1),  # optimization.trunk: the optimised torso, fixed
        human_q_init=np.stack([q0[LEFT], q0[RIGHT]]),
        human_q_target=np.stack([q1[LEFT], q1[RIGHT]]),
    )
    run.sim_result = result
    from ergotasks.viz.timeseries import write_timeseries

    write_timeseries(result, run.out / "timeseries.csv", run.robot.limits.tau_max)
    summary = dict(result.summary)
    # each disturbance against the same run without any (sim.response); no skeleton needed
    summary["disturbance_response"] = []
    if config.disturbances and result.t.size:
        from ergotasks.sim.response import disturbance_response

        calm = run_cocarry(
            run.robot,
            run.resolved.object_pose,
            run.pose_targets,
            config.replace(disturbances=(), duration=result.t.size * config.dt),
            q_init=run.q_robot_init,
        )
        summary["disturbance_response"] = disturbance_response(result, calm)
    summary["reference"] = {
        "type": ref.type,
        "transfer_duration_s": transfer,
        "requested_duration_s": requested,
        "speed_fraction": ref.speed_fraction,
        "start_time_s": ref.start_time,
    }
    run.report["simulation"] = summary
    if summary["status"] != "ok":
        run.warnings.append(f"simulation: {summary['status']}")
    if summary.get("mujoco_warnings"):
        run.warnings.append(f"simulation: MuJoCo warnings {summary['mujoco_warnings']}")


def toppra_stage(run: ScenarioRun) -> float:
    """TOPPRA time-parametrisation of the joint path from the initial to the target robot
    posture under the Panda velocity and acceleration limits; returns its duration [s]."""
    from ergotasks.references.toppra_ref import ToppraReference

    lim = run.robot.limits
    ref = ToppraReference(run.q_robot_init, run.q_robot_target, lim.v_max, lim.a_max)
    usage = ref.limit_usage
    run.report["reference_toppra"] = {
        "duration_s": ref.duration,
        "velocity_usage": usage.velocity,
        "acceleration_usage": usage.acceleration,
    }
    return float(ref.duration)


def muscles_stage(run: ScenarioRun) -> None:
    """Static-optimisation muscle activations before and after (:mod:`ergotasks.muscles`),
    beside the paper's Table I EMG when the scenario reproduces one of its trials."""
    from ergotasks.muscles import compare_postures
    from ergotasks.muscles.table_i import trial_for_scenario

    obj = run.scenario.object
    load = 9.81 * obj.mass * obj.human_load_share
    comparison = compare_postures(
        (run.posture.q_init[LEFT], run.posture.q_init[RIGHT]),
        (run.posture.q_opt[LEFT], run.posture.q_opt[RIGHT]),
        load,
        trial=trial_for_scenario(run.scenario.name),
    )
    run.report["muscles"] = comparison
    init, opt = comparison["initial"], comparison["optimized"]
    if comparison["drop_note"] is not None:
        run.warnings.append(f"muscles: no drop reported: {comparison['drop_note']}")
    elif opt["mean"] >= init["mean"]:
        run.warnings.append(
            f"muscles: predicted mean activation does not drop ({init['mean']:.3f} -> "
            f"{opt['mean']:.3f})"
        )
    run.muscle_comparison = comparison


def plots_stage(run: ScenarioRun) -> None:
    """The report's PNG plots."""
    from ergotasks.viz import report_plots
    from ergotasks.viz.plots import plot_posture

    plot_posture(_to_json(run.posture_dict), run.out / "posture.png")
    report_plots.plot_scores_before_after(run.report, run.out / "scores.png")
    if hasattr(run, "muscle_comparison"):
        from ergotasks.muscles import plot_comparison

        plot_comparison(run.muscle_comparison, run.out / "muscles.png")
    if hasattr(run, "sim_result"):
        report_plots.plot_simulation(run.sim_result, run.robot, run.out)


def scene_stage(run: ScenarioRun) -> None:
    """A self-contained Meshcat animation of the run, ``scene.html``."""
    from ergotasks.viz.scene_export import write_run_scene

    write_run_scene(run, run.out / "scene.html", live=run.options.meshcat)


REPORT_NAME = "report.json"


def run_scenario(
    scenario: Any,
    out_dir: Path,
    options: RunOptions | None = None,
    progress: Progress = stderr_progress,
) -> dict[str, Any]:
    """Run one loaded scenario into ``out_dir``; returns the report, also ``report.json``.

    Outputs go through :class:`ergotasks.io.output.OutputDir`: the directory is locked, the
    previous run's files are removed first and ``report.json`` is written last, with
    ``status`` ``ok`` or ``warnings``; a run that fails (an ErgotasksError, re-raised) still
    writes it, with ``status: "failed: <message>"`` and the stages done. With
    ``options.meshcat`` the scene stays served on its local Meshcat server until the user
    presses Enter (on a terminal; without one it is closed at once).
    """
    with OutputDir(out_dir, REPORT_NAME) as od:
        run = ScenarioRun(scenario, od.path, options or RunOptions(), progress)
        try:
            report = run.run()
        except ErgotasksError as exc:
            run.report["status"] = f"failed: {exc}"
            od.commit(_report_json(run.report))
            _close_live_scene(run)
            raise
        except BaseException:
            _close_live_scene(run)
            raise
        od.commit(_report_json(report))
    _close_live_scene(run, wait=True)
    if run.unreachable:  # after report.json: the shortfall is there
        from ergotasks.exceptions import ReachabilityError

        raise ReachabilityError(f"{scenario.name}: simulation {run.unreachable}")
    return report


def _report_json(report: dict[str, Any]) -> str:
    return json.dumps(_to_json(report), indent=1)


def _close_live_scene(run: ScenarioRun, wait: bool = False) -> None:
    live = getattr(run, "live_scene", None)
    if live is None:
        return
    if wait and sys.stdin is not None and sys.stdin.isatty():
        try:
            input("meshcat: press Enter to stop the viewer ")
        except (EOFError, KeyboardInterrupt):
            pass
    live.close()


SUMMARY_COLUMNS = (
    "scenario",
    "status",
    "score_initial",
    "score_optimized",
    "manip_left_initial",
    "manip_left_optimized",
    "manip_right_initial",
    "manip_right_optimized",
    "max_tracking_error_m",
    "max_relative_pose_error_m",
    "max_torque_ratio",
    "muscle_mean_drop_percent",
    "time_s",
)


def summary_row(name: str, report: dict[str, Any] | None, error: str | None) -> dict[str, Any]:
    """One row of the folder summary table."""
    if report is None:
        return {"scenario": name, "status": f"error: {error}"}
    sim = report.get("simulation", {})
    mus = report.get("muscles", {})
    erg, man = report["ergonomics"], report["manipulability"]
    return {
        "scenario": name,
        "status": "ok" if not report["warnings"] else "warnings: " + " / ".join(report["warnings"]),
        "score_initial": erg["initial"],
        "score_optimized": erg["optimized"],
        "manip_left_initial": man["initial"]["left"],
        "manip_left_optimized": man["optimized"]["left"],
        "manip_right_initial": man["initial"]["right"],
        "manip_right_optimized": man["optimized"]["right"],
        "max_tracking_error_m": sim.get("max_tracking_error_m"),
        "max_relative_pose_error_m": sim.get("max_relative_pose_error_m"),
        "max_torque_ratio": sim.get("max_torque_ratio"),
        "muscle_mean_drop_percent": mus.get("mean_drop_percent"),
        "time_s": report["timing"]["total"],
    }


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return " ".join(str(value).split()).replace("|", "/")  # one table cell


def summary_tables(rows: list[dict[str, Any]]) -> tuple[str, str]:
    """The text of ``summary.csv`` and ``summary.md`` of a folder run."""
    buf = io.StringIO(newline="")
    writer = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS)
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _fmt(row.get(k)) for k in SUMMARY_COLUMNS})
    lines = ["| " + " | ".join(SUMMARY_COLUMNS) + " |", "|" + "---|" * len(SUMMARY_COLUMNS)]
    for row in rows:
        lines.append("| " + " | ".join(_fmt(row.get(k)) for k in SUMMARY_COLUMNS) + " |")
    return buf.getvalue(), "\n".join(lines) + "\n"


#: Files a folder run writes into ``--out`` itself; no scenario may be named like them.
FOLDER_FILES = ("summary.csv", "summary.md")


def scenario_out_dir(out_dir: Path, name: str) -> Path:
    """``out_dir / name``, checked to be a folder directly inside ``out_dir`` and not one of
    :data:`FOLDER_FILES` (the loader already allows only plain names,
    :data:`ergotasks.scenario.loader.NAME_RULE`; this is the second line of defence)."""
    if name in FOLDER_FILES:
        raise ScenarioError(
            f"name: {name!r} is the name of a file of the folder run; choose another name"
        )
    base = Path(out_dir).resolve()
    if (base / name).resolve().parent != base:
        raise ScenarioError(
            f"name: {name!r} would write outside {out_dir}; a name must be {NAME_RULE}"
        )
    return Path(out_dir) / name


def _load_folder(
    files: list[Path], out_dir: Path, overrides: dict[str, Any], recording: Any
) -> list[tuple[Path, Any, dict[str, Any] | None]]:
    """Load every scenario file of a folder run before any of them runs.

    Returns ``(path, scenario, None)`` for a scenario to run and ``(path, None, row)`` for one
    that is skipped or refused (its summary row). Raises ScenarioError when two scenarios share
    a name (compared ignoring case: one output folder on case-insensitive file systems).
    """
    from ergotasks.scenario import RecordingSubject, load

    out: list[tuple[Path, Any, dict[str, Any] | None]] = []
    seen: dict[str, Path] = {}
    for path in files:
        these = dict(overrides)
        try:
            probe = load(path, overrides=these or None, require_files=False)
            needs = isinstance(probe.subject, RecordingSubject) and probe.subject.file is None
            if needs and recording is None:
                row = {"scenario": probe.name, "status": f"skipped: {NEEDS_RECORDING}"}
                out.append((path, None, row))
                continue
            if needs:
                these["subject.recording.file"] = recording
            scenario = load(path, overrides=these or None)
            scenario_out_dir(out_dir, scenario.name)
        except ScenarioError as exc:
            out.append((path, None, {"scenario": path.stem, "status": f"invalid: {exc}"}))
            continue
        key = scenario.name.casefold()
        if key in seen:
            raise ScenarioError(
                f"{path}: name: {scenario.name!r} is also the name of {seen[key]} (names are "
                "compared ignoring case); each scenario of a folder run needs its own name, "
                "its output folder"
            )
        seen[key] = path
        out.append((path, scenario, None))
    return out


NEEDS_RECORDING = "needs a recording (--recording FILE)"


def run_folder(
    folder: Path,
    out_dir: Path,
    options: RunOptions | None = None,
    overrides: dict[str, Any] | None = None,
    progress: Progress = stderr_progress,
) -> list[dict[str, Any]]:
    """Run every ``*.yaml`` scenario of ``folder`` (sorted), each into ``out_dir/<name>/``.

    Every file is loaded first: two scenarios with one name stop the run before any work
    (ScenarioError). A scenario that is refused (status ``invalid: ...``) or fails (``error:
    ...``) is reported in the summary and does not stop the others. Scenarios that need a file
    from the command line (``subject.recording.file: null``) are skipped unless ``overrides``
    provides it.
    """
    files = sorted(p for p in Path(folder).glob("*.yaml") if p.is_file())
    if not files:
        raise ScenarioError(f"{folder}: no *.yaml scenario files in this folder")
    overrides = dict(overrides or {})
    recording = overrides.pop("subject.recording.file", None)
    loaded = _load_folder(files, out_dir, overrides, recording)
    with OutputDir(out_dir, SUMMARY_NAME) as od:
        rows = _run_loaded(loaded, out_dir, options, progress)
        csv_text, md_text = summary_tables(rows)
        atomic_write(od.path / "summary.csv", csv_text)
        od.commit(md_text)
    return rows


SUMMARY_NAME = "summary.md"


def _run_loaded(
    loaded: list[tuple[Path, Any, dict[str, Any] | None]],
    out_dir: Path,
    options: RunOptions | None,
    progress: Progress,
) -> list[dict[str, Any]]:
    files = [path for path, _, _ in loaded]

    from ergotasks.progress import ProgressBar

    rows = []
    write = None if progress is stderr_progress else progress  # plain lines off a terminal
    bar = ProgressBar(len(files), "run", "scenario", write=write)
    for i, (path, scenario, row) in enumerate(loaded):
        if i:
            bar.update()  # the previous file is done (its row written or skipped)
        bar.set_item(path.name)
        if row is not None:
            rows.append(row)
            continue
        try:
            report = run_scenario(
                scenario,
                scenario_out_dir(out_dir, scenario.name),
                options,
                progress=lambda m: None,
            )
            rows.append(summary_row(scenario.name, report, None))
        except ErgotasksError as exc:
            rows.append(summary_row(scenario.name, None, str(exc)))
    bar.update()
    bar.close()
    return rows
