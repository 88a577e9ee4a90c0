"""Scenario value objects: frozen, typed dataclasses built once by :mod:`.loader`.

Nothing here reads files or dicts; the loader validates a YAML file and builds these objects,
and the rest of ergotasks only sees them. Every vector is a tuple of floats (immutable), every
mapping a read-only :class:`types.MappingProxyType`. Units: metres, kilograms, seconds,
newtons; angles in radians except ``subject.joint_angles_deg`` (degrees, the unit people write
postures in). The field documentation, the YAML keys and the defaults are listed in
``scenarios/README.md``.

Frames (``scenarios/README.md``, "Frames"):

* **scene frame** W: origin on the floor below the human's shoulder midpoint, x forward (the
  human's facing direction), y to the human's left, z up. Object and robot poses are in W.
* **torso frame** (:mod:`ergotasks.human.torso`): W translated up to the shoulder midpoint,
  ``p_W = p_torso + [0, 0, shoulder_height]``, same axes. The load direction and the posture
  optimisation live there (the rotation is the identity, so a direction is the same in both).
* **object frame** O: origin at the centre of the object's bounding box, axes along its edges,
  ``size = (x, y, z)`` the full edge lengths; human and robot grasps are given in O.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from ergotasks.control.mpic import COCARRY_GAINS
from ergotasks.exceptions import InputError
from ergotasks.human.trunk import SHOULDER_HEIGHT_FRACTION as _SHOULDER_HEIGHT_FRACTION
from ergotasks.rotations import matrix_to_quat, rpy_to_matrix

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

#: The six joint centres every subject needs, in this order.
JOINT_CENTRES = (
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
)
SIDES = ("left", "right")

#: Object shapes. Only the bounding box enters the computations; the shape selects the
#: default robot grasps (tables are held at the top) and the drawing.
SHAPES = ("box", "table", "corner_table", "screen")
REFERENCE_TYPES = ("minjerk", "toppra")
CONTROLLER_SOLVERS = ("proxsuite", "daqp", "closed_form")
RECORDING_FORMATS = ("csv", "c3d", "trc", "bvh")
LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
DISTURBANCE_TYPES = ("push", "load_share", "qp_timeout")
PUSH_TARGETS = ("left", "right", "object")

#: Shoulder (acromion) height as a fraction of body height, Drillis and Contini (1966) in
#: D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Fig. 4.1
#: (:mod:`ergotasks.human.trunk`, with the other heights of that figure).
SHOULDER_HEIGHT_FRACTION = _SHOULDER_HEIGHT_FRACTION
#: Upper arm + forearm as a fraction of body height (same source: 0.186 + 0.146), used to
#: estimate the height of a subject known only from markers.
ARM_LENGTH_FRACTION = 0.186 + 0.146

#: Initial posture of a subject given only by its height [deg], q1..q4 for both arms:
#: 10 deg abduction, 25 deg flexion, no rotation, elbow flexed 100 deg (q4 + 90 deg); the
#: forearms point forward and slightly up, as when holding a box in front of the body.
DEFAULT_POSTURE_DEG: tuple[float, float, float, float] = (10.0, 25.0, 0.0, 10.0)

DEFAULT_GRASP_TOLERANCE = 0.08
"""How far [m] a grasp point may lie outside the object's bounding box: the wrist joint centre
sits up to about a hand's thickness from the surface it holds."""

HUMAN_GRASP_MISMATCH = 0.02
"""Largest accepted distance [m] between a human grasp point (placed by the object pose) and
the wrist that holds it, and between the grasp and wrist separations."""


# ------------------------------------------------------------------------------ rotations
def rotation_from_rpy(rpy: Vec3) -> np.ndarray:
    """URDF roll-pitch-yaw [rad]: R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes x, y, z)."""
    return rpy_to_matrix(rpy)


def rotation_from_quaternion(q: Quat) -> np.ndarray:
    """Rotation matrix of the quaternion (w, x, y, z); it is normalised first (must be non-zero)."""
    w, x, y, z = np.asarray(q, dtype=float) / _quat_norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _quat_norm(q: Quat) -> float:
    n = float(np.linalg.norm(np.asarray(q, dtype=float)))
    if not (np.isfinite(n) and n > 1e-9):
        raise InputError(f"quaternion must be finite and non-zero, got {q!r}")
    return n


