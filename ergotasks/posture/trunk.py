"""The trunk in the posture problem: eq. 8 over x = [q_l; q_r; theta] (11,) [rad].

theta = (flexion, lateral bending, axial rotation), the trunk joints of the whole-body model
(:mod:`ergotasks.human.trunk`, AAOS limits). The cost is eq. 8 plus the trunk's terms:

    alpha max(s_l, s_r)^2 + beta sum_a (m_a(q, theta) - m0)^2
      + gamma ||q - q_init||^2 + gamma_T ||theta - theta_init||^2 + w_T s_T(theta)^2

subject to the joint limits of the arms and of the trunk and the wrist band, with s_T the
continuous REBA trunk score (:class:`~ergotasks.tasks.trunk.TrunkScoreTask`).

Frames. The arm model (``arms.model``, the frame's shoulders) lives in the frame's torso
frame A (:meth:`PostureProblem.from_ik`). A is fixed on the thorax: its pose in the thorax's
``torso`` link is the constant offset ``T_A = T_torso(theta_init)^-1 T_ik`` (T_ik the IK
torso frame of the frame, T_torso the ``torso`` link of the whole-body fit), so at
theta_init everything is the recording's, and as theta changes the shoulders, elbows and
wrists move rigidly with the thorax (:meth:`TrunkBody.arm_frame`: robot targets follow the
new shoulders). In A the arm kinematics, arm scores and wrist distance do not depend on
theta (a rigid shoulder girdle: the wrist band is unaffected by the trunk); the load
direction does: u_A(theta) = R_A(theta)^T u_B with u_B the world load direction in the
pelvis (base) frame, du_A/dtheta_k = -R_A^T (omega_k x u_B), omega_k the axis of trunk joint
k in the base frame (:class:`~ergotasks.tasks.trunk.TrunkManipulabilityTask`).

The neck. No term of the cost depends on the neck angles (the arms hang from the thorax,
the trunk axis ends at the neck joint), so they are not variables of the QP: the optimised
posture's neck is chosen after the solve, in closed form (:meth:`TrunkBody.reposed_neck`):
the head keeps its orientation in the world (the person keeps looking where they looked),
clipped into the REBA neck band relative to the new trunk (1 deg inside its edges, the trunk
score's margin). So ``reba_neck`` of the optimum is 1 unless the neck's joint limits bind, and
never above the recording's: with the neck fixed to the thorax, straightening the trunk
turned the head with it and raised the neck score on 5 of 6 flexed frames of the shared
full-body recording (extension relative to the straightened trunk).

Back ends (:func:`solve_trunk`). placo and mink iterate the trust-region loop of
:mod:`ergotasks.posture.trust_region` on one QP per step (:func:`trunk_qp`: the tasks'
Gauss-Newton terms, the worst-arm epigraph with one plane per smooth piece of each arm's
score inside the trust box (:func:`~ergotasks.posture.backends.mink_backend.piece_points`),
the linearised band, the trunk limits, the box); placo solves it with its QP layer
(:class:`placo.Problem`), mink with :func:`mink.solve_ik` on a configuration whose degrees of
freedom are x and the epigraph variable; "reference" is scipy's SLSQP on the exact problem.
The placo and mink back ends of eq. 8 (:mod:`ergotasks.posture.backends`) are not used: their
human URDF / MJCF carry the arm joints only.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ergotasks.exceptions import InputError, SolverError
from ergotasks.human.torso import TorsoFrame
from ergotasks.human.trunk import (
    JOINT_LIMITS as BODY_LIMITS,
)
from ergotasks.human.trunk import (
    JOINT_NAMES as BODY_JOINTS,
)
from ergotasks.human.trunk import (
    TORSO_LINK,
    TRUNK_JOINTS,
    BodyFit,
    BodyGeometry,
    forward_kinematics,
    link_poses,
    trunk_score,
)
from ergotasks.human.wholebody import cross
from ergotasks.metrics.ergonomics import arm_score, arm_score_and_gradient
from ergotasks.metrics.manipulability import unit_direction
from ergotasks.posture.problem import FEASIBILITY_TOL, LOWER, UPPER, PostureProblem, PostureResult
from ergotasks.posture.stationarity import DEFAULT_SCALE, Stationarity
from ergotasks.posture.summary import posture_summary
from ergotasks.posture.trust_region import TrustRegionOptions, default_starts, multistart_solve
from ergotasks.tasks.base import check_weight
from ergotasks.tasks.trunk import (
    NV,
    TRUNK_COLUMNS,
    ArmConstraint,
    ArmTask,
    JointPostureTask,
    TrunkLimitConstraint,
    TrunkManipulabilityTask,
    TrunkScoreTask,
)

_TRUNK_INDEX = [BODY_JOINTS.index(n) for n in TRUNK_JOINTS]
_NECK_INDEX = [BODY_JOINTS.index(n) for n in ("neck_flexion", "neck_lateral_bending")]
TRUNK_LOWER = BODY_LIMITS[_TRUNK_INDEX, 0].copy()
TRUNK_UPPER = BODY_LIMITS[_TRUNK_INDEX, 1].copy()
TRUNK_DEFAULTS = {
    # w_T, weight of the continuous trunk score: measured on 7 flexed frames of the shared
    # full-body recording (20-36 deg), w_T = 10 ends at 4-14 deg of flexion with a lower REBA
    # trunk score on all 7; w_T = 3 stays above 20 deg on 4 of them and w_T = 1 flexes frame 960
    # further (36 -> 48 deg): the manipulability term prefers a flexed trunk
    "trunk_weight": 10.0,
    "trunk_gamma": None,  # gamma_T [1/rad^2]; None: the arms' gamma
    "trunk_margin_deg": 1.0,  # the trunk score's band margin [deg] (continuous_trunk_score)
}
BACKENDS = ("placo", "mink", "reference")


def _skew(w: np.ndarray) -> np.ndarray:
    x, y, z = w
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass(frozen=True)
class TrunkBody:
    """One frame's whole body around the arm model.

    Attributes:
        geometry: Whole-body segment geometry (:func:`ergotasks.human.trunk.fit_recording`).
        q_body: The frame's body angles (:data:`ergotasks.human.trunk.NQ`,) [rad].
        base: The frame's pelvis (base) frame in the world.
        arm_offset: Pose of the arm model's torso frame A in the ``torso`` link (constant).
    """

    geometry: BodyGeometry
    q_body: np.ndarray
    base: TorsoFrame
    arm_offset: TorsoFrame

    @classmethod
    def from_fit(cls, fit: BodyFit, arm_frame: TorsoFrame, frame: int) -> TrunkBody:
        """The body of frame ``frame`` of ``fit``, with the arm frame ``arm_frame`` (world,
        that frame's IK torso frame) fixed on its thorax."""
        k = int(frame)
        base = TorsoFrame(np.asarray(fit.base.origin[k]), np.asarray(fit.base.rotation[k]))
        return cls.with_arm_frame(fit.geometry, fit.q[k], base, arm_frame)

    @classmethod
    def with_arm_frame(
        cls, geometry: BodyGeometry, q_body: np.ndarray, base: TorsoFrame, arm_frame: TorsoFrame
    ) -> TrunkBody:
        """The body at ``q_body`` on the pelvis frame ``base`` (world), with the arm frame
        ``arm_frame`` (world, at q_body) fixed on its thorax."""
        q = np.asarray(q_body, dtype=float).copy()
        body = cls(geometry, q, base, TorsoFrame(np.zeros(3), np.eye(3)))
        torso = body.torso_world(body.theta_init)
        offset = TorsoFrame(
            torso.to_torso(np.asarray(arm_frame.origin)),
            torso.rotation.T @ np.asarray(arm_frame.rotation),
        )
        return cls(geometry, q, base, offset)

    def moved(self, frame: TorsoFrame) -> TrunkBody:
        """The same body in another world: ``p_new = frame.to_world(p)`` (a rigid map, e.g.
        capture to scene frame); the arm frame moves with it."""
        origin = frame.to_world(np.asarray(self.base.origin))
        return TrunkBody(
            self.geometry, self.q_body, TorsoFrame(origin, frame.rotation @ self.base.rotation),
            self.arm_offset,
        )  # fmt: skip

    @property
    def theta_init(self) -> np.ndarray:
        """The frame's trunk angles (3,) [rad]."""
        return self.q_body[_TRUNK_INDEX].copy()

    def body_q(self, theta: np.ndarray) -> np.ndarray:
        """The body angles with the trunk joints at theta (3,) [rad]."""
        q = self.q_body.copy()
        q[_TRUNK_INDEX] = theta
        return q

    def torso_world(self, theta: np.ndarray) -> TorsoFrame:
        """World pose of the ``torso`` link at theta."""
        poses = link_poses(self.geometry, self.body_q(theta))
        rot = self.base.rotation @ poses.rotation[TORSO_LINK]
        return TorsoFrame(self.base.to_world(poses.origin[TORSO_LINK]), rot)

    def arm_frame(self, theta: np.ndarray) -> TorsoFrame:
        """World pose of the arm model's torso frame A at theta (it moves with the thorax)."""
        torso = self.torso_world(theta)
        return TorsoFrame(
            torso.to_world(self.arm_offset.origin), torso.rotation @ self.arm_offset.rotation
        )

    def arm_rotation_and_axes(
        self, theta: np.ndarray, poses: Any = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """R_A (3, 3) of frame A in the base frame and the trunk joints' axes omega_k in the
        base frame as columns (3, 3) (dR_A/dtheta_k = [omega_k]x R_A); ``poses``: the
        :func:`~ergotasks.human.trunk.link_poses` at theta, when the caller has them."""
        poses = link_poses(self.geometry, self.body_q(theta)) if poses is None else poses
        axes = []
        for joint in self.geometry.joints():
            if joint.name in TRUNK_JOINTS:
                axes.append(poses.rotation[joint.parent] @ joint.axis)
        return poses.rotation[TORSO_LINK] @ self.arm_offset.rotation, np.stack(axes, axis=1)

    def points_world(
        self, theta: np.ndarray, neck: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """Every whole-body point (:data:`ergotasks.human.trunk.POINT_NAMES`) in the world [m]
        with the trunk at theta and the neck at ``neck`` (flexion, lateral bending) [rad]
        (None: the recording's; the pelvis and legs are always the recording's)."""
        q = self.body_q(theta)
        if neck is not None:
            q[_NECK_INDEX] = neck
        pts = forward_kinematics(self.geometry, q)
        return {k: self.base.to_world(v) for k, v in pts.items()}

    def reposed_neck(self, theta: np.ndarray, margin_deg: float = 1.0) -> np.ndarray:
        """The neck (flexion, lateral bending) (2,) [rad] of the optimised posture at trunk
        theta: the head keeps its orientation in the world as far as the REBA neck band
        allows (module docstring, "The neck"). With H the head axis' REBA angles in the
        pelvis frame (atan2(n.x, n.z), atan2(n.y, n.z)) and T the trunk's at theta, the neck's
        REBA angles are ``clip(H_init - T, band)``, band [-5 + m, 20 - m] deg of flexion
        (:data:`ergotasks.human.wholebody.NECK_EXTENSION_TOLERANCE_DEG`, the 20 deg of
        :func:`ergotasks.metrics.reba.neck_score`) and |side bending| <= 10 - m deg, m the
        margin; the head axis ``(tan(T_f + N_f), tan(T_s + N_s), 1)`` (pelvis frame) then
        gives the joint angles as :func:`ergotasks.human.trunk.fit_recording` does, clipped
        to the neck's joint limits."""
        from ergotasks.human.torso import torso_frame_from_shoulders
        from ergotasks.human.wholebody import (
            NECK_EXTENSION_TOLERANCE_DEG,
            NECK_SIDE_BENDING_THRESHOLD_DEG,
            body_angles,
        )

        m = float(margin_deg)
        a0 = body_angles(forward_kinematics(self.geometry, self.q_body))
        head = (a0.trunk_flexion + a0.neck_flexion, a0.trunk_side_bending + a0.neck_side_bending)
        q = self.body_q(theta)
        poses = link_poses(self.geometry, q)
        pts = forward_kinematics(self.geometry, q)
        a = body_angles(pts)
        flex = np.clip(head[0] - a.trunk_flexion, -NECK_EXTENSION_TOLERANCE_DEG + m, 20.0 - m)
        side_lim = NECK_SIDE_BENDING_THRESHOLD_DEG - m
        side = np.clip(head[1] - a.trunk_side_bending, -side_lim, side_lim)
        n = np.array(
            [math.tan(math.radians(a.trunk_flexion + flex)),
             math.tan(math.radians(a.trunk_side_bending + side)), 1.0]
        )  # fmt: skip
        pelvis, _ = torso_frame_from_shoulders(pts["left_hip"], pts["right_hip"])
        n_local = poses.rotation["thorax"].T @ pelvis.rotation @ (n / np.linalg.norm(n))
        out = np.array(
            [math.atan2(n_local[0], n_local[2]), math.asin(float(np.clip(n_local[1], -1, 1)))]
        )
        return np.clip(out, BODY_LIMITS[_NECK_INDEX, 0], BODY_LIMITS[_NECK_INDEX, 1])


class TrunkScoreValue(NamedTuple):
    """s_T, ds_T/dtheta (3,) [1/rad] and the Gauss-Newton curvature of s_T through the trunk
    angles, ``A^T (d2 s / d angle2) A`` (3, 3) [1/rad^2] (A = d angles / d theta)."""

    value: float
    gradient: np.ndarray
    curvature: np.ndarray
    flexion: float  # the trunk flexion angle phi [rad]
    flexion_gradient: np.ndarray  # d phi / d theta (3,)


class TrunkState:
    """x = [q_l; q_r; theta] (11,): the arms' :class:`PostureState` (torso frame A), the load
    direction in A and its theta-derivatives, the trunk score (on first use).

    Attributes:
        q: x (11,) [rad]; nv: 11; arms: the arms' state at x[:8]; theta: x[8:];
        load_direction: u_A (3,); load_derivatives: du_A/dtheta_k as columns (3, 3) [1/rad].
    """

    nv = NV

    def __init__(self, problem: TrunkPostureProblem, x: np.ndarray) -> None:
        x = np.array(x, dtype=float).reshape(NV)
        x.flags.writeable = False
        self.q = x
        self.theta = x[TRUNK_COLUMNS]
        self.arms = problem.arms.state(x[:8])
        self._poses = link_poses(problem.body.geometry, problem.body.body_q(self.theta))
        r_a, axes = problem.body.arm_rotation_and_axes(self.theta, self._poses)
        u_b = problem.load_direction_base
        self.load_direction = r_a.T @ u_b
        self.load_derivatives = -r_a.T @ cross(axes.T, u_b).T
        self._axes, self._r_a, self._u_b = axes, r_a, u_b
        self._body = problem.body
        self._margin = problem.trunk_margin_deg
        self._score: TrunkScoreValue | None = None
        self._u2: np.ndarray | None = None

    @property
    def load_second_derivatives(self) -> np.ndarray:
        """d2u_A/dtheta_k dtheta_l, (3, 3 k, 3 l) [1/rad^2]: with u_A = -R_A^T ... as in
        :attr:`load_derivatives`, dR_A/dtheta_l = [omega_l]x R_A and d omega_k/dtheta_l =
        omega_l x omega_k for a joint l above k (l < k, the joints are in series), else 0:
        u_kl = R_A^T (omega_l x (omega_k x u_B) - (d omega_k/dtheta_l) x u_B)."""
        if self._u2 is None:
            w, r_a, u_b = self._axes, self._r_a, self._u_b
            out = np.zeros((3, 3, 3))
            for k in range(3):
                for m in range(3):
                    v = cross(w[:, m], cross(w[:, k], u_b))
                    if m < k:
                        v = v - cross(cross(w[:, m], w[:, k]), u_b)
                    out[:, k, m] = r_a.T @ v
            self._u2 = out
        return self._u2

    @property
    def trunk_score(self) -> TrunkScoreValue:
        """Continuous trunk score at theta (:func:`ergotasks.human.trunk.trunk_score`)."""
        if self._score is None:
            q = self._body.body_q(self.theta)
            s = trunk_score(self._body.geometry, q, TRUNK_JOINTS, self._margin, self._poses)
            jac = np.asarray(s.angle_jacobian, dtype=float)
            curv = jac.T @ np.asarray(s.angle_hessian, dtype=float) @ jac
            self._score = TrunkScoreValue(
                float(s.value), np.asarray(s.gradient, dtype=float), curv,
                float(s.angles[0]), jac[0].copy(),
            )  # fmt: skip
        return self._score

    # the arms' quantities the band and the trust-region loop read
    @property
    def left(self):
        return self.arms.left

    @property
    def right(self):
        return self.arms.right

    @property
    def wrist_distance(self) -> float:
        return self.arms.wrist_distance

    def wrist_distance_gradient(self) -> np.ndarray:
        """d ||p_wl - p_wr|| / dx (11,): the arms' gradient, zero on the trunk (rigid girdle)."""
        g = np.zeros(NV)
        g[:8] = self.arms.wrist_distance_gradient()
        return g

    def __repr__(self) -> str:
        return f"TrunkState(q={np.round(self.q, 6).tolist()})"


@dataclass(frozen=True)
class TrunkPostureProblem:
    """Eq. 8 with the trunk joints as variables (module docstring).

    Attributes:
        arms: The frame's eq. 8 (model in frame A, q_init, weights, band, a user's tasks and
            constraints, which see the arms only); its load direction is ignored.
        body: The frame's body (:class:`TrunkBody`).
        load_direction_world: Load direction in the world (normalised).
        trunk_weight: w_T of the trunk score.
        trunk_gamma: gamma_T [1/rad^2] (None: ``arms.gamma``).
        trunk_margin_deg: The trunk score's band margin
            (:func:`~ergotasks.metrics.trunk_score.continuous_trunk_score`) [deg].
    """

    arms: PostureProblem
    body: TrunkBody
    load_direction_world: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    trunk_weight: float = TRUNK_DEFAULTS["trunk_weight"]
    trunk_gamma: float | None = None
    trunk_margin_deg: float = TRUNK_DEFAULTS["trunk_margin_deg"]

    def __post_init__(self) -> None:
        if not isinstance(self.arms, PostureProblem):
            raise InputError(f"arms must be a PostureProblem, got {type(self.arms).__name__}")
        if self.arms.reading != "radius":
            raise InputError(
                "the trunk problem needs the 'radius' manipulability reading, got "
                f"{self.arms.reading!r}"
            )
        object.__setattr__(self, "load_direction_world", unit_direction(self.load_direction_world))
        object.__setattr__(self, "trunk_weight", check_weight(self.trunk_weight, "trunk_weight"))
        gamma_t = self.arms.gamma if self.trunk_gamma is None else self.trunk_gamma
        object.__setattr__(self, "trunk_gamma", check_weight(gamma_t, "trunk_gamma"))
        theta = self.body.theta_init
        x0 = np.concatenate([self.arms.q_init, theta])
        x0.flags.writeable = False
        object.__setattr__(self, "q_init", x0)
        object.__setattr__(self, "lower", np.concatenate([LOWER, TRUNK_LOWER]))
        object.__setattr__(self, "upper", np.concatenate([UPPER, TRUNK_UPPER]))
        u_b = self.body.base.rotation.T @ self.load_direction_world
        object.__setattr__(self, "load_direction_base", u_b)
        object.__setattr__(self, "_states", {})
        object.__setattr__(
            self, "constraints", tuple(ArmConstraint(c) for c in self.arms.constraints)
        )
        tasks = (
            self.manipulability_task(),
            self.posture_task(),
            self.trunk_task(),
            *(ArmTask(t) for t in self.arms.tasks),
        )
        if self.arms.aggregation == "smooth":
            tasks = (ArmTask(self.arms.ergonomics_task()), *tasks)
        object.__setattr__(self, "_smooth", tasks)

    @classmethod
    def from_ik(
        cls,
        ik: Any,
        fit: BodyFit,
        frame: int,
        load_direction_world: np.ndarray = (0.0, 0.0, 1.0),
        recording: Any = None,
        trunk_weight: float = TRUNK_DEFAULTS["trunk_weight"],
        trunk_gamma: float | None = None,
        trunk_margin_deg: float = TRUNK_DEFAULTS["trunk_margin_deg"],
        **params: Any,
    ) -> TrunkPostureProblem:
        """The trunk problem of frame ``frame`` (:meth:`PostureProblem.from_ik` for the arms,
        ``fit`` the whole-body fit of the same recording)."""
        arms = PostureProblem.from_ik(ik, frame, load_direction_world, recording, **params)
        k = int(frame) % ik.n_frames
        frame_a = TorsoFrame(np.asarray(ik.torso.origin[k]), np.asarray(ik.torso.rotation[k]))
        body = TrunkBody.from_fit(fit, frame_a, k)
        return cls(arms, body, load_direction_world, trunk_weight, trunk_gamma, trunk_margin_deg)

    # ----------------------------------------------------------------- tasks
    @property
    def alpha(self) -> float:
        return self.arms.alpha

    @property
    def eps(self) -> float:
        return self.arms.eps

    @property
    def variant(self) -> str:
        return self.arms.variant

    @property
    def aggregation(self) -> str:
        return self.arms.aggregation

    @property
    def target_wrist_distance(self) -> float:
        return self.arms.target_wrist_distance

    def ergonomics_task(self) -> ArmTask:
        """alpha s(q)^2 (the arms' scores do not depend on theta)."""
        return ArmTask(self.arms.ergonomics_task())

    def manipulability_task(self) -> TrunkManipulabilityTask:
        """beta sum_a (m_a(q, theta) - m0)^2."""
        return TrunkManipulabilityTask(self.arms.beta, self.arms.m0)

    def posture_task(self) -> JointPostureTask:
        """gamma ||q - q_init||^2 + gamma_T ||theta - theta_init||^2."""
        weights = np.concatenate([np.full(8, self.arms.gamma), np.full(3, self.trunk_gamma)])
        return JointPostureTask(weights, self.q_init)

    def trunk_task(self) -> TrunkScoreTask:
        """w_T s_T(theta)^2."""
        return TrunkScoreTask(self.trunk_weight)

    def smooth_tasks(self) -> tuple:
        """The least-squares tasks (every term but the epigraph of the worst-arm max)."""
        return self._smooth

    def band(self) -> ArmConstraint:
        return ArmConstraint(self.arms.band())

    def trunk_limits(self) -> TrunkLimitConstraint:
        return TrunkLimitConstraint(TRUNK_LOWER, TRUNK_UPPER)

    # ----------------------------------------------------------------- evaluation
    def state(self, x: np.ndarray) -> TrunkState:
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        st = self._states.get(key)
        if st is None:
            if len(self._states) >= 8:
                self._states.clear()
            st = self._states[key] = TrunkState(self, x)
        return st

    def worst_score(self, x: np.ndarray) -> float:
        return self.arms.worst_score(np.asarray(x, dtype=float)[:8])

    def cost(self, x: np.ndarray) -> float:
        """The exact cost (module docstring), with the true worst-arm max."""
        st = self.state(x)
        cost = sum(t.cost(st) for t in self._smooth)
        if self.aggregation == "epigraph":
            s = self.worst_score(x)
            cost += self.alpha * s * s
        return float(cost)

    def limit_violation(self, x: np.ndarray) -> float:
        x = np.asarray(x, dtype=float)
        return max(0.0, float((self.lower - x).max()), float((x - self.upper).max()))

    def band_violation(self, x) -> float:
        st = x if isinstance(x, TrunkState) else self.state(x)
        return self.arms.band_violation(st.arms)

    def constraint_violation(self, x) -> float:
        st = x if isinstance(x, TrunkState) else self.state(x)
        return max([self.band_violation(st)] + [c.violation(st) for c in self.constraints])

    def is_feasible(self, x: np.ndarray, tol: float = FEASIBILITY_TOL) -> bool:
        return self.limit_violation(x) <= tol and self.constraint_violation(x) <= tol

    # ----------------------------------------------------------------- the whole body
    def neck(self, x: np.ndarray, optimised: bool) -> np.ndarray:
        """The neck (flexion, lateral bending) (2,) [rad] of posture x: the recording's, or
        for an ``optimised`` posture :meth:`TrunkBody.reposed_neck` (module docstring)."""
        if not optimised:
            return self.body.q_body[_NECK_INDEX].copy()
        theta = np.asarray(x, dtype=float)[TRUNK_COLUMNS]
        return self.body.reposed_neck(theta, self.trunk_margin_deg)

    def body_points(self, x: np.ndarray, optimised: bool) -> dict[str, np.ndarray]:
        """The whole body of posture x in the world [m] (:meth:`TrunkBody.points_world`, the
        neck of :meth:`neck`)."""
        theta = np.asarray(x, dtype=float)[TRUNK_COLUMNS]
        return self.body.points_world(theta, self.neck(x, optimised))


# --------------------------------------------------------------------------- the QP of a step


class TrunkQP(NamedTuple):
    """``min dz^T H dz / 2 + c^T dz  s.t.  G dz <= h, lower <= dz <= upper``, dz = [dx; dt]
    (dt: the change of the epigraph variable t around t0 = max(s_l, s_r), absent with the
    smooth aggregation; dtau: the trunk score's epigraph variable around tau0 = s_T)."""

    H: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


#: Bound on the epigraph variable's change in one QP (a score is at most about 10).
EPIGRAPH_RANGE = 1e3


def epigraph_rows(problem: TrunkPostureProblem, state: TrunkState, radius: float):
    """Rows ``[grad s(p) on arm a, -1 on t] dz <= t0 - s(p) - grad s(p) . (q_a - p)`` for each
    point p of :func:`~ergotasks.posture.backends.mink_backend.piece_points` (one per smooth
    piece of arm a's score in the trust box): t + dt is at least every plane, hence the score."""
    from ergotasks.posture.backends.mink_backend import piece_points

    t0 = problem.worst_score(state.q)
    g_rows, h_rows = [], []
    for a in (0, 1):
        q_arm = state.q[4 * a : 4 * a + 4]
        pts = piece_points(q_arm, float(radius), problem.variant)
        sg = arm_score_and_gradient(pts, problem.variant)
        grad = np.asarray(sg.gradient, dtype=float).reshape(-1, 4)
        value = np.asarray(sg.value, dtype=float).reshape(-1)
        g = np.zeros((pts.shape[0], NV + 1))
        g[:, 4 * a : 4 * a + 4] = grad
        g[:, NV] = -1.0
        g_rows.append(g)
        h_rows.append(t0 - value - np.einsum("ij,ij->i", grad, q_arm - pts))
    return t0, np.vstack(g_rows), np.concatenate(h_rows)


def manipulability_curvature(problem: TrunkPostureProblem, state: TrunkState) -> np.ndarray:
    """The positive part of ``2 beta sum_a (m_a - m0) hess m_a`` (11, 11), the curvature
    Gauss-Newton drops from the manipulability term (its residuals stay large at the optimum;
    without it the loop zig-zags: measured on a synthetic frame, 200 iterations without
    converging against about 30 with it). One symmetric eigendecomposition, negative
    eigenvalues dropped (as the placo back end of eq. 8 does per arm)."""
    task = problem.manipulability_task()
    resid = task.compute_error(state)
    curv = 2.0 * task.weight * np.einsum("a,ajk->jk", resid, task.hessians(state))
    lam, vec = np.linalg.eigh(0.5 * (curv + curv.T))
    return (vec * np.maximum(lam, 0.0)) @ vec.T


def trunk_score_curvature(problem: TrunkPostureProblem, state: TrunkState) -> np.ndarray:
    """The positive part of ``2 w_T s_T A^T (d2 s_T / d angle2) A`` (3, 3) on the trunk
    joints: the curvature of the side-bending and twist ramps that Gauss-Newton drops (the
    ramps' h'' reaches 6 / W^2, about 200 per rad^2; without it the trust region shrinks to
    about 1e-3 rad wherever a ramp is active, measured on a synthetic frame side-bent 11 deg).
    The second derivatives of the angles themselves are left out."""
    task = problem.trunk_task()
    e = float(task.compute_error(state)[0])
    curv = 2.0 * task.weight * e * state.trunk_score.curvature
    lam, vec = np.linalg.eigh(0.5 * (curv + curv.T))
    return (vec * np.maximum(lam, 0.0)) @ vec.T


def second_order_terms(problem: TrunkPostureProblem, state: TrunkState) -> np.ndarray:
    """:func:`manipulability_curvature` + :func:`trunk_score_curvature` (11, 11)."""
    out = np.zeros((NV, NV))
    if problem.arms.beta > 0:
        out += manipulability_curvature(problem, state)
    out[TRUNK_COLUMNS, TRUNK_COLUMNS] += trunk_score_curvature(problem, state)
    return out


def trunk_epigraph_rows(problem: TrunkPostureProblem, state: TrunkState, radius: float):
    """Rows ``[plane_k on theta, -1 on tau] dz <= tau0 - plane_k(0)`` with tau0 = s_T: the
    trunk score's base b is piecewise linear in the flexion phi, kinked at its knots (the
    optimum often sits on one, the upright band's edge); one plane per piece of b that phi
    can reach in the box (``|d phi| <= |d phi / d theta|_1 radius``), through phi clamped
    into the piece, ``b(phi_p) + b'(phi_p) (phi + A dtheta - phi_p) + c + grad c . dtheta``
    (c the adjustment, smooth). Exact across b's convex knots (the upright band's edges, 60
    deg); an upper bound across its concave one (20 deg)."""
    from ergotasks.metrics.trunk_score import TRUNK_KNOTS_DEG, continuous_trunk_score

    ts = state.trunk_score
    phi, a_phi = ts.flexion, ts.flexion_gradient
    margin = problem.trunk_margin_deg
    base_now = continuous_trunk_score(phi, 0.0, 0.0, margin)
    b_slope = float(base_now.gradient[0])
    adj_value = ts.value - float(base_now.base)
    adj_grad = ts.gradient - b_slope * a_phi
    reach = float(np.abs(a_phi).sum()) * radius
    knots = [math.radians(k - math.copysign(margin, k)) for k in TRUNK_KNOTS_DEG]
    edges = (-math.inf, *knots, math.inf)
    pts = [
        min(max(phi, lo + 1e-9), hi - 1e-9)
        for lo, hi in zip(edges[:-1], edges[1:], strict=True)
        if hi > phi - reach and lo < phi + reach
    ]
    rows, rhs = [], []
    for x in pts:
        b = continuous_trunk_score(x, 0.0, 0.0, margin)
        slope = float(b.gradient[0])
        value = float(b.base) + slope * (phi - x) + adj_value
        rows.append(slope * a_phi + adj_grad)
        rhs.append(ts.value - value)
    return ts.value, np.array(rows), np.array(rhs)


def trunk_qp(
    problem: TrunkPostureProblem, state: TrunkState, radius: float, second_order: bool = True
) -> TrunkQP:
    """The linearised problem at ``state`` in the box ``|dx_i| <= radius`` (module docstring),
    with :func:`second_order_terms` when ``second_order``. dz = [dx; dt; dtau]: t the worst-arm
    epigraph (:func:`epigraph_rows`, absent with the smooth aggregation), tau the trunk
    score's (:func:`trunk_epigraph_rows`, cost ``w_T (tau0 + dtau)^2``)."""
    epigraph = problem.aggregation == "epigraph"
    n = NV + 2 if epigraph else NV + 1
    tau = n - 1
    h_mat, c = np.zeros((n, n)), np.zeros(n)
    for task in problem.smooth_tasks():
        if isinstance(task, TrunkScoreTask):
            continue  # through its epigraph below
        obj = task.compute_qp_objective(state)
        h_mat[:NV, :NV] += obj.H
        c[:NV] += obj.c
    tau0, t_rows, t_rhs = trunk_epigraph_rows(problem, state, radius)
    w_t = problem.trunk_weight
    h_mat[tau, tau] = 2.0 * w_t
    c[tau] = 2.0 * w_t * tau0
    g_t = np.zeros((t_rows.shape[0], n))
    g_t[:, TRUNK_COLUMNS] = t_rows
    g_t[:, tau] = -1.0
    if second_order:
        h_mat[:NV, :NV] += second_order_terms(problem, state)
    g_parts, h_parts = [g_t], [t_rhs]
    for con in (problem.band(), problem.trunk_limits(), *problem.constraints):
        hs = con.compute_half_spaces(state)
        g = np.zeros((np.atleast_2d(hs.A).shape[0], n))
        g[:, :NV] = hs.A
        g_parts.append(g)
        h_parts.append(np.atleast_1d(hs.b))
    lower = np.concatenate(
        [np.maximum(-radius, problem.lower - state.q), [-EPIGRAPH_RANGE] * (n - NV)]
    )
    upper = np.concatenate(
        [np.minimum(radius, problem.upper - state.q), [EPIGRAPH_RANGE] * (n - NV)]
    )
    if epigraph:
        t0, g_e, h_e = epigraph_rows(problem, state, radius)
        h_mat[NV, NV] = 2.0 * problem.alpha
        c[NV] = 2.0 * problem.alpha * t0
        g = np.zeros((g_e.shape[0], n))
        g[:, : NV + 1] = g_e
        g_parts.append(g)
        h_parts.append(h_e)
    return TrunkQP(h_mat, c, np.vstack(g_parts), np.concatenate(h_parts), lower, upper)


# --------------------------------------------------------------------------- back ends


class PlacoTrunkStep:
    """A step solved by placo's QP layer (:class:`placo.Problem`): the variable dz, the
    objective as one soft equality ``L^T dz + L^-1 c = 0`` (H = L L^T, Cholesky:
    ``||L^T dz + L^-1 c||^2 / 2`` is the objective up to a constant; weight 1/2, which only
    scales it against placo's ``1e-8 ||dz||^2`` regularisation), the rows ``G dz <= h`` and
    the box as hard inequalities."""

    def __init__(self, problem: TrunkPostureProblem) -> None:
        import placo  # noqa: F401  (fails early when missing)

        self.problem = problem

    def __call__(self, state: TrunkState, radius: float) -> np.ndarray:
        import placo

        qp = trunk_qp(self.problem, state, radius)
        n = qp.c.size
        try:
            chol = np.linalg.cholesky(qp.H + 1e-12 * np.eye(n))
        except np.linalg.LinAlgError as err:
            raise SolverError(f"trunk QP Hessian not positive definite: {err}") from err
        prob = placo.Problem()
        var = prob.add_variable(n)
        obj = placo.Expression()
        obj.A = chol.T
        obj.b = np.linalg.solve(chol, qp.c)
        prob.add_constraint(obj == 0).configure("soft", 0.5)
        eye = np.eye(n)
        rows = placo.Expression()
        rows.A = np.vstack([qp.G, eye, -eye])
        rows.b = -np.concatenate([qp.h, qp.upper, -qp.lower])
        prob.add_constraint(rows <= 0)
        try:
            prob.solve()
        except RuntimeError as err:
            raise SolverError(f"placo QP failed: {err}") from err
        return np.asarray(var.value, dtype=float)[:NV]


class MinkTrunkStep:
    """A step solved by :func:`mink.solve_ik` on a MuJoCo model whose degrees of freedom are
    dz (:func:`variables_model`): each task of :meth:`TrunkPostureProblem.smooth_tasks` is a
    :class:`mink.Task` with cost ``sqrt(2 w)`` per row (mink's objective is then the task's
    Gauss-Newton term, as in :mod:`ergotasks.posture.backends.mink_backend`), the epigraph
    ``alpha (t0 + dt)^2`` and the trunk score's ``w_T (tau0 + dtau)^2`` two more, the second-order
    terms one more (H only), and the rows and the box of :func:`trunk_qp` one
    :class:`mink.Limit` (``dt = 1``: the tangent step is dz)."""

    def __init__(self, problem: TrunkPostureProblem, solver: str = "daqp") -> None:
        import mink

        self.problem = problem
        self.solver = solver
        epigraph = problem.aggregation == "epigraph"
        self.n = NV + 2 if epigraph else NV + 1
        self.configuration = mink.Configuration(variables_model(self.n))
        outer = self

        class _Wrapped(mink.Task):
            def __init__(self, task) -> None:
                k = np.atleast_1d(task.compute_error(outer._state)).size
                super().__init__(cost=np.full(k, math.sqrt(2.0 * task.weight)), gain=1.0)
                self.task = task

            def compute_error(self, configuration):
                return np.atleast_1d(self.task.compute_error(outer._state))

            def compute_jacobian(self, configuration):
                jac = np.atleast_2d(self.task.compute_jacobian(outer._state))
                out = np.zeros((jac.shape[0], outer.n))
                out[:, :NV] = jac
                return out

        class _Epigraph(mink.Task):  # weight (t0 + dt)^2 on the epigraph variable ``index``
            def __init__(self, weight: float, index: int) -> None:
                super().__init__(cost=np.array([math.sqrt(2.0 * weight)]), gain=1.0)
                self.index = index

            def compute_error(self, configuration):
                return np.array([outer._t0[self.index]])

            def compute_jacobian(self, configuration):
                jac = np.zeros((1, outer.n))
                jac[0, self.index] = 1.0
                return jac

        class _Rows(mink.Limit):
            def compute_qp_inequalities(self, configuration, dt):
                qp = outer._qp
                eye = np.eye(outer.n)
                return mink.Constraint(
                    G=np.vstack([qp.G, eye, -eye]),
                    h=np.concatenate([qp.h, qp.upper, -qp.lower]),
                )

        class _Curvature(mink.Task):  # the second-order terms of trunk_qp, as H with c = 0
            def __init__(self) -> None:
                super().__init__(cost=np.zeros(1), gain=1.0)

            def compute_error(self, configuration):
                return np.zeros(1)

            def compute_jacobian(self, configuration):
                return np.zeros((1, outer.n))

            def compute_qp_residual(self, configuration):
                return None  # not a least-squares residual: mink uses compute_qp_objective

            def compute_qp_objective(self, configuration):
                h = np.zeros((outer.n, outer.n))
                h[:NV, :NV] = outer._curvature
                return mink.Objective(h, np.zeros(outer.n))

        self._state = problem.state(problem.q_init)
        self._t0: dict[int, float] = {}
        self._qp: TrunkQP | None = None
        self._curvature = np.zeros((NV, NV))
        self.tasks = [
            _Wrapped(t) for t in problem.smooth_tasks() if not isinstance(t, TrunkScoreTask)
        ]
        self.tasks.append(_Curvature())
        self.tasks.append(_Epigraph(problem.trunk_weight, self.n - 1))
        if epigraph:
            self.tasks.append(_Epigraph(problem.alpha, NV))
        self.limits = [_Rows()]

    def __call__(self, state: TrunkState, radius: float) -> np.ndarray:
        import mink

        self._state = state
        self._qp = trunk_qp(self.problem, state, radius)
        self._curvature = second_order_terms(self.problem, state)
        self._t0 = {NV: self.problem.worst_score(state.q), self.n - 1: state.trunk_score.value}
        try:
            v = mink.solve_ik(
                self.configuration, self.tasks, 1.0, self.solver, damping=1e-12,
                limits=self.limits,
            )  # fmt: skip
        except Exception as err:  # mink.NoSolutionFound, qpsolvers errors
            raise SolverError(f"mink trunk QP failed: {err}") from err
        return np.asarray(v, dtype=float)[:NV]


def variables_model(n: int):
    """A MuJoCo model with ``n`` unlimited slide joints (one per variable, massless in
    effect: nothing is simulated), the configuration space of :class:`MinkTrunkStep`."""
    import mujoco

    bodies = "".join(
        f'<body name="v{i}"><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
        f'<joint name="x{i}" type="slide" axis="0 0 1"/></body>'
        for i in range(n)
    )
    return mujoco.MjModel.from_xml_string(
        f'<mujoco model="trunk_variables"><worldbody>{bodies}</worldbody></mujoco>'
    )


def solve_reference(
    problem: TrunkPostureProblem,
    max_iterations: int = 500,
    tol: float = 1e-12,
    x_start: np.ndarray | None = None,
) -> PostureResult:
    """scipy SLSQP on the exact problem over (x, t): ``alpha t^2 + sum_k w_k ||e_k(x)||^2``
    with ``t >= s_l, s_r`` (epigraph), the band, the trunk limits and a user's constraints as
    ``b = -g >= 0``, the joint limits as bounds; gradients ``2 w J^T e``. ``x_start``: the
    first iterate (default x_init; e.g. another back end's optimum, to check it).

    SLSQP treats the kinks of the scores as smooth: from x_init it may stop in another local
    minimum than the trust-region back ends (on the synthetic frame of the tests 3 % higher,
    after about 470 iterations)."""
    from scipy.optimize import minimize

    t0 = time.perf_counter()
    why = _infeasibility(problem)
    x0 = problem.q_init.copy()
    init_cost = problem.cost(x0)
    if why is not None:
        return PostureResult(
            problem, x0, "infeasible_start", why, 0, 0.0, "reference", (init_cost,)
        )
    ergo = problem.arms.ergonomics_task()
    tasks = problem.smooth_tasks()
    cons_all = (problem.band(), problem.trunk_limits(), *problem.constraints)
    epigraph = problem.aggregation == "epigraph"
    n = NV + 1 if epigraph else NV

    def fun(z):
        st = problem.state(z[:NV])
        return sum(t.cost(st) for t in tasks) + (ergo.weight * z[NV] ** 2 if epigraph else 0.0)

    def grad(z):
        st = problem.state(z[:NV])
        g = np.zeros(n)
        g[:NV] = sum(t.gradient(st) for t in tasks)
        if epigraph:
            g[NV] = 2.0 * ergo.weight * z[NV]
        return g

    def cons(z):
        st = problem.state(z[:NV])
        parts = [np.atleast_1d(c.compute_half_spaces(st).b) for c in cons_all]
        if epigraph:
            parts.insert(0, z[NV] - ergo.arm_rows(st.arms).values)
        return np.concatenate(parts)

    def cons_jac(z):
        st = problem.state(z[:NV])
        a = np.vstack([np.atleast_2d(c.compute_half_spaces(st).A) for c in cons_all])
        out = np.hstack([-a, np.zeros((a.shape[0], n - NV))])
        if epigraph:
            rows = np.zeros((2, n))
            rows[:, :8] = -ergo.arm_rows(st.arms).jacobian
            rows[:, NV] = 1.0
            out = np.vstack([rows, out])
        return out

    xs = (
        x0
        if x_start is None
        else np.clip(np.asarray(x_start, dtype=float), problem.lower, problem.upper)
    )
    z0 = np.append(xs, problem.worst_score(xs)) if epigraph else xs
    bounds = list(zip(problem.lower, problem.upper, strict=True)) + [(None, None)] * (n - NV)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = minimize(
            fun, z0, jac=grad, method="SLSQP", bounds=bounds,
            constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
            options={"maxiter": max_iterations, "ftol": tol},
        )  # fmt: skip
    x = np.clip(sol.x[:NV], problem.lower, problem.upper)
    elapsed = time.perf_counter() - t0
    if (
        not np.all(np.isfinite(x))
        or not problem.is_feasible(x, 1e-7)
        or problem.cost(x) > init_cost
    ):
        return PostureResult(
            problem, x0, "solver_failure",
            f"SLSQP: {sol.message} (result infeasible or worse than the start)",
            int(sol.nit), elapsed, "reference", (init_cost,),
        )  # fmt: skip
    status = "converged" if sol.success else "max_iterations"
    return PostureResult(
        problem, x, status, f"SLSQP: {sol.message}", int(sol.nit), elapsed, "reference",
        (init_cost, problem.cost(x)),
    )  # fmt: skip


def _infeasibility(problem: TrunkPostureProblem) -> str | None:
    from ergotasks.posture.trust_region import infeasibility_message

    return infeasibility_message(problem)


def arms_start(problem: TrunkPostureProblem) -> np.ndarray:
    """x with the arms at the optimum of their own eq. 8 (the trunk fixed at theta_init,
    :attr:`TrunkPostureProblem.arms`, SLSQP) and the trunk at theta_init; x_init when that
    solve fails. Feasible: the band and the arm limits do not depend on the trunk."""
    from ergotasks.posture.backends import optimize_posture

    arms = optimize_posture(problem.arms, "reference")
    q = arms.q_opt if arms.ok else problem.arms.q_init
    return np.concatenate([q, problem.q_init[TRUNK_COLUMNS]])


def reference_multistart(problem: TrunkPostureProblem, arms_optimum: bool = True) -> PostureResult:
    """SLSQP (:func:`solve_reference`) from x_init and, with ``arms_optimum``, from
    :func:`arms_start`; the lower-cost feasible result (its solve time the total).

    From x_init alone SLSQP, which treats the scores' kinks as smooth, stalls in other local
    minima on flexed frames (frame 960 of the shared full-body recording); the arms' own
    optimum is a second start with the arm scores already low, on the same band."""
    t0 = time.perf_counter()
    results = [solve_reference(problem)]
    if arms_optimum:
        results.append(solve_reference(problem, x_start=arms_start(problem)))
    ok = [r for r in results if r.ok]
    best = min(ok, key=lambda r: r.cost_opt) if ok else results[0]
    from dataclasses import replace

    return replace(best, solve_time_s=time.perf_counter() - t0)


#: Trust-region settings of the trunk problem's QP back ends.
TRUNK_OPTIONS = TrustRegionOptions()


def solve_trunk(
    problem: TrunkPostureProblem,
    backend: str = "placo",
    options: TrustRegionOptions | None = None,
    neutral_start: bool = True,
) -> PostureResult:
    """Solve the trunk problem with ``backend`` (placo, mink or reference).

    placo and mink: :func:`~ergotasks.posture.trust_region.multistart_solve` from x_init and,
    with ``neutral_start``, from the arms' :func:`~ergotasks.posture.trust_region.default_starts`
    with the trunk at theta_init. The result's ``q_opt`` is x (11,).
    """
    if not isinstance(problem, TrunkPostureProblem):
        raise InputError(f"expected a TrunkPostureProblem, got {type(problem).__name__}")
    if backend not in BACKENDS:
        raise InputError(f"unknown posture back end {backend!r}; available: {', '.join(BACKENDS)}")
    if backend == "reference":
        return reference_multistart(problem, neutral_start)
    step = PlacoTrunkStep(problem) if backend == "placo" else MinkTrunkStep(problem)
    theta = problem.q_init[TRUNK_COLUMNS]
    starts = (
        tuple(np.concatenate([s, theta]) for s in default_starts(problem.arms.q_init))
        if neutral_start
        else ()
    )
    return multistart_solve(problem, step, backend, starts, options=options or TRUNK_OPTIONS)


# --------------------------------------------------------------------------- stationarity


def trunk_descent_rate(
    problem: TrunkPostureProblem, x: np.ndarray, scale: float = DEFAULT_SCALE
) -> Stationarity:
    """First-order descent rate of the trunk problem's cost at x
    (:func:`ergotasks.posture.stationarity.descent_rate` over the 11 joints).

    LP over dx = p - n (p, n >= 0, p_i + n_i <= h), t:
    ``min c . dx + 2 alpha s (t - s) + 2 w_T s_T (r_T . p - l_T . n)`` s.t.
    ``t >= s_a + r_a . p - l_a . n`` (a = left, right), the linearised band and the limits,
    with c the gradient of the smooth tasks except the trunk score, and r, l the one-sided
    secant slopes over h of the arm scores (per arm joint) and of the trunk score (per trunk
    joint), so the kinks of both are seen as kinks. Divided by h it is <= 0, and 0 at a
    first-order stationary point where the scores are convex across their kinks.
    """
    from scipy.optimize import linprog

    x = np.asarray(x, dtype=float).reshape(NV)
    h = float(scale)
    st = problem.state(x)
    trunk = problem.trunk_task()
    c = np.zeros(NV)
    for task in problem.smooth_tasks():
        if not isinstance(task, TrunkScoreTask):
            c += task.gradient(st)
    qa = x[:8].reshape(2, 4)
    s_arm = arm_score(qa, problem.variant)
    steps = h * np.eye(4)
    right = (arm_score(qa[:, None, :] + steps, problem.variant) - s_arm[:, None]) / h
    left = (s_arm[:, None] - arm_score(qa[:, None, :] - steps, problem.variant)) / h
    s_t = st.trunk_score.value
    r_t, l_t = np.zeros(3), np.zeros(3)
    for k in range(3):
        dx = np.zeros(NV)
        dx[8 + k] = h
        r_t[k] = (problem.state(x + dx).trunk_score.value - s_t) / h
        l_t[k] = (s_t - problem.state(x - dx).trunk_score.value) / h
    kt = 2.0 * trunk.weight * s_t
    s = float(s_arm.max())
    ka = 2.0 * problem.alpha * s
    # variables [p (11), n (11), t]
    cost = np.concatenate([c, -c, [ka]])
    cost[8:11] += kt * r_t
    cost[NV + 8 : NV + 11] -= kt * l_t
    rows, rhs = [], []
    for a in (0, 1):
        row = np.zeros(2 * NV + 1)
        row[4 * a : 4 * a + 4] = right[a]
        row[NV + 4 * a : NV + 4 * a + 4] = -left[a]
        row[-1] = -1.0
        rows.append(row)
        rhs.append(-float(s_arm[a]))
    rows.extend(np.hstack([np.eye(NV), np.eye(NV), np.zeros((NV, 1))]))
    rhs.extend([h] * NV)
    g = st.wrist_distance_gradient()
    d, d0, eps = st.wrist_distance, problem.target_wrist_distance, problem.eps
    band = np.concatenate([g, -g, [0.0]])
    rows += [band, -band]
    rhs += [max(d0 + eps - d, 0.0), max(d - (d0 - eps), 0.0)]
    up = np.clip(np.minimum(problem.upper - x, h), 0.0, None)
    down = np.clip(np.minimum(x - problem.lower, h), 0.0, None)
    bounds = [(0.0, float(u)) for u in up] + [(0.0, float(v)) for v in down] + [(None, None)]
    sol = linprog(cost, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
    if sol.status != 0:
        raise SolverError(f"trunk stationarity LP failed: {sol.message}")
    direction = (sol.x[:NV] - sol.x[NV : 2 * NV]) / h
    rate = (float(sol.fun) - ka * s) / h
    norm = float(np.abs(c).sum()) + ka * float(np.maximum(np.abs(right), np.abs(left)).sum(1).max())
    norm += kt * float(np.maximum(np.abs(r_t), np.abs(l_t)).sum())
    return Stationarity(min(rate, 0.0), direction, norm)


# --------------------------------------------------------------------------- posture.json


def whole_body_reba(
    problem: TrunkPostureProblem, x: np.ndarray, options: Any = None, optimised: bool = False
) -> dict:
    """The REBA scores of posture x (:mod:`ergotasks.human.wholebody`): Table A from the
    whole-body points at theta (:meth:`TrunkPostureProblem.body_points`: trunk, neck, legs;
    ``optimised``: the neck re-posed), Table B from the worse arm at q, Table C with
    ``options`` (:class:`~ergotasks.human.wholebody.REBAOptions`)."""
    from ergotasks.human.wholebody import (
        REBAOptions,
        body_angles,
        group_a_scores,
        wholebody_reba,
        worse_arm,
    )

    opt = options or REBAOptions()
    x = np.asarray(x, dtype=float)
    angles = body_angles(problem.body_points(x, optimised))
    group_a = group_a_scores(angles)
    upper, lower = worse_arm(x[0:4], x[4:8], opt.wrist)
    full = wholebody_reba(group_a, upper, lower, opt)
    return {
        "trunk_flexion_deg": float(angles.trunk_flexion),
        "trunk_side_bending_deg": float(angles.trunk_side_bending),
        "trunk_twist_deg": float(angles.trunk_twist),
        "neck_flexion_deg": float(angles.neck_flexion),
        "knee_flexion_deg": float(angles.knee_flexion),
        "reba_trunk": int(group_a.trunk),
        "reba_neck": int(group_a.neck),
        "reba_legs": int(group_a.legs),
        "reba_table_a": int(group_a.table_a),
        "reba_upper_arm": int(upper),
        "reba_lower_arm": int(lower),
        "reba_score": int(full.score),
    }


def trunk_result_dict(result: PostureResult, to_output: np.ndarray | None = None) -> dict:
    """JSON-ready summary of a trunk solve, the keys of
    :meth:`~ergotasks.posture.problem.PostureResult.to_dict` (points in the world, through
    the trunk model at each posture's theta) plus ``q_*.trunk``, the whole body's points
    (``points_*.body``), the trunk score and the full REBA (``reba_score_init`` /
    ``reba_score_opt``, parts in ``reba_init`` / ``reba_opt``).

    ``to_output``: a rotation (3, 3) applied to every world point and direction (the
    recording's own frame when the problem was built on the recording turned z up).
    """
    from ergotasks.metrics.manipulability import force_ellipsoid

    p: TrunkPostureProblem = result.problem
    out_rot = np.eye(3) if to_output is None else np.asarray(to_output, dtype=float)
    names = ("flexion", "lateral_bending", "axial_rotation")

    def q_dict(x, optimised):
        return {
            "left": x[0:4].tolist(),
            "right": x[4:8].tolist(),
            "trunk": dict(zip(names, x[TRUNK_COLUMNS].tolist(), strict=True)),
            "neck": dict(
                zip(("flexion", "lateral_bending"), p.neck(x, optimised).tolist(), strict=True)
            ),
        }

    def world(v):
        return (out_rot @ np.asarray(v, dtype=float)).tolist()

    def evaluate(x, optimised):
        st = p.state(x)
        frame = p.body.arm_frame(x[TRUNK_COLUMNS])
        manip = p.manipulability_task()
        m = manip.values(st)
        scores = p.arms.arm_scores(x[:8], gradient=False).values
        ev = {
            "score": float(np.max(scores)),
            "score_left": float(scores[0]),
            "score_right": float(scores[1]),
            "manipulability_left": float(m[0]),
            "manipulability_right": float(m[1]),
            "manipulability_deviation": float(np.linalg.norm(m - p.arms.m0)),
            "trunk_score": st.trunk_score.value,
            "wrist_distance_m": st.wrist_distance,
            "cost": p.cost(x),
            "load_direction_torso": st.load_direction.tolist(),
        }
        for k, side in enumerate(("left", "right")):
            ell = force_ellipsoid(st.arms.jacobians[k])
            dirs = out_rot @ frame.rotation @ ell.directions
            ev[f"ellipsoid_{side}"] = {
                "semi_axes": ell.semi_axes.tolist(),
                "directions": dirs.T.tolist(),
            }
        arms = {
            side: {
                "shoulder": world(frame.to_world(p.arms.model.arm(side).shoulder)),
                "elbow": world(frame.to_world(st.arms.elbows[k])),
                "wrist": world(frame.to_world(st.arms.wrists[k])),
            }
            for k, side in enumerate(("left", "right"))
        }
        arms["body"] = {name: world(v) for name, v in p.body_points(x, optimised).items()}
        return ev, arms

    x0, x1 = p.q_init, np.asarray(result.q_opt, dtype=float)
    before, points_init = evaluate(x0, False)
    after, points_opt = evaluate(x1, True)
    reba0, reba1 = whole_body_reba(p, x0), whole_body_reba(p, x1, optimised=True)
    parameters = {
        "alpha": p.alpha,
        "beta": p.arms.beta,
        "gamma": p.arms.gamma,
        "m0": p.arms.m0,
        "eps": p.eps,
        "variant": p.variant,
        "reading": p.arms.reading,
        "aggregation": p.aggregation,
        "trunk_weight": p.trunk_weight,
        "trunk_gamma": p.trunk_gamma,
        "trunk_margin_deg": p.trunk_margin_deg,
        "load_direction_world": world(p.load_direction_world),
        "wrist_distance_m": p.target_wrist_distance,
        "trunk_limits_deg": {
            n: [math.degrees(lo), math.degrees(hi)]
            for n, lo, hi in zip(names, TRUNK_LOWER, TRUNK_UPPER, strict=True)
        },
    }
    extra = {
        "trunk": True,
        "trunk_score_init": before["trunk_score"],
        "trunk_score_opt": after["trunk_score"],
        "reba_score_init": reba0["reba_score"],
        "reba_score_opt": reba1["reba_score"],
        "reba_init": reba0,
        "reba_opt": reba1,
    }
    return posture_summary(
        result, (q_dict(x0, False), q_dict(x1, True)), (points_init, points_opt), (before, after),
        parameters, extra,
    )  # fmt: skip


def optimize_recording_frame(
    recording: Any,
    frame: int,
    load_direction: np.ndarray | None = None,
    backend: str = "placo",
    up: np.ndarray | None = None,
    max_residual: float | None = None,
    trunk_weight: float = TRUNK_DEFAULTS["trunk_weight"],
    trunk_gamma: float | None = None,
    trunk_margin_deg: float = TRUNK_DEFAULTS["trunk_margin_deg"],
    **params: Any,
) -> tuple[PostureResult, dict]:
    """``optimize --trunk``: the trunk problem of one frame of a full-body recording, solved,
    and its :func:`trunk_result_dict` (world points in the recording's frame).

    The whole-body model needs z up, so a recording with another vertical ``up`` is turned
    (:func:`ergotasks.posegen.rotation_between`, as ``assess`` does) for IK, the body fit
    and the load direction; the output is turned back.

    Raises:
        InputError: the recording has no whole-body joints (arms only), or a bad frame.
    """
    from ergotasks.human.ik import solve_ik
    from ergotasks.human.torso import WORLD_UP
    from ergotasks.human.trunk import fit_recording
    from ergotasks.human.wholebody import has_wholebody
    from ergotasks.posegen import rotation_between

    if not has_wholebody(recording):
        raise InputError(
            f"{recording.source}: --trunk needs a full-body recording (pelvis, spine, neck, "
            "head_top, hip, knee and ankle columns); this one has the arm markers only"
        )
    up = WORLD_UP if up is None else unit_direction(np.asarray(up, dtype=float), "vertical")
    load = up if load_direction is None else unit_direction(load_direction, "load direction")
    turn = np.eye(3) if np.allclose(up, WORLD_UP) else rotation_between(up, WORLD_UP).rotation
    body_rec = recording if np.allclose(up, WORLD_UP) else recording.transformed(turn, np.zeros(3))
    kwargs = {} if max_residual is None else {"max_residual": max_residual}
    ik = solve_ik(body_rec, up=WORLD_UP, **kwargs)
    fit = fit_recording(body_rec)
    problem = TrunkPostureProblem.from_ik(
        ik, fit, frame, turn @ load, body_rec, trunk_weight, trunk_gamma, trunk_margin_deg,
        **params,
    )  # fmt: skip
    result = solve_trunk(problem, backend)
    data = trunk_result_dict(result, turn.T)
    return result, data
