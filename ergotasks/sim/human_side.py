"""The human partner of the co-carrying simulation: compliant hands and a skeleton that follows.

Hands (:class:`HumanHands`). The human is not simulated as bodies. Each human hand is a
point ``p_i`` on the object (a site, see :mod:`ergotasks.sim.scene`) pulled by a spring-damper
towards a kinematic target ``p*_i`` that follows the human's intended wrist trajectory, plus a
feed-forward that carries the human's share of the load::

    F_i = (s W / 2) z + K (p*_i - p_i) + D (v*_i - v_i)          [N], i = left, right

with s the human load share (0..1), W = m g the object weight [N], z the world vertical,
K [N/m] and D [N s/m] the hand stiffness and damping. The forces are applied to the object at
the hand points (``xfrc_applied`` at the object's centre of mass with the moment
``(p_i - c) x F_i``), so the human takes s W in statics and follows the object through the
spring. The intended trajectory is the planned object motion carried to the hand points and
delayed by a reaction time (the human follows the robot's lead):
``p*_i(t) = X_obj,ref(t - delay) h_i``. Defaults: K = 300 N/m, D = 40 N s/m, delay 0.1 s
(ergotasks choices: human arm endpoint stiffness in posture is of the order of a few hundred
N/m, Mussa-Ivaldi, Hogan and Bizzi, "Neural, mechanical, and geometric factors subserving arm
posture in humans", J. Neurosci. 5(10), 1985; 0.1 s is a fast reaction time).

Skeleton (:class:`SkeletonTracker`). The shoulders stay fixed (the trunk does not move, as in
the posture optimisation, paper eq. 8), and the wrists follow the human hand points of the
simulated object. Each 4-DoF arm has one redundant DoF (the elbow swivel) for a 3-D wrist
position; it is resolved by damped least squares from the previous frame (continuity) with
a null-space pull towards a prior posture::

    dq = J^+ e + (I - J^+ J) k_n (q_prior - q),   J^+ = J^T (J J^T + lambda^2 I)^-1

iterated (and clipped to the joint limits) until ||e|| < tol, with J the analytic wrist
Jacobian of :class:`ergotasks.human.ArmGeometry` (torso frame). The prior is the posture
optimiser's interpolation ``q_start + s(t) (q_goal - q_start)`` when both postures are given
(s the reference's minimum-jerk phase), else the first solved posture. The ergonomic score is
:func:`ergotasks.metrics.arm_score` of each arm and the bimanual score their max (eq. 7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ergotasks.exceptions import InputError
from ergotasks.human import JOINT_LIMITS, HumanModel, TorsoFrame
from ergotasks.metrics import VARIANTS, arm_score
from ergotasks.sim.kernel import hand_forces

__all__ = [
    "HumanHands",
    "SkeletonSample",
    "SkeletonTracker",
    "facing_frame",
]

UP = np.array([0.0, 0.0, 1.0])
_NOMINAL_Q = np.array([0.1, 0.5, 0.0, -0.3])  # first-frame guess: arm forward, elbow bent


@dataclass(frozen=True)
class HumanHands:
    """Compliant human hands on the object (module docstring).

    Attributes:
        stiffness: K [N/m], >= 0.
        damping: D [N s/m], >= 0.
        delay: Reaction delay of the human's intended trajectory behind the plan [s], >= 0.
    """

    stiffness: float = 300.0
    damping: float = 40.0
    delay: float = 0.1

    def __post_init__(self) -> None:
        for name in ("stiffness", "damping", "delay"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"HumanHands.{name} must be finite and >= 0, got {v!r}")
            object.__setattr__(self, name, v)

    def forces(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        targets: np.ndarray,
        target_velocities: np.ndarray,
        share: float,
        weight: float,
    ) -> np.ndarray:
        """Force of each human hand on the object, (2, 3) [N], world axes.

        Args:
            positions, velocities: Hand points on the object, (2, 3) [m], [m/s].
            targets, target_velocities: Their kinematic targets, (2, 3) [m], [m/s].
            share: Human load share s in [0, 1].
            weight: Object weight W [N].
        """
        f = np.empty((2, 3))
        hand_forces(
            np.asarray(positions, float), np.asarray(velocities, float), np.asarray(targets, float),
            np.asarray(target_velocities, float), float(share), float(weight), self.stiffness,
            self.damping, f,
        )  # fmt: skip
        return f


class SkeletonSample(NamedTuple):
    """The human skeleton at one time.

    Attributes:
        q: Arm angles (2, 4) [rad], rows left, right.
        wrist_error: Distance from each wrist to its hand point (2,) [m] (IK residual).
        score: Per-arm ergonomic score (2,).
        worst: max of the two (paper eq. 7).
        at_limit: (2, 4) True where a joint sits on a limit.
    """

    q: np.ndarray
    wrist_error: np.ndarray
    score: np.ndarray
    worst: float
    at_limit: np.ndarray


def facing_frame(
    hand_points: np.ndarray,
    object_position: np.ndarray,
    forward: float = 0.40,
    below: float = 0.35,
) -> TorsoFrame:
    """A torso frame facing the object, with the hands ``forward`` ahead and ``below`` the
    shoulder midpoint.

    The torso x axis (forward) is the horizontal direction from the hands' midpoint to
    ``object_position`` (the human stands on the far side of the hands), z is world up;
    ``origin = mid(hands) - forward x + below z`` [m].
    """
    hp = np.asarray(hand_points, dtype=float)
    c = np.asarray(object_position, dtype=float)
    if hp.shape != (2, 3) or c.shape != (3,):
        raise InputError("facing_frame needs hand_points (2, 3) and object_position (3,) [m]")
    mid = hp.mean(axis=0)
    x = c - mid
    x[2] = 0.0
    n = float(np.linalg.norm(x))
    if n < 1e-6:
        raise InputError(
            "facing_frame: the object is straight above/below the hands; "
            "the facing direction is undefined"
        )
    x /= n
    y = np.cross(UP, x)
    rot = np.stack([x, y, UP], axis=1)
    return TorsoFrame(mid - forward * x + below * UP, rot)


class SkeletonTracker:
    """Damped least-squares IK of both 4-DoF arms following the wrists (module docstring).

    Args:
        human: The human model (torso frame: x forward, y left, z up).
        frame: Torso pose in the world (:class:`ergotasks.human.TorsoFrame`).
        q_start, q_goal: Optional (2, 4) postures [rad] (rows left, right), e.g. the initial
            and optimised postures of the posture optimiser; the null-space prior interpolates
            them. ``q_start`` alone seeds the first frame.
        variant: Ergonomic score variant (:data:`ergotasks.metrics.VARIANTS`).
        damping: lambda [m] of the damped pseudo-inverse.
        nullspace_gain: k_n per iteration (0..1).
        tolerance: Wrist error that ends the iterations [m].
        max_iterations: Per frame (the first frame gets 20 times more).
    """

    def __init__(
        self,
        human: HumanModel,
        frame: TorsoFrame,
        q_start: np.ndarray | None = None,
        q_goal: np.ndarray | None = None,
        variant: str = "linear",
        damping: float = 0.01,
        nullspace_gain: float = 0.3,
        tolerance: float = 1e-6,
        max_iterations: int = 20,
    ) -> None:
        if variant not in VARIANTS:
            raise InputError(f"score variant {variant!r}; valid: {VARIANTS}")
        self.human = human
        self.frame = TorsoFrame(np.asarray(frame.origin, float), np.asarray(frame.rotation, float))
        if self.frame.origin.shape != (3,) or self.frame.rotation.shape != (3, 3):
            raise InputError("human frame must have origin (3,) and rotation (3, 3)")
        self.q_start = None if q_start is None else self._posture(q_start, "q_start")
        self.q_goal = None if q_goal is None else self._posture(q_goal, "q_goal")
        if self.q_goal is not None and self.q_start is None:
            raise InputError("q_goal needs q_start (the prior interpolates from one to the other)")
        self.variant = variant
        self.damping = float(damping)
        self.nullspace_gain = float(nullspace_gain)
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self._q: np.ndarray | None = None
        self._prior: np.ndarray | None = None

    @staticmethod
    def _posture(q: np.ndarray, name: str) -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.shape != (2, 4) or not np.all(np.isfinite(arr)):
            raise InputError(
                f"{name} must be finite (2, 4) [rad] (rows left, right), got {arr.shape}"
            )
        return np.clip(arr, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])

    def prior(self, s: float) -> np.ndarray:
        """Null-space prior posture at phase s in [0, 1], (2, 4)."""
        if self.q_start is not None and self.q_goal is not None:
            return self.q_start + float(np.clip(s, 0.0, 1.0)) * (self.q_goal - self.q_start)
        if self._prior is None:
            raise InputError("SkeletonTracker.prior needs a first solved frame")
        return self._prior

    def _solve_arm(
        self, a: int, target: np.ndarray, q: np.ndarray, prior: np.ndarray, iterations: int
    ) -> tuple[np.ndarray, float]:
        """DLS iterations; the null-space pull acts on the first one only, so the later ones
        converge on the wrist target (Gauss-Newton with damping)."""
        geom = self.human.arms[a]
        lam2 = self.damping**2 * np.eye(3)
        lo, hi = JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]
        e = target - geom.fk(q).wrist
        err = float(np.linalg.norm(e))
        for it in range(iterations):
            if err < self.tolerance and it > 0:
                break
            jac = geom.wrist_jacobian(q)
            pinv = jac.T @ np.linalg.inv(jac @ jac.T + lam2)
            dq = pinv @ e
            if it == 0:
                dq += (np.eye(4) - pinv @ jac) @ (self.nullspace_gain * (prior - q))
            q = np.clip(q + dq, lo, hi)
            e = target - geom.fk(q).wrist
            err = float(np.linalg.norm(e))
        return q, err

    def track(self, wrists_world: np.ndarray, s: float = 0.0) -> SkeletonSample:
        """Solve the frame whose wrist targets are ``wrists_world`` (2, 3) [m] at phase s."""
        w = np.asarray(wrists_world, dtype=float)
        if w.shape != (2, 3) or not np.all(np.isfinite(w)):
            raise InputError(f"wrists_world must be finite (2, 3) [m], got {w.shape}")
        targets = self.frame.to_torso(w)
        first = self._q is None
        if first:
            q = self.q_start.copy() if self.q_start is not None else np.tile(_NOMINAL_Q, (2, 1))
            prior = q if self.q_start is None else self.prior(s)
            iters = 20 * self.max_iterations
        else:
            q = self._q.copy()
            prior = self.prior(s)
            iters = self.max_iterations
        err = np.empty(2)
        for a in range(2):
            q[a], err[a] = self._solve_arm(a, targets[a], q[a], prior[a], iters)
        self._q = q
        if first and self._prior is None:
            self._prior = q.copy()
        score = np.array([float(arm_score(q[a], self.variant)) for a in range(2)])
        tol = 1e-9
        at_limit = (q <= JOINT_LIMITS[:, 0] + tol) | (q >= JOINT_LIMITS[:, 1] - tol)
        return SkeletonSample(q.copy(), err, score, float(score.max()), at_limit)