def quaternion_from_rotation(rot: np.ndarray) -> Quat:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix."""
    return tuple(float(v) for v in matrix_to_quat(rot))  # type: ignore[return-value]


def _tuple(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(values, dtype=float).reshape(-1))


# ------------------------------------------------------------------------------ poses
@dataclass(frozen=True)
class Pose:
    """A rigid pose: position [m] and unit quaternion (w, x, y, z), w >= 0.

    ``p_parent = rotation @ p_child + position``.
    """

    position: Vec3
    quaternion_wxyz: Quat = (1.0, 0.0, 0.0, 0.0)

    @classmethod
    def from_matrix(cls, pose: np.ndarray) -> Pose:
        """From a 4x4 homogeneous matrix."""
        pose = np.asarray(pose, dtype=float)
        return cls(_tuple(pose[:3, 3]), quaternion_from_rotation(pose[:3, :3]))  # type: ignore[arg-type]

    @classmethod
    def from_rotation(cls, rotation: np.ndarray, position: Vec3) -> Pose:
        """From a rotation matrix and a position [m]."""
        return cls(_tuple(position), quaternion_from_rotation(rotation))  # type: ignore[arg-type]

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation matrix."""
        return rotation_from_quaternion(self.quaternion_wxyz)

    @property
    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix ``[[R, p], [0, 0, 0, 1]]``."""
        out = np.eye(4)
        out[:3, :3] = self.rotation
        out[:3, 3] = self.position
        return out


@dataclass(frozen=True)
class PointPair:
    """Left and right points [m] (human grasps, in the object frame)."""

    left: Vec3
    right: Vec3

    def side(self, side: str) -> Vec3:
        """The point of ``side``."""
        return self.left if side == "left" else self.right

    def as_array(self) -> np.ndarray:
        """(2, 3) array, rows left, right."""
        return np.array([self.left, self.right], dtype=float)


@dataclass(frozen=True)
class PosePair:
    """Left and right poses (robot grasps in the object frame, robot hands in the scene)."""

    left: Pose
    right: Pose

    def side(self, side: str) -> Pose:
        """The pose of ``side``."""
        return self.left if side == "left" else self.right

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) 4x4 matrices."""
        return self.left.matrix, self.right.matrix


# ------------------------------------------------------------------------------ subject
@dataclass(frozen=True)
class HeightSubject:
    """A subject known by its body height; the initial posture is :data:`DEFAULT_POSTURE_DEG`.

    Attributes:
        height: Body height [m] (segment lengths: :meth:`HumanModel.from_height`).
        mass: Body mass [kg].
        shoulder_height: Height of the shoulder midpoint above the floor [m]; ``None``:
            :data:`SHOULDER_HEIGHT_FRACTION` times the height (with ``body_deg``: from the
            body, its lower ankle :data:`ergotasks.human.trunk.ANKLE_HEIGHT_FRACTION` H above
            the floor).
        body_deg: A whole body (:meth:`ergotasks.human.trunk.BodyGeometry.from_height`) in
            this posture: joint name (:data:`ergotasks.human.trunk.JOINT_NAMES`) -> angle
            [deg], the others 0 (standing upright); ``None``: arms only. Only with
            ``optimization.trunk``.
    """

    height: float
    mass: float = 70.0
    shoulder_height: float | None = None
    body_deg: Mapping[str, float] | None = None
    kind: ClassVar[str] = "height"

    @property
    def q_left_deg(self) -> tuple[float, ...]:
        """Initial left-arm posture [deg]."""
        return DEFAULT_POSTURE_DEG

    @property
    def q_right_deg(self) -> tuple[float, ...]:
        """Initial right-arm posture [deg]."""
        return DEFAULT_POSTURE_DEG


@dataclass(frozen=True)
class JointAnglesSubject:
    """A subject of given height in a given posture.

    Attributes:
        height, mass, shoulder_height, body_deg: As :class:`HeightSubject`.
        q_left_deg, q_right_deg: q1..q4 of each arm [deg] (:mod:`ergotasks.human.arm`
            conventions), inside :data:`ergotasks.human.arm.JOINT_LIMITS`.
    """

    height: float
    q_left_deg: tuple[float, float, float, float]
    q_right_deg: tuple[float, float, float, float]
    mass: float = 70.0
    shoulder_height: float | None = None
    body_deg: Mapping[str, float] | None = None
    kind: ClassVar[str] = "joint_angles"


