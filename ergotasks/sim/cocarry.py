"""Closed-loop simulation of bimanual human-robot co-carrying with the MPIC (issue 5).

CURI carries a box with a human partner in MuJoCo (:mod:`ergotasks.sim.scene`): both robot
hands are welded (soft welds: a compliant grasp) to the box, the human holds the far side
through compliant hands (:mod:`ergotasks.sim.human_side`), and the MPIC
(:mod:`ergotasks.control`) moves the box along the minimum-jerk reference from its initial to
its target pose (paper section "Controller").

Control law, per arm, every 1 ms: :class:`ergotasks.control.TorqueLaw` (``torque_law``:
``"lambda"`` by default, ``tau = J^T Lambda (u - J_dot qd) + N^T tau_0 + C qd + g``, or the
paper's ``"paper"``), fed with the dynamics of the pinocchio model (the same as MuJoCo's,
computed by the servo kernel :mod:`ergotasks.sim.kernel` from its chain); the
null-space posture task pulls towards q_init (K_n = 5 N m/rad, D_n = 2 N m s/rad). u, the
Cartesian acceleration command, is the MPIC's (see Rates).

Force feedback. The MPIC gets the measured wrench F_ext (wrist sensors,
:meth:`ergotasks.sim.scene.CoCarryScene.wrist_wrenches`) and, as ``force_acceleration``, the
acceleration it causes, ``f_e = Lambda^-1 F_ext`` plus the disturbance observer's estimate d of
what no sensor measures (friction, model errors, pushes on the arm links; ``d = a - u -
Lambda^-1 F`` low-pass filtered over ``disturbance_observer`` = 10 ms): its force task cancels
f_e and re-applies ``K_F F~ / m``. The default gains
(:data:`ergotasks.control.mpic.COCARRY_GAINS`) make the hands an impedance of apparent mass 6 kg
and 1200 N/m to the measured wrench horizontally (K_F = 1: the partner leads) and reject it
vertically and in rotation (K_F = 0: the load is shared and held). Measured on the realistic
plant (default task, 20 N on the box for 1 s after the transfer): the box moves 7.2 mm, the
robot's apparent stiffness is 2190 N/m against the 2 x 1200 N/m the gains say (with 600 N/m per
hand: 1149 against 1200), and the box is back within 1 mm of the undisturbed run 0.23 s after
the push. With K_F = 0 everywhere (the earlier default) the same push moved the box 0.74 mm (~27
kN/m). Without the observer the residual friction left 4.0 mm of tracking error and a 30 N push
on a wrist link (with a 0.2 s QP time-out) 14-39 mm; with a 20 ms filter (these at 600 N/m per
hand) 1.7 mm and 2.1-4.7 mm (hand-to-hand 1.3-2.2 mm), with the default 10 ms 1.5 mm and 2.8 mm,
1.7 mm sideways (5 ms: 1.6 mm and 1.1 mm; 10 ms keeps the filter ten times slower than the 1 ms
delay).

Coupling. The collaborative matrix C is :func:`rigid_collaborative_matrix` by default
(``coupling_matrix="rigid"``): its rows are the deformation of a rigid grasp, so a motion of
both hands as one rigid body is free and only squeeze, stretch and twist are resisted. The
MPIC's own ``C = [I, -I]`` (``coupling_matrix="mpic"``) also resists the lever-arm motion of
the hands in a common rotation and cut the position error only 1.4-2.9 times in the same
pushes.

Rates. The MPIC runs every ``mpc_period`` (default 10 ms, with a 10 ms prediction step and
N = 20, a 200 ms look-ahead); between its ticks the bimanual impedance law u*(X) of the same
controller (the same gains, force term and reference) runs at 1 kHz with the tick's MPC
correction held: ``u = clip(clip(u*(X_t)) + delta)`` (clip: to +-input_limit), with
``delta = u_mpc - clip(u*_tick)``, so that u = u_mpc at the tick. Why: with dt = 1 ms even
N = 50 looks only 50 ms ahead, one time constant of the closed loop (1 / 20 rad/s), so
predicted velocity and tube bounds could not act in time; the MPC changes u only where a bound
binds (without one, delta = 0 and the law *is* the MPC's solution, so nothing is lost between
ticks); and the MPIC every 1 ms halves the real-time factor (``bench/sim.py``). ``delta``
excludes the box clip of the law because the clip is re-applied at 1 kHz: with only the box
binding the QP's optimum is the clipped law, and a held clip correction (with a 300 rad/s^2
limit that bound under a push) turned the grasp 4 deg instead of 1 deg.
``mpc_period = dt`` with ``MPICParams(dt=dt)`` runs the MPIC every step.

Safety. Torques are clipped to the Panda limits (the URDF efforts, 87/12 N m); every clipped
step is counted (``torque_clipped_steps``) and the unclipped ratio is recorded. An MPIC step
that fails (infeasible, iteration limit, numerical error, over its time budget) or an
injected QP time-out returns the MPIC's fallback command (the shifted previous plan, else the
clipped impedance law; :mod:`ergotasks.control.mpic`, Faults), which the servo applies like
any other command until the next successful tick; each is counted with its cause.

Reference. :class:`ergotasks.references.MinJerkReference` in ``"object"`` mode (hands rigidly
attached to the box) validates the targets; :class:`ObjectMinJerk` samples the same motion
vectorised over time (tested equal to ``MinJerkReference.sample``), because the per-call sampler
(about 0.27 ms) would dominate the loop.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ergotasks.control import (
    MPIC,
    JointTerms,
    MPCConstraint,
    MPCJointLimits,
    MPCTask,
    MPICParams,
    ReferenceWindow,
    SolveStatus,
)
from ergotasks.control.mpic import COCARRY_GAINS
from ergotasks.control.tasks import paper_tasks
from ergotasks.control.torque import TORQUE_LAWS, TorqueLaw
from ergotasks.exceptions import InputError
from ergotasks.human import HumanModel, TorsoFrame
from ergotasks.posegen import (
    PoseTargets,
    generate_robot_targets,
    make_pose,
    pose_inverse,
    validate_pose,
)
from ergotasks.references import MinJerkReference, min_jerk_profile
from ergotasks.robot import CuriModel
from ergotasks.sim import kernel
from ergotasks.sim.human_side import HumanHands, SkeletonTracker, facing_frame
from ergotasks.sim.kernel import arm_chain
from ergotasks.sim.plant import PlantModel
from ergotasks.sim.scene import BoxObject, build_scene

__all__ = [
    "DISTURBANCE_KINDS",
    "PUSH_TARGETS",
    "CoCarryConfig",
    "CoCarryResult",
    "CoCarryTask",
    "Disturbance",
    "ObjectMinJerk",
    "RefArrays",
    "default_human_points",
    "default_mpic_params",
    "default_object_pose",
    "default_task",
    "relative_pose_error",
    "rigid_collaborative_matrix",
    "run_cocarry",
    "speed_limited_duration",
]

SIDES = ("left", "right")
DISTURBANCE_KINDS = ("push", "load_share", "qp_timeout")
PUSH_TARGETS = ("left", "right", "object")
WRENCH_SOURCES = ("sensor", "constraint")
COUPLING_MATRICES = ("rigid", "mpic")
#: Body an arm push acts on (at its centre of mass): the last link before the wrist sensor,
#: so the sensor does not see the push.
PUSH_BODY = "{side}_panda_link7"
INJECTED_TIMEOUT = SolveStatus.INJECTED_TIMEOUT.value


# ---------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class Disturbance:
    """A disturbance during the co-carry.

    Attributes:
        kind: ``"push"`` (an external force on one arm or on the object), ``"load_share"``
            (the human's load share changes) or ``"qp_timeout"`` (every MPIC step in the
            window is made to fail as over time, deterministically).
        start: Start time [s], >= 0.
        duration: Length [s], > 0 (``inf`` for the rest of the run).
        target: push only: ``"left"``/``"right"`` (the arm's ``panda_link7``, at its centre of
            mass, before the wrist sensor) or ``"object"`` (at the box centre).
        force: push only: world-frame force (3,) [N] or wrench (6,) [N, N m].
        share: load_share only: the human's share of the object weight in the window, [0, 1].
    """

    kind: str
    start: float
    duration: float
    target: str | None = None
    force: tuple[float, ...] | None = None
    share: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in DISTURBANCE_KINDS:
            raise InputError(f"Disturbance.kind={self.kind!r}; valid: {DISTURBANCE_KINDS}")
        if not (math.isfinite(self.start) and self.start >= 0):
            raise InputError(f"Disturbance.start must be >= 0 [s], got {self.start!r}")
        if not (self.duration > 0) or math.isnan(self.duration):
            raise InputError(
                f"Disturbance.duration must be > 0 [s] (inf allowed), got {self.duration!r}"
            )
        if self.kind == "push":
            if self.target not in PUSH_TARGETS:
                raise InputError(f"push Disturbance.target={self.target!r}; valid: {PUSH_TARGETS}")
            f = np.asarray(self.force if self.force is not None else [], dtype=float).reshape(-1)
            if f.shape not in ((3,), (6,)) or not np.all(np.isfinite(f)):
                raise InputError(
                    f"push Disturbance.force must be a finite force (3,) [N] or wrench (6,) "
                    f"[N, N m], got {self.force!r}"
                )
            object.__setattr__(self, "force", tuple(float(x) for x in np.r_[f, np.zeros(6)][:6]))
        elif self.target is not None or self.force is not None:
            raise InputError(f"{self.kind} Disturbance takes no target/force")
        if self.kind == "load_share":
            if self.share is None or not (0.0 <= float(self.share) <= 1.0):
                raise InputError(
                    f"load_share Disturbance.share must be in [0, 1], got {self.share!r}"
                )
            object.__setattr__(self, "share", float(self.share))
        elif self.share is not None:
            raise InputError(f"{self.kind} Disturbance takes no share")

    @property
    def end(self) -> float:
        """start + duration [s]."""
        return self.start + self.duration

    def active(self, t: float) -> bool:
        """True for start <= t < end."""
        return self.start <= t < self.end


def default_mpic_params(**changes: Any) -> MPICParams:
    """The MPIC settings of the simulation (keyword arguments override fields).

    The gains are :data:`ergotasks.control.mpic.COCARRY_GAINS` (also the scenario schema's
    defaults): horizontally compliant to the measured wrench (1200 N/m per hand), vertically
    and in rotation stiff (400 1/s^2, 40 1/s, K_F = 0), coupling 800 1/s^2 and 40 1/s. Set
    here: pose control (dim 6),
    N = 20 steps of 10 ms (200 ms look-ahead), bounds |u| <= 60 m/s^2 / 600 rad/s^2 (about
    twice the largest command of 30 N pushes on a wrist; the nominal transfer needs
    7 m/s^2 / 63 rad/s^2: the wrist's small inertia makes the rotational commands large),
    |velocity| <= 0.25 m/s / 1 rad/s (a collaborative speed) and a tube of 5 cm / 0.25 rad
    around the reference, soft; DAQP.
    """
    base = dict(
        dim=6,
        horizon=20,
        dt=0.01,
        **{k: np.array(v) if isinstance(v, tuple) else v for k, v in COCARRY_GAINS.items()},
        input_limit=(60.0, 60.0, 60.0, 600.0, 600.0, 600.0),
        velocity_limit=(0.25, 0.25, 0.25, 1.0, 1.0, 1.0),
        tube=(0.05, 0.05, 0.05, 0.25, 0.25, 0.25),
        solver="daqp",
    )
    base.update(changes)
    return MPICParams(**base)


def _pose_or_none(value: Any, name: str) -> tuple[np.ndarray, np.ndarray] | None:
    if value is None:
        return None
    from ergotasks.posegen import pose_pair

    left, right = pose_pair(value, name)
    for a in (left, right):
        a.setflags(write=False)
    return left, right


@dataclass(frozen=True, eq=False)
class CoCarryConfig:
    """Everything about a simulated co-carry except the robot, the poses and the human model.

    Attributes:
        box: The carried object (size, mass, inertia).
        robot_grasps: ee poses in the object frame (4x4 each); ``None``: where the hands are
            at the initial posture.
        human_grasps: Human hand points (left, right) in the object frame, (2, 3) [m];
            ``None``: :func:`default_human_points`.
        human_load_share: Human share s of the object weight, [0, 1].
        human_hands: Human hand compliance and delay (:class:`HumanHands`).
        duration: Simulated time [s].
        dt: Simulation and servo time step [s].
        reference_duration: Minimum-jerk transfer time T [s].
        reference_start: Transfer start [s].
        mpic: MPIC parameters (:func:`default_mpic_params`).
        mpc_period: MPIC period [s], a multiple of dt (module docstring).
        coupling_matrix: ``"rigid"`` (:func:`rigid_collaborative_matrix` of the initial
            grasps replaces ``mpic.collaborative_matrix``) or ``"mpic"`` (keep the MPIC's).
        torque_law: ``"lambda"`` (with the Cartesian inertia) or ``"paper"``.
        wrench_source: ``"sensor"`` (wrist F/T sensors with static tool compensation) or
            ``"constraint"`` (weld forces read from MuJoCo), see :mod:`ergotasks.sim.scene`.
        nullspace_stiffness: K_n [N m/rad] of the null-space posture task (towards q_init).
        nullspace_damping: D_n [N m s/rad].
        grasp_solref: MuJoCo solref of the grasp welds (compliance, see
            :mod:`ergotasks.sim.scene`; (0.05, 1): about 1.1e4 N/m and 26 N m/rad per grasp).
        disturbances: :class:`Disturbance` list.
        plant: :class:`ergotasks.sim.plant.PlantModel`: joint friction and armature, sensor
            noise, bias and delay, the controller's mass error (default: ideal).
        disturbance_observer: Time constant [s] of the disturbance observer (lambda law;
            default 10 ms, module docstring), or
            None for none: the hands' measured acceleration minus the command and the
            measured wrench's acceleration, ``d = a - u - Lambda^-1 F``, low-pass filtered, is
            added to the MPIC's f_e, whose force task cancels it: friction, model errors and
            pushes on the arm the wrist sensor does not see are rejected, while the measured
            wrench keeps the compliance K_F F / m.
        friction_compensation: Fraction of the plant's joint friction (viscous and Coulomb)
            that the torque law compensates: its friction model is the identified one with
            this error (0.8: 20 % under-estimated).
        extra_tasks: :class:`ergotasks.control.MPCTask` instances (dim 6) added to the paper's
            task list of ``mpic`` (they act in the MPIC and in the 1 kHz servo law alike).
        constraints: :class:`ergotasks.control.MPCConstraint` instances added to the MPIC
            (enforced on its command at its ticks; the servo holds the tick's correction).
        joint_limits: Add the robot's joint position, velocity and torque limits as MPIC
            constraints (:class:`ergotasks.control.MPCJointLimits`, velocity look-ahead one
            servo step ``dt``, position look-ahead 0.1 s), mapped into the command through the
            torque law at each tick. Off by default: hrc_box_I_A's IK target puts the right
            arm's first joint on its lower limit (-2.897 rad), so its position row binds on
            the approach (448 of 600 ticks) and, acting on the hands only (the redundancy is
            the torque law's null space), the MPIC lets the tracking grow from 4.1 to 56 mm.
        score_variant: Ergonomic score variant for the human.
        human_period: Period of the human skeleton IK and score [s].
        divergence_limit: Position tracking error [m] (largest component) beyond which the
            run stops as failed.
    """

    box: BoxObject = field(default_factory=BoxObject)
    robot_grasps: Any = None
    human_grasps: Any = None
    human_load_share: float = 0.5
    human_hands: HumanHands = field(default_factory=HumanHands)
    duration: float = 3.5
    dt: float = 1e-3
    reference_duration: float = 3.0
    reference_start: float = 0.0
    mpic: MPICParams = field(default_factory=default_mpic_params)
    mpc_period: float = 0.01
    coupling_matrix: str = "rigid"
    torque_law: str = "lambda"
    wrench_source: str = "sensor"
    nullspace_stiffness: float = 5.0
    nullspace_damping: float = 2.0
    grasp_solref: tuple[float, float] = (0.05, 1.0)
    disturbances: tuple[Disturbance, ...] = ()
    extra_tasks: tuple[MPCTask, ...] = ()
    constraints: tuple[MPCConstraint, ...] = ()
    joint_limits: bool = False
    plant: PlantModel = field(default_factory=PlantModel.ideal)
    friction_compensation: float = 0.8
    disturbance_observer: float | None = 0.01
    score_variant: str = "linear"
    human_period: float = 0.02
    divergence_limit: float = 0.10

    def __post_init__(self) -> None:
        object.__setattr__(self, "robot_grasps", _pose_or_none(self.robot_grasps, "robot_grasps"))
        if self.human_grasps is not None:
            hg = np.array(self.human_grasps, dtype=float)
            if hg.shape != (2, 3) or not np.all(np.isfinite(hg)):
                raise InputError(
                    f"CoCarryConfig.human_grasps must be finite (2, 3) [m], got {hg.shape}"
                )
            hg.setflags(write=False)
            object.__setattr__(self, "human_grasps", hg)
        if not (0.0 <= self.human_load_share <= 1.0):
            raise InputError(
                f"CoCarryConfig.human_load_share must be in [0, 1], got {self.human_load_share!r}"
            )
        for name in (
            "duration",
            "dt",
            "reference_duration",
            "mpc_period",
            "human_period",
            "divergence_limit",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"CoCarryConfig.{name} must be > 0, got {v!r}")
        if self.dt > 0.01:
            raise InputError(f"CoCarryConfig.dt must be <= 0.01 s, got {self.dt}")
        if not (math.isfinite(self.reference_start) and self.reference_start >= 0):
            raise InputError(
                f"CoCarryConfig.reference_start must be >= 0 [s], got {self.reference_start!r}"
            )
        ratio = self.mpc_period / self.dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise InputError(
                f"CoCarryConfig.mpc_period={self.mpc_period} must be a positive "
                f"multiple of dt={self.dt}"
            )
        if not isinstance(self.plant, PlantModel):
            raise InputError("CoCarryConfig.plant must be a PlantModel")
        self.plant.delay_steps(self.dt)  # validates the delay
        if not isinstance(self.mpic, MPICParams):
            raise InputError("CoCarryConfig.mpic must be an MPICParams")
        if self.mpic.dim != 6:
            raise InputError("the co-carry simulation needs a pose MPIC (MPICParams.dim=6)")
        if self.coupling_matrix not in COUPLING_MATRICES:
            raise InputError(
                f"CoCarryConfig.coupling_matrix={self.coupling_matrix!r}; valid: "
                f"{COUPLING_MATRICES}"
            )
        if self.wrench_source not in WRENCH_SOURCES:
            raise InputError(
                f"CoCarryConfig.wrench_source={self.wrench_source!r}; valid: {WRENCH_SOURCES}"
            )
        if self.torque_law not in TORQUE_LAWS:
            raise InputError(f"CoCarryConfig.torque_law={self.torque_law!r}; valid: {TORQUE_LAWS}")
        dob = self.disturbance_observer
        if dob is not None and not (
            isinstance(dob, int | float) and math.isfinite(dob) and dob > 0
        ):
            raise InputError(
                f"CoCarryConfig.disturbance_observer must be a time constant > 0 [s] or None, "
                f"got {dob!r}"
            )
        for name in ("nullspace_stiffness", "nullspace_damping", "friction_compensation"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"CoCarryConfig.{name} must be >= 0, got {v!r}")
        dist = tuple(self.disturbances)
        for d in dist:
            if not isinstance(d, Disturbance):
                raise InputError(f"CoCarryConfig.disturbances must hold Disturbance, got {d!r}")
        object.__setattr__(self, "disturbances", dist)
        extra = tuple(self.extra_tasks)
        for t_ in extra:
            if not isinstance(t_, MPCTask) or t_.layout.dim != 6:
                raise InputError(f"CoCarryConfig.extra_tasks must hold dim-6 MPCTask, got {t_!r}")
        object.__setattr__(self, "extra_tasks", extra)
        cons = tuple(self.constraints)
        for c_ in cons:
            if not isinstance(c_, MPCConstraint):
                raise InputError(f"CoCarryConfig.constraints must hold MPCConstraint, got {c_!r}")
        object.__setattr__(self, "constraints", cons)

    def replace(self, **changes: Any) -> CoCarryConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)

    @property
    def n_steps(self) -> int:
        """Simulated steps, round(duration / dt)."""
        return int(round(self.duration / self.dt))

    @property
    def mpc_every(self) -> int:
        """Servo steps per MPIC tick."""
        return int(round(self.mpc_period / self.dt))


def default_human_points(box: BoxObject, spread: float = 0.15, beyond: float = 0.02) -> np.ndarray:
    """Human hand points on the object's +x face (handles ``beyond`` [m] outside it), (2, 3).

    The human stands on the object's +x side facing -x, so the human's left hand is at
    object y = -spread and the right at +spread [m].
    """
    x = 0.5 * box.size[0] + beyond
    return np.array([[x, -spread, 0.0], [x, spread, 0.0]])


def default_object_pose(
    robot: CuriModel, box: BoxObject, q: np.ndarray | None = None, inset: float = 0.05
) -> np.ndarray:
    """Box pose for grasps at the robot's hands: axis-aligned, its -x face ``inset`` [m] behind
    the hands' midpoint (the box extends away from the robot, towards the human)."""
    ee = robot.fk(robot.q_home if q is None else q)
    mid = 0.5 * (ee.left.translation + ee.right.translation)
    return make_pose(np.eye(3), mid + np.array([0.5 * box.size[0] - inset, 0.0, 0.0]))


@dataclass(frozen=True, eq=False)
class CoCarryTask:
    """A complete co-carrying task (see :func:`default_task`).

    Attributes:
        object_init, object_target: Box poses (4x4).
        q_init: Robot posture (14,) [rad].
        human: Human model. human_frame: Its torso frame in the world.
        human_grasps: Human hand points in the object frame, (2, 3) [m].
        wrist_init, wrist_target: Human wrists (2, 3) [m] before and after (world).
        targets: The :func:`ergotasks.posegen.generate_robot_targets` output.
    """

    object_init: np.ndarray
    object_target: np.ndarray
    q_init: np.ndarray
    human: HumanModel
    human_frame: TorsoFrame
    human_grasps: np.ndarray
    wrist_init: np.ndarray
    wrist_target: np.ndarray
    targets: PoseTargets


def default_task(
    robot: CuriModel,
    config: CoCarryConfig | None = None,
    wrist_shift: tuple[float, float, float] = (-0.08, 0.0, -0.06),
    wrist_turn_deg: float = 10.0,
    height: float = 1.75,
) -> CoCarryTask:
    """A plausible co-carrying task, built the way the pipeline builds one.

    The box is held by CURI at its home posture (:func:`default_object_pose`) and by a human
    of body ``height`` [m] standing on its far side (torso from :func:`facing_frame`: hands
    0.40 m ahead of and 0.35 m below the shoulder midpoint). The human's wrists move by
    ``wrist_shift`` [m] in the human's torso frame (x forward, y left, z up; default 8 cm back
    towards the body and 6 cm down: the load comes closer to the body, as the posture
    optimisation tends to do) and their wrist-to-wrist line turns by ``wrist_turn_deg`` about
    the vertical; the box and robot targets then come from
    :func:`ergotasks.posegen.generate_robot_targets`. With the defaults the box moves by
    about 11 cm and turns by 10 deg.
    """
    cfg = config or CoCarryConfig()
    obj0 = default_object_pose(robot, cfg.box)
    hp = default_human_points(cfg.box) if cfg.human_grasps is None else cfg.human_grasps
    wrists = (obj0 @ np.c_[hp, np.ones(2)].T).T[:, :3]
    frame = facing_frame(wrists, obj0[:3, 3])
    human = HumanModel.from_height(height)
    mid = wrists.mean(axis=0)
    turn = Rotation.from_rotvec(np.deg2rad(wrist_turn_deg) * np.array([0.0, 0.0, 1.0]))
    new_mid = mid + frame.rotation @ np.asarray(wrist_shift, dtype=float)
    wrist_target = new_mid + turn.apply(wrists - mid)
    ee = robot.fk(robot.q_home)
    targets = generate_robot_targets(
        wrists, wrist_target, obj0, (ee.left.homogeneous, ee.right.homogeneous)
    )
    return CoCarryTask(
        obj0,
        targets.object_pose,
        robot.q_home,
        human,
        frame,
        np.array(hp),
        wrists,
        wrist_target,
        targets,
    )


# ---------------------------------------------------------------------------- reference


class RefArrays(NamedTuple):
    """Reference at T times.

    Attributes:
        pose: ee poses (T, 2, 4, 4). velocity: ee twists [v, omega] (T, 2, 6).
        acceleration: (T, 2, 6). object_pose: (T, 4, 4). object_velocity: (T, 6).
    """

    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    object_pose: np.ndarray
    object_velocity: np.ndarray


class ObjectMinJerk:
    """Vectorised twin of ``MinJerkReference`` in ``"object"`` mode.

    Same formulas (:mod:`ergotasks.references.minjerk`): the object follows the geodesic
    minimum-jerk motion from ``object_init`` to ``object_target`` and each hand is attached
    with ``offset = X_o0^-1 X_h0``.
    """

    def __init__(
        self,
        object_init: np.ndarray,
        object_target: np.ndarray,
        ee_init: tuple[np.ndarray, np.ndarray],
        duration: float,
        start_time: float = 0.0,
    ) -> None:
        self.pose0 = validate_pose(object_init, "object_init")
        self.pose1 = validate_pose(object_target, "object_target")
        inv0 = pose_inverse(self.pose0)
        self.offsets = np.stack([inv0 @ validate_pose(e, "ee_init") for e in ee_init])
        self.duration = float(duration)
        self.start_time = float(start_time)
        r0 = self.pose0[:3, :3]
        self._w = Rotation.from_matrix(r0.T @ self.pose1[:3, :3]).as_rotvec()
        self._w_world = r0 @ self._w
        self._dp = self.pose1[:3, 3] - self.pose0[:3, 3]

    def phase(self, times: np.ndarray) -> np.ndarray:
        """Minimum-jerk phase s(t) in [0, 1]."""
        return min_jerk_profile(np.asarray(times, float), self.duration, self.start_time).s

    def sample(self, times: np.ndarray) -> RefArrays:
        """The reference at ``times`` (T,) [s]."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        prof = min_jerk_profile(t, self.duration, self.start_time)
        s, sd, sdd = prof.s, prof.sd, prof.sdd
        n = t.size
        obj = np.tile(np.eye(4), (n, 1, 1))
        obj[:, :3, :3] = self.pose0[:3, :3] @ Rotation.from_rotvec(s[:, None] * self._w).as_matrix()
        obj[:, :3, 3] = self.pose0[:3, 3] + s[:, None] * self._dp
        obj[s >= 1.0] = self.pose1
        obj[s <= 0.0] = self.pose0
        v_o = sd[:, None] * self._dp
        w_o = sd[:, None] * self._w_world
        a_o = sdd[:, None] * self._dp
        dw_o = sdd[:, None] * self._w_world
        hands = obj[:, None] @ self.offsets[None]  # (T, 2, 4, 4)
        d = hands[:, :, :3, 3] - obj[:, None, :3, 3]
        wb = np.broadcast_to(w_o[:, None], d.shape)
        vel = np.concatenate([v_o[:, None] + np.cross(wb, d), wb], axis=-1)
        wxd = np.cross(wb, d)
        acc_lin = (
            a_o[:, None] + np.cross(np.broadcast_to(dw_o[:, None], d.shape), d) + np.cross(wb, wxd)
        )
        acc = np.concatenate([acc_lin, np.broadcast_to(dw_o[:, None], d.shape)], axis=-1)
        return RefArrays(hands, vel, acc, obj, np.concatenate([v_o, w_o], axis=-1))


def speed_limited_duration(
    object_init: np.ndarray,
    object_target: np.ndarray,
    ee_init: tuple[np.ndarray, np.ndarray],
    duration: float,
    velocity_limit: np.ndarray,
    fraction: float,
) -> float:
    """Shortest transfer time >= ``duration`` [s] whose hand reference keeps every velocity
    component within ``fraction`` of the MPIC's velocity bound.

    A time-scaled minimum-jerk motion has hand velocities ``v(t) = s_dot(t) dX/ds`` with
    ``max s_dot = 15 / (8 T)``: each component's peak scales exactly as 1 / T, so
    ``T = duration * max_c peak_c(duration) / (fraction * limit_c)`` (or ``duration`` if that
    is shorter). A reference faster than the bound asks the MPIC to break it: the bound binds
    and the hands fall behind (hrc_box_II_A/III_A: 11-14 mm at 0.28-0.30 m/s against
    0.25 m/s); ``fraction < 1`` leaves the impedance room to correct errors within the bound.

    Args:
        object_init, object_target: Object poses (4x4). ee_init: The hands' initial poses.
        duration: Requested transfer time [s] (> 0).
        velocity_limit: ``(2, 6)`` bound per arm and component [m/s, rad/s] (``inf``: none).
        fraction: In (0, 1].
    """
    if not 0.0 < fraction <= 1.0:
        raise InputError(f"speed fraction must be in (0, 1], got {fraction!r}")
    ref = ObjectMinJerk(object_init, object_target, ee_init, duration)
    peak = np.abs(ref.sample(np.linspace(0.0, duration, 4001)).velocity).max(axis=0)
    lim = fraction * np.asarray(velocity_limit, dtype=float).reshape(2, 6)
    finite = np.isfinite(lim)
    ratio = float(np.max(peak[finite] / lim[finite])) if finite.any() else 0.0
    return max(float(duration), float(duration) * ratio)


# ---------------------------------------------------------------------------- result


@dataclass(frozen=True, eq=False)
class CoCarryResult:
    """Time series and summary of one simulated co-carry.

    Servo-rate series (one row per recorded step, times ``t`` [s]):
        ee_pose, ee_ref_pose: (n, 2, 4, 4) actual and reference ee poses.
        tracking_error: (n, 2) ||p - p_ref|| [m]; tracking_angle_deg: (n, 2) [deg].
        q: Robot joint positions (n, 14) [rad].
        relative_position_error: (n,) [m], relative_angle_deg: (n,) [deg]: the hand-to-hand
            pose against the initial one (:func:`relative_pose_error`).
        tau: (n, 14) applied torques [N m] (after clipping); tau_command: before clipping.
        torque_ratio: (n,) max_j |tau_command_j| / tau_max_j.
        wrist_wrench: (n, 2, 6) external wrench at each TCP [N, N m] (world) as the controller
            measured it (with the plant's noise, bias and delay).
        human_force: (n, 2, 3) force of each human hand on the object [N] (world).
        human_share: (n,) human load share in effect.
        object_pose: (n, 4, 4). fallback: (n,) True where a fallback command was applied.
        u: (n, 2, 6) Cartesian command [m/s^2, rad/s^2].
    MPIC ticks (times ``mpc_t``):
        mpc_status: list of status strings (``SolveStatus`` values, or ``"injected_timeout"``).
        mpc_solve_time_s: (k,) QP solve time (0 when no QP was needed).
        mpc_step_time_s: (k,) wall time of the whole ``MPIC.step`` call.
        mpc_u: (k, 2, 6) the MPIC's command at its ticks (its fallback command on a fallback).
    Human skeleton (times ``human_t``):
        human_q: (m, 2, 4) [rad]; human_score: (m, 2); human_worst: (m,);
        human_ik_error: (m, 2) [m].
    Other:
        summary: dict (see :func:`run_cocarry`). warnings: MuJoCo warnings {name: count}.
        object_target, ee_target: target poses. config: the configuration.
    """

    t: np.ndarray
    ee_pose: np.ndarray
    ee_ref_pose: np.ndarray
    tracking_error: np.ndarray
    tracking_angle_deg: np.ndarray
    relative_position_error: np.ndarray
    relative_angle_deg: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    tau_command: np.ndarray
    torque_ratio: np.ndarray
    wrist_wrench: np.ndarray
    human_force: np.ndarray
    human_share: np.ndarray
    object_pose: np.ndarray
    fallback: np.ndarray
    u: np.ndarray
    mpc_t: np.ndarray
    mpc_status: list[str]
    mpc_solve_time_s: np.ndarray
    mpc_step_time_s: np.ndarray
    mpc_u: np.ndarray
    human_t: np.ndarray
    human_q: np.ndarray
    human_score: np.ndarray
    human_worst: np.ndarray
    human_ik_error: np.ndarray
    summary: dict[str, Any]
    warnings: dict[str, int]
    object_target: np.ndarray
    ee_target: np.ndarray
    config: CoCarryConfig

    @property
    def status(self) -> str:
        """``"ok"`` or ``"failed: <why>"``."""
        return str(self.summary["status"])

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def window(self, start: float, end: float) -> np.ndarray:
        """Boolean mask of the servo rows with start <= t < end."""
        return (self.t >= start) & (self.t < end)


def relative_pose_error(ee_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand-to-hand pose error against the first row: position [m] and angle [deg], (n,) each.

    ``X_rel = X_l^-1 X_r`` is constant for hands rigidly holding a rigid object, whatever the
    object does, so its change is the deformation of the two grasps: position
    ``||p_rel(t) - p_rel(0)||`` (in the left-hand frame) and the angle of
    ``R_rel(0)^T R_rel(t)``. A grasp rotation theta of one hand alone shows as about
    ``theta * ||p_r - p_l||`` in the position part.
    """
    pl, pr = ee_pose[:, 0], ee_pose[:, 1]
    rl_t = np.swapaxes(pl[:, :3, :3], 1, 2)
    p_rel = (rl_t @ (pr[:, :3, 3] - pl[:, :3, 3])[..., None])[..., 0]
    r_rel = rl_t @ pr[:, :3, :3]
    dpos = np.linalg.norm(p_rel - p_rel[0], axis=1)
    dr = np.swapaxes(r_rel[0], 0, 1)[None] @ r_rel
    cos = np.clip(0.5 * (np.trace(dr, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    return dpos, np.rad2deg(np.arccos(cos))


def rigid_collaborative_matrix(ee_left: np.ndarray, ee_right: np.ndarray) -> np.ndarray:
    """Collaborative matrix C (12 x 12) whose rows are the grasp deformation of a rigid object.

    For small errors ``[dp_l, dth_l, dp_r, dth_r]`` (world axes) the right hand, if it moved
    rigidly with the left one, would move by ``dp_l + dth_l x d`` with ``d = p_r - p_l``;
    the deformation is therefore::

        C X = [dp_r - dp_l + S(d) dth_l;  dth_r - dth_l],   C = [[-I, S(d), I, 0], [0, -I, 0, I]]

    (S(d) the skew matrix of d, ``S(d) w = d x w``). The coupling task
    ``-C^T K_C C X`` then resists exactly the relative motions that squeeze, stretch or twist
    the held object, and lets the pair move together. The default ``C = [I, -I]`` treats a
    common rotation of both hands as no relative error, although it moves one hand about the
    other by ``theta ||d||``. ``d`` is taken at the poses given (the start); over the transfer
    it turns with the object (10 deg in the default task), a second-order effect.
    """
    d = np.asarray(ee_right, float)[:3, 3] - np.asarray(ee_left, float)[:3, 3]
    eye, zero = np.eye(3), np.zeros((3, 3))
    sd = np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])
    return np.block([[-eye, sd, eye, zero], [zero, -eye, zero, eye]])


def _angle_deg(ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    dr = np.swapaxes(ra, -1, -2) @ rb
    cos = np.clip(0.5 * (np.trace(dr, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    return np.rad2deg(np.arccos(cos))


# ---------------------------------------------------------------------------- the loop


def _check_human(human: HumanModel | None, frame: TorsoFrame | None) -> None:
    if human is not None and not isinstance(human, HumanModel):
        raise InputError(f"human must be a HumanModel or None, got {type(human).__name__}")
    if frame is not None and human is None:
        raise InputError("human_frame given without a human model")


def run_cocarry(
    robot: CuriModel,
    object_init: np.ndarray,
    object_target: np.ndarray | PoseTargets,
    config: CoCarryConfig | None = None,
    q_init: np.ndarray | None = None,
    human: HumanModel | None = None,
    human_frame: TorsoFrame | None = None,
    human_q_init: np.ndarray | None = None,
    human_q_target: np.ndarray | None = None,
    progress: Callable[[float], None] | None = None,
    servo_kernel: str | None = None,
) -> CoCarryResult:
    """Simulate CURI and a human carrying a box from ``object_init`` to ``object_target``.

    Args:
        robot: CURI (pinocchio model; the MuJoCo scene is generated from the same files).
        object_init: Initial box pose (4x4 or (position, rotation)).
        object_target: Target box pose, or the :class:`ergotasks.posegen.PoseTargets` of
            :func:`ergotasks.posegen.generate_robot_targets` (its ``object_pose``; its ee
            targets must then match the grasps within 1e-6).
        config: :class:`CoCarryConfig`.
        q_init: Initial robot posture (14,) [rad]; default ``robot.q_home``. The ee poses at
            q_init define the grasps unless ``config.robot_grasps`` is set (then they must
            agree).
        human: Human model for the skeleton and ergonomic score; None skips both.
        human_frame: Its torso frame in the world; default :func:`facing_frame` of the human
            hand points.
        human_q_init, human_q_target: Optional (2, 4) postures [rad] for the skeleton's
            null-space prior (e.g. the posture optimiser's initial and optimised postures).
        progress: Called with the fraction done (0..1) every 100 steps.
        servo_kernel: ``"numba"`` (the compiled servo step), ``"python"`` (the same functions
            uncompiled) or None (numba unless unavailable or ``ERGOTASKS_NO_NUMBA=1``), see
            :mod:`ergotasks.sim.kernel`; the results agree to rounding.

    Returns:
        :class:`CoCarryResult`. Its ``summary`` holds: ``status`` ("ok" / "failed: <why>"),
        ``max_tracking_error_m``, ``max_tracking_angle_deg``, ``final_position_error_m``
        (ee vs ee target, worse arm, last step), ``final_angle_error_deg``,
        ``final_object_position_error_m``, ``final_object_angle_deg``,
        ``max_relative_pose_error_m``, ``max_relative_angle_deg``, ``max_torque_ratio``
        (unclipped), ``torque_clipped_steps``, ``torque_clipped_samples`` (joint-steps),
        ``mpc_ticks``, ``qp_solves``, ``mpc_status_counts``, ``fallbacks`` (MPIC ticks that
        fell back, injected ones included), ``injected_timeouts``, ``fallback_steps`` (servo
        steps under a fallback command), ``fallback_causes`` / ``fallback_commands`` (per status /
        per command applied), ``mpc_solve_time_us`` / ``mpc_step_time_us``
        (median, p95, max), ``human_score_initial`` / ``final`` / ``max``,
        ``max_human_force_n``, ``real_time_factor`` (simulated time / wall time of the loop),
        ``loop_wall_time_s``, ``loop_cpu_time_s`` (the loop's process CPU time: on a loaded
        machine the wall time also counts the time the process waited), ``wall_time_s``
        (whole call), ``mujoco_warnings``.
    """
    wall0 = time.perf_counter()
    cfg = config or CoCarryConfig()
    if not isinstance(cfg, CoCarryConfig):
        raise InputError(f"config must be a CoCarryConfig, got {type(cfg).__name__}")
    _check_human(human, human_frame)
    q0 = robot.q_home.copy() if q_init is None else robot.check_vector(q_init, "q_init").copy()
    obj0 = validate_pose(object_init, "object_init")
    targets = object_target if isinstance(object_target, PoseTargets) else None
    obj1 = validate_pose(targets.object_pose if targets else object_target, "object_target")
    hp = default_human_points(cfg.box) if cfg.human_grasps is None else np.array(cfg.human_grasps)

    scene = build_scene(
        robot, cfg.box, obj0, q0, hp, cfg.robot_grasps, cfg.grasp_solref, timestep=cfg.dt
    )
    cfg.plant.apply(scene.model, scene.joints.dof_adr)
    ee_init = tuple(obj0 @ g for g in scene.robot_grasps)
    ee_target = np.stack([obj1 @ g for g in scene.robot_grasps])
    # Validate the targets the way the package's reference does.
    MinJerkReference(
        ee_init,
        tuple(ee_target),
        cfg.reference_duration,
        object_init=obj0,
        object_target=obj1,
        mode="object",
        start_time=cfg.reference_start,
    )
    if targets is not None:
        for a, side in enumerate(SIDES):
            given = (targets.ee_left, targets.ee_right)[a]
            if np.max(np.abs(given - ee_target[a])) > 1e-6:
                raise InputError(
                    f"object_target.ee_{side} does not match the object target "
                    "times the grasp; the PoseTargets were made for other ee poses"
                )
    ref = ObjectMinJerk(obj0, obj1, ee_init, cfg.reference_duration, cfg.reference_start)

    mpic_params = cfg.mpic
    if cfg.coupling_matrix == "rigid" and mpic_params.coupling:
        mpic_params = replace(
            mpic_params, collaborative_matrix=rigid_collaborative_matrix(*ee_init)
        )
    constraints = list(cfg.constraints)
    if cfg.joint_limits:
        # velocity rows one servo step ahead (qdd <= (v_max - |v|) / dt): with the MPIC's 10 ms
        # they capped the joint acceleration at ~200 rad/s^2, below what the wrist's rotation
        # commands need in the nominal transfer (default task: 47 mm tracking, 36 fallbacks)
        constraints.append(MPCJointLimits.from_limits(robot.limits, lookahead=cfg.dt))
    mpic = MPIC(
        mpic_params, tasks=[*paper_tasks(mpic_params), *cfg.extra_tasks], constraints=constraints
    )
    needs_joints = any(c.needs_joints for c in constraints)
    n, dt, every = cfg.n_steps, cfg.dt, cfg.mpc_every
    # The servo-rate table also covers the MPIC horizon when its step is a multiple of dt.
    stride = cfg.mpic.dt / dt
    on_grid = abs(stride - round(stride)) < 1e-9
    stride = int(round(stride)) if on_grid else 0
    extra = stride * mpic.horizon if on_grid else 0
    times = np.arange(n + 1 + extra) * dt
    table = ref.sample(times)
    delay = cfg.human_hands.delay
    human_ref = ref.sample(times - delay)
    hp_h = np.c_[hp, np.ones(2)]
    # Human hand targets (n+1, 2, 3) and their velocities.
    h_target = np.einsum("tij,kj->tki", human_ref.object_pose, hp_h)[..., :3]
    dh = h_target - human_ref.object_pose[:, None, :3, 3]
    h_target_vel = human_ref.object_velocity[:, None, :3] + np.cross(
        np.broadcast_to(human_ref.object_velocity[:, None, 3:], dh.shape), dh
    )
    k_idx = np.arange(mpic.horizon + 1) * cfg.mpic.dt

    # Static pieces.
    kern = _servo_kernel(servo_kernel)
    pm = robot.model
    fids = list(robot.ee_frame_id)
    sl = [robot.arm_slice(side) for side in SIDES]
    if sl != [slice(0, 7), slice(7, 14)]:
        raise InputError(f"run_cocarry expects the left arm at 0:7 and the right at 7:14, got {sl}")
    chain = np.stack([arm_chain(pm, list(range(1 + 7 * a, 8 + 7 * a)), fids[a]) for a in range(2)])
    tau_max = np.array(robot.limits.tau_max)
    m_arm = cfg.mpic.arm("mass")  # (2, 6)
    share_nominal = cfg.human_load_share
    weight = cfg.box.weight
    push_body = {side: int(scene.model.body(PUSH_BODY.format(side=side)).id) for side in SIDES}
    fc = cfg.friction_compensation
    torque_law = TorqueLaw(
        cfg.torque_law,
        m_arm,
        q0,
        cfg.nullspace_stiffness,
        cfg.nullspace_damping,
        friction_viscous=fc * np.tile(cfg.plant.viscous, 2),
        friction_coulomb=fc * np.tile(cfg.plant.coulomb, 2),
    )
    lambda_law = cfg.torque_law == "lambda"
    sensor_wrench = cfg.wrench_source == "sensor"

    md, mm = scene.data, scene.model
    obj_body, oq = scene.object_body, scene.object_qpos
    timeouts = [d for d in cfg.disturbances if d.kind == "qp_timeout"]
    shares = [d for d in cfg.disturbances if d.kind == "load_share"]
    pushes = [d for d in cfg.disturbances if d.kind == "push"]
    hands = cfg.human_hands
    # the controller's belief of the weight (off by the plant's mass error)
    f_nom = np.array([0.0, 0.0, -0.5 * (1.0 - share_nominal) * weight * (1 + cfg.plant.mass_error)])
    sensor_noise = cfg.plant.sensor()
    lag = cfg.plant.delay_steps(dt)
    # disturbance observer (lambda law only): the unmeasured acceleration of each hand
    dob = cfg.disturbance_observer is not None and lambda_law
    ulim = mpic_params.arm("input_limit").reshape(-1)
    ulim2 = ulim.reshape(2, 6)
    affine = _affine_servo_law(mpic)

    # The kernel's packed arguments (ergotasks.sim.kernel: *_SLOTS).
    t_step = np.arange(n) * dt
    tab = np.zeros((n, kernel.TAB_SLOTS["_size"][0] + len(pushes)))
    share_t = np.full(n, share_nominal)
    for d in shares:
        share_t[(d.start <= t_step) & (t_step < d.end)] = d.share
    _fill(tab, kernel.TAB_SLOTS, "ref_pos", table.pose[:n, :, :3, 3])
    _fill(tab, kernel.TAB_SLOTS, "ref_rot_t", np.swapaxes(table.pose[:n, :, :3, :3], -1, -2))
    _fill(tab, kernel.TAB_SLOTS, "ref_vel", table.velocity[:n])
    _fill(tab, kernel.TAB_SLOTS, "ref_acc", table.acceleration[:n])
    _fill(tab, kernel.TAB_SLOTS, "hand_target", h_target[:n])
    _fill(tab, kernel.TAB_SLOTS, "hand_target_vel", h_target_vel[:n])
    _fill(tab, kernel.TAB_SLOTS, "share", share_t)
    _fill(tab, kernel.TAB_SLOTS, "noise", sensor_noise.draws(n))
    for p, d in enumerate(pushes):
        tab[:, kernel.T_PUSH + p] = (d.start <= t_step) & (t_step < d.end)
    par = np.zeros(kernel.PAR_SLOTS["_size"][0] + 6 * len(pushes))
    for name, value in (
        ("gravity", pm.gravity.linear),
        ("q_rest", torque_law.q_rest),
        ("kn", torque_law.kn),
        ("dn", torque_law.dn),
        ("mass", torque_law.mass),
        ("dv", torque_law.dv),
        ("tc", torque_law.tc),
        ("vs", torque_law.vs),
        ("inv_mass", mpic.per_mass(np.ones(12))),
        ("ulim", ulim),
        ("tau_max", tau_max),
        ("f_nom", f_nom),
        ("weight", weight),
        ("hand_k", hands.stiffness),
        ("hand_d", hands.damping),
        ("dt", dt),
        ("dob_gain", dt / cfg.disturbance_observer if dob else 0.0),
        ("hand_weight", scene._hand_weight),
        ("ft_a", scene._ft_a),
        ("ft_b", scene._ft_b),
        ("bias", sensor_noise.bias),
    ):
        _fill(par, kernel.PAR_SLOTS, name, value)
    for p, d in enumerate(pushes):
        par[kernel.P_PUSH + 6 * p : kernel.P_PUSH + 6 * p + 6] = d.force
    ix = np.zeros(kernel.IX_SLOTS["_size"][0] + len(pushes), dtype=np.int64)
    for name, value in (
        ("qadr", scene.joints.qpos_adr),
        ("dadr", scene.joints.dof_adr),
        ("act", scene.joints.actuator_id),
        ("ee_site", [int(scene.model.site(f"{side}_ee").id) for side in SIDES]),
        ("human_site", scene.human_site),
        ("ft_site", scene._ft_sites),
        ("ft_adr", scene._ft_adr),
        ("obj_body", obj_body),
        ("obj_qadr", oq),
        ("obj_dadr", scene.object_dof),
        ("lag", lag),
        ("lambda_law", lambda_law),
        ("sensor", sensor_wrench),
        ("dob", dob),
        ("law_affine", affine is not None),
        ("friction", torque_law._friction),
        ("n_push", len(pushes)),
    ):
        _fill(ix, kernel.IX_SLOTS, name, value)
    for p, d in enumerate(pushes):
        ix[kernel.I_PUSH + p] = obj_body if d.target == "object" else push_body[d.target]
    law, gain = affine if affine is not None else (np.zeros((12, 49)), np.zeros((12, 24)))
    rec = np.zeros((n, kernel.REC_SLOTS["_size"][0]))
    ws = np.zeros(kernel.WS_SLOTS["_size"][0])
    x_state = _view(ws, "x", (2, 12))
    x_flat = x_state.reshape(-1)  # a view
    wrench, nominal, f_acc = (_view(ws, k, (2, 6)) for k in ("wrench", "nominal", "f_acc"))
    jac, minv = _view(ws, "jac", (2, 6, 7)), _view(ws, "minv", (2, 7, 7))
    jdqd, q_meas, v_meas = _view(ws, "jdqd", (2, 6)), _view(ws, "q", (14,)), _view(ws, "v", (14,))
    nle, delta2 = _view(ws, "nle", (14,)), _view(ws, "delta", (2, 6))
    i_finite = kernel.WS_SLOTS["finite"][0]
    u_law, wrench_raw = _view(ws, "u_law", (12,)), _view(ws, "wrench_raw", (2, 6))
    ref_acc = table.acceleration.reshape(-1, 12)
    mj_arrays = (md.qpos, md.qvel, md.sensordata, md.site_xpos, md.site_xmat, md.xipos, md.xmat)
    qpos, qvel, sdata, sxpos, sxmat, xipos, xmat = mj_arrays
    xfrc, ctrl = md.xfrc_applied, md.ctrl
    pre_args = (qpos, qvel, sdata, sxpos, sxmat, xipos, ix, par, chain, tab, rec, ws)
    post_args = (qpos, qvel, sxpos, xipos, xmat, xfrc, ctrl, ix, par, law, gain, tab, rec, ws)
    step_args = (*mj_arrays, xfrc, ctrl, ix, par, chain, law, gain, tab, rec, ws)
    servo_pre, servo_post, servo_step = kern.servo_pre, kern.servo_post, kern.servo_step

    mpc_t: list[float] = []
    mpc_status: list[str] = []
    mpc_solve: list[float] = []
    mpc_wall: list[float] = []
    mpc_u: list[np.ndarray] = []
    injected = 0
    failure = ""

    # Initial wrench: gravity compensation only, then forward for consistent sensors.
    scene.joints.set_ctrl(md, robot.gravity(q0))
    mujoco.mj_forward(mm, md)

    steps_done = 0
    loop0, cpu0 = time.perf_counter(), time.process_time()
    for i in range(n):
        t = i * dt
        if not sensor_wrench:
            wrench_raw[:] = scene.constraint_wrenches()
        tick = i % every == 0
        if not (tick or affine is None):
            err = servo_step(i, *step_args)
        else:
            err = servo_pre(i, *pre_args)
            if tick:  # ---- MPIC tick
                if ws[i_finite] != 1.0:  # X and the wrench all finite
                    failure = f"non-finite state at t={t:.3f} s"
                    break
                if on_grid:
                    rows = slice(i, i + stride * mpic.horizon + 1, stride)
                    window = ReferenceWindow(table.velocity[rows], table.acceleration[rows][:-1])
                else:
                    win = ref.sample(t + k_idx)
                    window = ReferenceWindow(win.velocity, win.acceleration[:-1])
                w0 = time.perf_counter()
                fail = SolveStatus.INJECTED_TIMEOUT if any(d.active(t) for d in timeouts) else None
                joints = None
                if needs_joints:
                    torque_law.update(jac, minv)
                    t_map, t_0 = torque_law.affine(jdqd, q_meas, v_meas, nle)
                    minv_full = np.zeros((14, 14))
                    minv_full[:7, :7], minv_full[7:, 7:] = minv
                    joints = JointTerms(
                        q_meas.copy(), v_meas.copy(), minv_full, nle.copy(), t_map, t_0
                    )
                res = mpic.step(
                    t,
                    x_state.copy(),
                    force=wrench.copy(),
                    reference=window,
                    desired_force=nominal.copy(),
                    force_acceleration=f_acc.copy() if lambda_law else None,
                    fail=fail,
                    joints=joints,
                )
                mpc_wall.append(getattr(res, "step_time_s", 0.0) or (time.perf_counter() - w0))
                mpc_t.append(t)
                mpc_solve.append(res.solve_time_s)
                mpc_u.append(res.u)
                mpc_status.append(res.status.value)
                injected += int(fail is not None)
                ix[kernel.I_FB] = bool(res.fallback)
                # the part of the MPC's correction (or of its fallback command) beyond the box
                # clip of the law, which the servo re-applies at 1 kHz (with only the box
                # binding the QP's optimum *is* the clipped law, so delta is then 0)
                np.subtract(
                    res.u, np.minimum(np.maximum(res.u_impedance, -ulim2), ulim2), out=delta2
                )
            if affine is None:  # a task the kernel cannot evaluate: the MPIC's own law
                wr = mpic.per_mass(wrench.reshape(-1))
                u_law[:] = mpic.servo_law(
                    x_flat,
                    ref_acc[i],
                    f_acc.reshape(-1) if lambda_law else wr,
                    wr,
                    mpic.per_mass(nominal.reshape(-1)),
                )
            servo_post(i, *post_args)

        mujoco.mj_step(mm, md)
        steps_done = i + 1
        if not err <= cfg.divergence_limit:
            failure = (
                f"tracking error {err:.3f} m > divergence_limit "
                f"{cfg.divergence_limit} m at t={t:.3f} s"
            )
            break
        if i % 50 == 0:
            w = scene.warnings()
            if w:
                failure = f"MuJoCo warning {w} at t={t:.3f} s"
                break
            if progress is not None and i % 100 == 0:
                progress(i / n)
    loop_wall = time.perf_counter() - loop0
    loop_cpu = time.process_time() - cpu0
    warnings = scene.warnings()
    if warnings and not failure:
        failure = f"MuJoCo warning {warnings}"
    if progress is not None:
        progress(1.0)

    k = steps_done
    t_rec = times[:k]
    rec_pos, rec_rot = _record(rec, "pos", (2, 3)), _record(rec, "rot", (2, 3, 3))
    rec_tau, rec_q, rec_cmd = (_record(rec, name, (14,)) for name in ("tau", "q", "cmd"))
    rec_w, rec_hf = _record(rec, "wrench", (2, 6)), _record(rec, "hand_force", (2, 3))
    rec_share, rec_objq = _record(rec, "share", ()), _record(rec, "object_q", (7,))
    rec_fb, rec_u = _record(rec, "fallback", ()) != 0.0, _record(rec, "u", (2, 6))
    clipped_steps = int(ix[kernel.I_CLIPS])
    clipped_samples = int(ix[kernel.I_CLIPN])
    pose = np.zeros((k, 2, 4, 4))
    pose[:, :, :3, :3] = rec_rot[:k]
    pose[:, :, :3, 3] = rec_pos[:k]
    pose[:, :, 3, 3] = 1.0
    rec_obj = np.zeros((k, 4, 4))
    if k:
        rec_obj[:, :3, :3] = Rotation.from_quat(rec_objq[:k, 3:7], scalar_first=True).as_matrix()
    rec_obj[:, :3, 3] = rec_objq[:k, :3]
    rec_obj[:, 3, 3] = 1.0
    ref_pose = table.pose[:k]
    track = np.linalg.norm(pose[:, :, :3, 3] - ref_pose[:, :, :3, 3], axis=-1)
    track_ang = _angle_deg(ref_pose[:, :, :3, :3], pose[:, :, :3, :3])
    rel_pos, rel_ang = relative_pose_error(pose) if k else (np.zeros(0), np.zeros(0))
    ratio = np.max(np.abs(rec_cmd[:k]) / tau_max, axis=1) if k else np.zeros(0)

    # ---- human skeleton along the transition (post-processing: it does not act back)
    h_t, h_q, h_s, h_w, h_e = _human_series(
        human, human_frame, human_q_init, human_q_target, cfg, rec_obj[:k], t_rec, hp, ref, obj0
    )

    solve = np.array(mpc_solve)
    step_wall = np.array(mpc_wall)
    counts = Counter(mpc_status)
    fallbacks = sum(c for s_, c in counts.items() if not SolveStatus(s_).ok)
    summary: dict[str, Any] = {
        "status": "ok" if not failure else f"failed: {failure}",
        "simulated_time_s": k * dt,
        "max_tracking_error_m": float(track.max()) if k else math.nan,
        "max_tracking_angle_deg": float(track_ang.max()) if k else math.nan,
        "final_position_error_m": float(
            np.max(np.linalg.norm(pose[-1, :, :3, 3] - ee_target[:, :3, 3], axis=-1))
        )
        if k
        else math.nan,
        "final_angle_error_deg": float(
            np.max(_angle_deg(ee_target[:, :3, :3], pose[-1, :, :3, :3]))
        )
        if k
        else math.nan,
        "final_object_position_error_m": float(np.linalg.norm(rec_obj[k - 1, :3, 3] - obj1[:3, 3]))
        if k
        else math.nan,
        "final_object_angle_deg": float(_angle_deg(obj1[:3, :3], rec_obj[k - 1, :3, :3]))
        if k
        else math.nan,
        "max_relative_pose_error_m": float(rel_pos.max()) if k else math.nan,
        "max_relative_angle_deg": float(rel_ang.max()) if k else math.nan,
        "max_torque_ratio": float(ratio.max()) if k else math.nan,
        "torque_clipped_steps": clipped_steps,
        "torque_clipped_samples": clipped_samples,
        "mpc_ticks": len(mpc_t),
        "qp_solves": int(mpic.stats.qp_solves),
        "mpc_status_counts": dict(counts),
        "fallbacks": int(fallbacks),
        "injected_timeouts": injected,
        "fallback_steps": int(rec_fb[:k].sum()),
        "fallback_causes": dict(mpic.stats.fallback_causes),
        "fallback_commands": dict(mpic.stats.fallback_commands),
        "mpc_solve_time_us": _stats_us(solve[solve > 0]),
        "mpc_step_time_us": _stats_us(step_wall),
        "human_score_initial": float(h_w[0]) if h_w.size else math.nan,
        "human_score_final": float(h_w[-1]) if h_w.size else math.nan,
        "human_score_max": float(h_w.max()) if h_w.size else math.nan,
        "max_human_force_n": float(np.linalg.norm(rec_hf[:k], axis=-1).max()) if k else math.nan,
        "real_time_factor": (k * dt / loop_wall) if loop_wall > 0 else math.nan,
        "loop_wall_time_s": loop_wall,
        "loop_cpu_time_s": loop_cpu,
        "wall_time_s": time.perf_counter() - wall0,
        "mujoco_warnings": dict(warnings),
        "plant": cfg.plant.as_dict(),
    }
    return CoCarryResult(
        t=t_rec,
        ee_pose=pose,
        ee_ref_pose=ref_pose,
        tracking_error=track,
        tracking_angle_deg=track_ang,
        relative_position_error=rel_pos,
        relative_angle_deg=rel_ang,
        q=rec_q[:k],
        tau=rec_tau[:k],
        tau_command=rec_cmd[:k],
        torque_ratio=ratio,
        wrist_wrench=rec_w[:k],
        human_force=rec_hf[:k],
        human_share=rec_share[:k],
        object_pose=rec_obj[:k],
        fallback=rec_fb[:k],
        u=rec_u[:k],
        mpc_t=np.array(mpc_t),
        mpc_status=mpc_status,
        mpc_solve_time_s=solve,
        mpc_step_time_s=step_wall,
        mpc_u=np.array(mpc_u).reshape(-1, 2, 6),
        human_t=h_t,
        human_q=h_q,
        human_score=h_s,
        human_worst=h_w,
        human_ik_error=h_e,
        summary=summary,
        warnings=dict(warnings),
        object_target=obj1,
        ee_target=ee_target,
        config=cfg,
    )


def _servo_kernel(name: str | None):
    if name is None:
        return kernel.active()
    if name == "python":
        return kernel.PLAIN
    if name == "numba":
        if not kernel.numba_available():
            raise InputError("servo_kernel='numba': numba is not available (or ERGOTASKS_NO_NUMBA)")
        return kernel.compiled()
    raise InputError(f"servo_kernel={name!r}; valid: None, 'numba', 'python'")


def _affine_servo_law(mpic: MPIC) -> tuple[np.ndarray, np.ndarray] | None:
    """The MPIC's 1 kHz law u*(X) = servo_law(x, a_ref, f, w, fd) as the affine map the kernel
    evaluates, ``u* = H [1, a_ref, f, w, fd] - G x``: (H (12, 49), G (12, 24)), read off
    ``servo_law`` itself at the zero input and the unit vectors (exact: the law is affine in
    these whenever every task's offset is, :attr:`MPIC.servo_map`). None when a
    task's offset is some other function (no ``offset_coefficients``): the loop then calls
    ``servo_law`` every step."""
    if mpic.servo_map is None:
        return None
    nx, nu = 24, 12
    zero_x, zero_u = np.zeros(nx), np.zeros(nu)

    def law(x=zero_x, a=zero_u, f=zero_u, w=zero_u, fd=zero_u):
        return mpic.servo_law(x, a, f, w, fd)

    c0 = law()
    eye_x, eye_u = np.eye(nx), np.eye(nu)
    gain = -np.column_stack([law(x=e) - c0 for e in eye_x])
    cols = [c0]
    for key in ("a", "f", "w", "fd"):
        cols += [law(**{key: e}) - c0 for e in eye_u]
    return np.ascontiguousarray(np.column_stack(cols)), np.ascontiguousarray(gain)


def _fill(arr: np.ndarray, slots: dict, name: str, value: Any) -> None:
    """Write ``value`` into the slot ``name`` of a packed kernel argument (last axis)."""
    a, b = slots[name]
    arr[..., a:b] = np.asarray(value, dtype=arr.dtype).reshape(*arr.shape[:-1], b - a)


def _view(ws: np.ndarray, name: str, shape: tuple[int, ...]) -> np.ndarray:
    a, b = kernel.WS_SLOTS[name]
    return ws[a:b].reshape(shape)


def _record(rec: np.ndarray, name: str, shape: tuple[int, ...]) -> np.ndarray:
    a, b = kernel.REC_SLOTS[name]
    return np.ascontiguousarray(rec[:, a:b]).reshape(len(rec), *shape)


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice when it is a contiguous range (views instead of copies)."""
    idx = np.asarray(idx)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _stats_us(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {"n": 0, "median": math.nan, "p95": math.nan, "max": math.nan}
    us = x * 1e6
    return {
        "n": int(us.size),
        "median": float(np.median(us)),
        "p95": float(np.percentile(us, 95)),
        "max": float(us.max()),
    }


def _human_series(
    human,
    frame,
    q_init,
    q_target,
    cfg: CoCarryConfig,
    obj_poses,
    t_rec,
    hp,
    ref: ObjectMinJerk,
    obj0: np.ndarray,
):
    empty = (np.zeros(0), np.zeros((0, 2, 4)), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)))
    if human is None or len(t_rec) == 0:
        return empty
    hp_h = np.c_[hp, np.ones(2)]
    if frame is None:
        wrists0 = (obj0 @ hp_h.T).T[:, :3]
        frame = facing_frame(wrists0, obj0[:3, 3])
    tracker = SkeletonTracker(human, frame, q_init, q_target, variant=cfg.score_variant)
    every = max(1, int(round(cfg.human_period / cfg.dt)))
    idx = np.arange(0, len(t_rec), every)
    phase = ref.phase(t_rec[idx])
    qs, scores, worst, errs = [], [], [], []
    for j, s in zip(idx, phase, strict=True):
        wrists = (obj_poses[j] @ hp_h.T).T[:, :3]
        smp = tracker.track(wrists, float(s))
        qs.append(smp.q)
        scores.append(smp.score)
        worst.append(smp.worst)
        errs.append(smp.wrist_error)
    return t_rec[idx], np.array(qs), np.array(scores), np.array(worst), np.array(errs)