@dataclass(frozen=True)
class MarkersSubject:
    """A subject given by the six joint centres of one frame.

    Attributes:
        markers: ``left_shoulder`` ... ``right_wrist`` -> position [m], any world frame whose
            vertical is ``up``. Segment lengths and the torso frame come from them.
        up: World vertical of the marker frame.
        mass: Body mass [kg].
        shoulder_height: Shoulder midpoint above the floor [m]; ``None``: estimated from the
            arm length (:data:`ARM_LENGTH_FRACTION`, :data:`SHOULDER_HEIGHT_FRACTION`).
    """

    markers: Mapping[str, Vec3]
    up: Vec3 = (0.0, 0.0, 1.0)
    mass: float = 70.0
    shoulder_height: float | None = None
    kind: ClassVar[str] = "markers"


@dataclass(frozen=True)
class RecordingSubject:
    """A subject taken from one frame of a marker recording.

    Attributes:
        file: Absolute path of the recording; ``None`` means "given on the command line"
            (``load(path, overrides={"subject.recording.file": ...})``).
        frame: Frame index (negative counts from the end, Python style).
        format: One of :data:`RECORDING_FORMATS`; ``None`` only while ``file`` is ``None``.
        markers: A marker set's name or a mapping YAML's absolute path (any format; see
            :func:`ergotasks.io.markers.load_marker_set`), or, not CSV, joint centre ->
            marker labels averaged into it (joints not listed use their own name); ``None``:
            detected from the labels (:func:`ergotasks.io.markers.read_marked`).
        units: Length unit (``m``, ``cm``, ``mm``, ``auto``) overriding the file's
            (``None``: the file's, metres for CSV, from segment lengths for BVH).
        up: World vertical of the recording (a BVH file, y up by convention, is turned to
            z up when this is z).
        mass, shoulder_height: As :class:`MarkersSubject`.
    """

    file: Path | None
    frame: int
    format: str | None = None
    markers: Mapping[str, tuple[str, ...]] | str | None = None
    units: str | None = None
    up: Vec3 = (0.0, 0.0, 1.0)
    mass: float = 70.0
    shoulder_height: float | None = None
    kind: ClassVar[str] = "recording"


Subject = HeightSubject | JointAnglesSubject | MarkersSubject | RecordingSubject


# ------------------------------------------------------------------------------ object
@dataclass(frozen=True)
class ObjectSpec:
    """The carried object.

    Attributes:
        shape: One of :data:`SHAPES`.
        size: Bounding-box edge lengths (x, y, z) [m] in the object frame, each > 0.
        mass: Mass [kg], > 0.
        pose: Initial pose in the scene frame; ``None``: derived from the initial wrists
            (:func:`ergotasks.scenario.scene.resolve`).
        human_grasps: Human wrist points in the object frame; ``None``: where the wrists are.
        robot_grasps: Robot hand poses in the object frame; ``None``:
            :meth:`default_robot_grasps` (unless ``robot.ee_init`` is given).
        human_load_share: Fraction of the object's weight the human carries, in [0, 1].
        grasp_tolerance: How far a grasp point may lie outside the bounding box [m].
    """

    shape: str
    size: Vec3
    mass: float
    pose: Pose | None = None
    human_grasps: PointPair | None = None
    robot_grasps: PosePair | None = None
    human_load_share: float = 0.5
    grasp_tolerance: float = DEFAULT_GRASP_TOLERANCE

    @property
    def weight(self) -> float:
        """m g [N] (g = 9.81 m/s^2)."""
        return 9.81 * self.mass

    def outside_distance(self, point: Vec3 | np.ndarray) -> float:
        """Distance [m] from an object-frame point to the bounding box (0 on or inside)."""
        half = 0.5 * np.asarray(self.size)
        excess = np.maximum(np.abs(np.asarray(point, dtype=float)) - half, 0.0)
        return float(np.linalg.norm(excess))

    def default_robot_grasps(self) -> PosePair:
        """Robot grasps when none are given: squeeze the two lateral faces near the far end.

        The robot stands at the object's +x end facing it (robot base yaw pi), so the robot's
        left hand holds the -y face and its right hand the +y face, each 0.1 m (at most a
        quarter of the depth) in from the +x end, at mid height (boxes, screens) or 0.02 m
        below the top (tables). Each hand's approach axis (z) points into the object, its x
        axis toward the human (-x of the object) and y = z x x; these are the CURI hand
        orientations of its home posture rounded to the object's axes.
        """
        sx, sy, sz = self.size
        x = 0.5 * sx - min(0.1, 0.25 * sx)
        z = 0.5 * sz - min(0.02, 0.25 * sz) if self.shape in ("table", "corner_table") else 0.0
        left_rot = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
        right_rot = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
        return PosePair(
            Pose.from_rotation(left_rot, (x, -0.5 * sy, z)),
            Pose.from_rotation(right_rot, (x, 0.5 * sy, z)),
        )


# ------------------------------------------------------------------------------ robot
@dataclass(frozen=True)
class RobotSpec:
    """The robot partner (CURI) placement and initial hands.

    Attributes:
        base_position: CURI ``torso_base`` in the scene frame [m] (z: base height).
        base_yaw: Base rotation about the vertical [rad]; pi faces the human.
        torso_length: CURI torso link length [m] (arm mount height above the base).
        ee_init: Initial hand poses in the scene frame; ``None``: object pose times the
            robot grasps.
        base_auto: ``robot: {base: auto}``: the pipeline moves the base from
            ``base_position`` for reachability and torque margin
            (:mod:`ergotasks.robot.placement`).
    """

    base_position: Vec3 = (1.2, 0.0, 0.0)
    base_yaw: float = math.pi
    torso_length: float = 1.0
    ee_init: PosePair | None = None
    base_auto: bool = False

    @property
    def base_pose(self) -> np.ndarray:
        """4x4 pose of the robot base in the scene frame."""
        out = np.eye(4)
        out[:3, :3] = rotation_from_rpy((0.0, 0.0, self.base_yaw))
        out[:3, 3] = self.base_position
        return out

    def curi_params_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`robots.curi.build.CuriParams` that place CURI so that
        its world frame is the scene frame."""
        return {
            "torso_position": self.base_position,
            "torso_yaw": self.base_yaw,
            "torso_length": self.torso_length,
        }


# ------------------------------------------------------------------------------ parameters
@dataclass(frozen=True)
class OptimizationSpec:
    """Posture optimisation (paper eq. 8); defaults: :data:`ergotasks.posture.problem.DEFAULTS`.

    Attributes:
        alpha, beta, gamma: Weights of the ergonomic, manipulability and posture terms (>= 0).
        m0: Reference force manipulability [1/m] (>= 0).
        eps: Wrist-distance band half-width [m] (>= 0).
        variant: Continuous ergonomic score (``paper``, ``linear``, ``banded``).
        reading: Manipulability reading (``axis``, ``radius``).
        load_direction: Unit load direction in the torso (= scene) frame.
        backend: Posture back end (``placo``, ``mink``, ``reference``).
        trunk: Optimise the trunk with the arms (:mod:`ergotasks.posture.trunk`); needs a
            whole-body subject (``subject.body_deg`` or a full-body recording).
        trunk_weight: w_T of the trunk score (``None``:
            :data:`ergotasks.posture.trunk.TRUNK_DEFAULTS`).
    """

    alpha: float
    beta: float
    gamma: float
    m0: float
    eps: float
    variant: str
    reading: str
    load_direction: Vec3
    backend: str
    trunk: bool = False
    trunk_weight: float | None = None

    def problem_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`ergotasks.posture.problem.PostureProblem` (all but
        ``model`` and ``q_init``)."""
        return {
            "alpha": self.alpha,
            "beta": self.beta,
            "gamma": self.gamma,
            "m0": self.m0,
            "eps": self.eps,
            "variant": self.variant,
            "reading": self.reading,
            "load_direction": np.array(self.load_direction),
        }


@dataclass(frozen=True)
class ReferenceSpec:
    """Robot reference trajectory: ``type`` (``minjerk``, ``toppra``), motion ``duration`` [s]
    (> 0), ``start_time`` [s] (>= 0, the robot holds still before it) and ``speed_fraction``
    (0..1; 0: off): the simulated transfer is lengthened, if needed, until no hand velocity
    component of the reference exceeds this fraction of the controller's velocity bound
    (:func:`ergotasks.sim.cocarry.speed_limited_duration`)."""

    type: str = "minjerk"
    duration: float = 3.0
    start_time: float = 0.5
    speed_fraction: float = 0.7


@dataclass(frozen=True)
class GainsSpec:
    """MPIC gains per unit mass; each a float or a ``dim``-tuple (per error component).
    Defaults: :data:`ergotasks.control.mpic.COCARRY_GAINS` (6 components; a ``dim`` 3
    controller takes the first 3).

    Attributes:
        stiffness, damping: K_I = [K_p, K_d] [1/s^2], [1/s].
        coupling_stiffness, coupling_damping: K_C [1/s^2], [1/s].
        force_gain: K_F (dimensionless).
        mass: Apparent mass m [kg, kg m^2]: a measured wrench F is fed back as K_F F / m.
    """

    stiffness: float | tuple[float, ...] = COCARRY_GAINS["stiffness"]
    damping: float | tuple[float, ...] = COCARRY_GAINS["damping"]
    coupling_stiffness: float | tuple[float, ...] = COCARRY_GAINS["coupling_stiffness"]
    coupling_damping: float | tuple[float, ...] = COCARRY_GAINS["coupling_damping"]
    force_gain: float | tuple[float, ...] = COCARRY_GAINS["force_gain"]
    mass: float | tuple[float, ...] = COCARRY_GAINS["mass"]


#: The keys of ``controller.gains``: the fields of :class:`GainsSpec`, in order.
GAIN_KEYS = tuple(f.name for f in fields(GainsSpec))


@dataclass(frozen=True)
class BoundsSpec:
    """MPIC bounds per component, linear and angular; ``inf`` (YAML ``.inf``) means no bound.

    Defaults are those the co-carrying simulation was tuned with
    (:func:`ergotasks.sim.cocarry.default_mpic_params`): the wrist's small inertia makes
    rotational commands large, so the angular input bound is ten times the linear one.

    Attributes:
        u_max, u_max_angular: |u| [m/s^2], [rad/s^2].
        velocity_max, velocity_max_angular: |hand velocity| [m/s], [rad/s].
        tube, tube_angular: |tracking error| around the reference [m], [rad].
    """

    u_max: float = 60.0
    u_max_angular: float = 600.0
    velocity_max: float = 0.25
    velocity_max_angular: float = 1.0
    tube: float = 0.05
    tube_angular: float = 0.25

    def per_component(self, name: str, dim: int) -> tuple[float, ...]:
        """The ``dim`` per-component bound of ``name`` (``u_max``, ``velocity_max``, ``tube``)."""
        lin, ang = getattr(self, name), getattr(self, f"{name}_angular")
        return (lin,) * 3 + ((ang,) * 3 if dim == 6 else ())


#: The keys of ``controller.bounds``: the fields of :class:`BoundsSpec`, in order.
BOUND_KEYS = tuple(f.name for f in fields(BoundsSpec))


@dataclass(frozen=True)
class ControllerSpec:
    """The bimanual MPIC; defaults are those the co-carrying simulation was tuned with
    (:func:`ergotasks.sim.cocarry.default_mpic_params`), except the solver: ProxSuite, as in
    the paper's design (daqp is the faster peer, see ``bench/mpic.py``).

    ``dt`` is both the prediction step and the MPIC period in the simulation; the impedance
    law runs at the simulation rate in between.

    Attributes:
        horizon: Prediction steps N (>= 1).
        dt: Prediction step [s] (> 0, >= ``simulation.dt``).
        dim: Error components per arm, 3 (position) or 6 (pose).
        gains: :class:`GainsSpec`.
        coupling: Use the dual-arm coupling term.
        force_feedback: Use the force term.
        bounds: :class:`BoundsSpec`.
        solver: ``proxsuite``, ``daqp`` or ``closed_form``.
        move_blocks: Number of move-blocking blocks, ``None`` for none.
    """

    horizon: int = 20
    dt: float = 0.01
    dim: int = 6
    gains: GainsSpec = field(default_factory=GainsSpec)
    coupling: bool = True
    force_feedback: bool = True
    bounds: BoundsSpec = field(default_factory=BoundsSpec)
    solver: str = "proxsuite"
    move_blocks: int | None = None

    def mpic_params_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`ergotasks.control.mpic.MPICParams`."""
        g, b = self.gains, self.bounds

        def arr(v: float | tuple[float, ...]) -> float | np.ndarray:
            return np.array(v[: self.dim]) if isinstance(v, tuple) else v

        return {
            "dim": self.dim,
            "horizon": self.horizon,
            "dt": self.dt,
            "move_blocks": self.move_blocks,
            "stiffness": arr(g.stiffness),
            "damping": arr(g.damping),
            "coupling": self.coupling,
            "coupling_stiffness": arr(g.coupling_stiffness),
            "coupling_damping": arr(g.coupling_damping),
            "force_feedback": self.force_feedback,
            "force_gain": arr(g.force_gain),
            "mass": arr(g.mass),
            "input_limit": b.per_component("u_max", self.dim),
            "velocity_limit": b.per_component("velocity_max", self.dim),
            "tube": b.per_component("tube", self.dim),
            "solver": self.solver,
        }


@dataclass(frozen=True)
class PushDisturbance:
    """A force [N] (scene frame) on a robot hand (``left``/``right``) or on the ``object``,
    from ``time`` [s] for ``duration`` [s]."""

    time: float
    duration: float
    target: str
    force: Vec3
    type: ClassVar[str] = "push"


@dataclass(frozen=True)
class LoadShareDisturbance:
    """From ``time`` [s] the human carries ``share`` of the weight, reached linearly over
    ``duration`` [s] (0: a step)."""

    time: float
    share: float
    duration: float = 0.0
    type: ClassVar[str] = "load_share"


@dataclass(frozen=True)
class QPTimeoutDisturbance:
    """Every MPIC solve in [time, time + duration) counts as over its time budget (the
    controller falls back)."""

    time: float
    duration: float
    type: ClassVar[str] = "qp_timeout"


Disturbance = PushDisturbance | LoadShareDisturbance | QPTimeoutDisturbance


@dataclass(frozen=True)
class SimulationSpec:
    """MuJoCo co-carrying simulation: ``enabled``, ``duration`` [s], ``dt`` [s], the
    scripted ``disturbances`` (sorted by time) and the ``plant``: ``realistic`` (default:
    Franka-like joint friction and armature, a noisy, biased, delayed wrist sensor, a 20 %
    object-mass error; :mod:`ergotasks.sim.plant`) or ``ideal``."""

    enabled: bool = True
    duration: float = 6.0
    dt: float = 1e-3
    disturbances: tuple[Disturbance, ...] = ()
    plant: str = "realistic"


@dataclass(frozen=True)
class OutputsSpec:
    """What a run writes besides its report: ``plots`` (PNG figures), ``scene_html`` (a
    self-contained Meshcat scene) and ``muscles`` (muscle-activation estimates, about 0.5 s).
    All on by default; ``ergotasks run --no-muscles`` skips the muscles too."""

    plots: bool = True
    scene_html: bool = True
    muscles: bool = True


# ------------------------------------------------------------------------------ scenario
@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build it with :func:`ergotasks.scenario.load` or ``loads``.

    Attributes:
        name, description: Identification.
        subject, object, robot, optimization, reference, controller, simulation, outputs:
            The sections.
        source: The file it was read from (or the name given to ``loads``), for messages.
        overrides: The dotted-key overrides applied on top of the file, as given.
    """

    name: str
    description: str
    subject: Subject
    object: ObjectSpec
    robot: RobotSpec
    optimization: OptimizationSpec
    reference: ReferenceSpec
    controller: ControllerSpec
    simulation: SimulationSpec
    outputs: OutputsSpec
    source: str = field(default="<string>", compare=False)
    overrides: Mapping[str, Any] = field(
        default_factory=lambda: MappingProxyType({}), compare=False
    )

    def to_dict(self) -> dict[str, Any]:
        """JSON- and YAML-ready content, every default filled in.

        ``loads(yaml.safe_dump(s.to_dict()))`` gives back an equal scenario, except for an
        infinite controller bound: it is written as None (strict JSON), which loads back as
        the default. ``source`` and ``overrides`` are not part of it (add them to a report
        yourself).
        """
        s = self.subject
        subject: dict[str, Any] = {"mass": s.mass}
        if s.shoulder_height is not None:
            subject["shoulder_height"] = s.shoulder_height
        if isinstance(s, HeightSubject | JointAnglesSubject):
            subject["height"] = s.height
            if s.body_deg is not None:
                subject["body_deg"] = dict(s.body_deg)
        if isinstance(s, JointAnglesSubject):
            subject["joint_angles_deg"] = {"left": list(s.q_left_deg), "right": list(s.q_right_deg)}
        if isinstance(s, MarkersSubject):
            subject["markers"] = {k: list(v) for k, v in s.markers.items()}
            subject["up"] = list(s.up)
        if isinstance(s, RecordingSubject):
            rec: dict[str, Any] = {
                "file": None if s.file is None else str(s.file),
                "frame": s.frame,
                "format": s.format,
            }
            if isinstance(s.markers, str):
                rec["markers"] = s.markers
            elif s.markers is not None:
                rec["markers"] = {k: list(v) for k, v in s.markers.items()}
            if s.units is not None:
                rec["units"] = s.units
            subject["recording"] = rec
            subject["up"] = list(s.up)
        o = self.object
        obj: dict[str, Any] = {
            "shape": o.shape,
            "size": list(o.size),
            "mass": o.mass,
            "human_load_share": o.human_load_share,
            "grasp_tolerance": o.grasp_tolerance,
        }
        if o.pose is not None:
            obj["pose"] = _pose_dict(o.pose)
        if o.human_grasps is not None:
            obj["human_grasps"] = {
                "left": list(o.human_grasps.left),
                "right": list(o.human_grasps.right),
            }
        if o.robot_grasps is not None:
            obj["robot_grasps"] = _pose_pair_dict(o.robot_grasps)
        r = self.robot
        robot: dict[str, Any] = {
            "base": "auto"
            if r.base_auto
            else {"position": list(r.base_position), "yaw": r.base_yaw},
            "torso_length": r.torso_length,
        }
        if r.ee_init is not None:
            robot["ee_init"] = _pose_pair_dict(r.ee_init)
        opt = self.optimization
        c = self.controller

        def gain(v: float | tuple[float, ...]) -> float | list[float]:
            return list(v) if isinstance(v, tuple) else v

        def bound(v: float) -> float | None:
            return None if math.isinf(v) else v

        return {
            "name": self.name,
            "description": self.description,
            "subject": subject,
            "object": obj,
            "robot": robot,
            "optimization": {
                "alpha": opt.alpha,
                "beta": opt.beta,
                "gamma": opt.gamma,
                "m0": opt.m0,
                "eps": opt.eps,
                "variant": opt.variant,
                "reading": opt.reading,
                "load_direction": list(opt.load_direction),
                "backend": opt.backend,
                "trunk": opt.trunk,
                "trunk_weight": opt.trunk_weight,
            },
            "reference": {
                "type": self.reference.type,
                "duration": self.reference.duration,
                "start_time": self.reference.start_time,
                "speed_fraction": self.reference.speed_fraction,
            },
            "controller": {
                "horizon": c.horizon,
                "dt": c.dt,
                "dim": c.dim,
                "gains": {k: gain(getattr(c.gains, k)) for k in GAIN_KEYS},
                "coupling": c.coupling,
                "force_feedback": c.force_feedback,
                "bounds": {k: bound(getattr(c.bounds, k)) for k in BOUND_KEYS},
                "solver": c.solver,
                "move_blocks": c.move_blocks,
            },
            "simulation": {
                "enabled": self.simulation.enabled,
                "duration": self.simulation.duration,
                "dt": self.simulation.dt,
                "disturbances": [_disturbance_dict(d) for d in self.simulation.disturbances],
                "plant": self.simulation.plant,
            },
            "outputs": {
                "plots": self.outputs.plots,
                "scene_html": self.outputs.scene_html,
                "muscles": self.outputs.muscles,
            },
        }


def _pose_dict(p: Pose) -> dict[str, list[float]]:
    return {"position": list(p.position), "quaternion_wxyz": list(p.quaternion_wxyz)}


def _pose_pair_dict(p: PosePair) -> dict[str, dict[str, list[float]]]:
    return {"left": _pose_dict(p.left), "right": _pose_dict(p.right)}


def _disturbance_dict(d: Disturbance) -> dict[str, Any]:
    out: dict[str, Any] = {"type": d.type, "time": d.time}
    if isinstance(d, PushDisturbance):
        out.update(duration=d.duration, target=d.target, force=list(d.force))
    elif isinstance(d, LoadShareDisturbance):
        out.update(share=d.share, duration=d.duration)
    else:
        out.update(duration=d.duration)
    return out
