"""Kinematic state of both arms at one configuration, computed once and shared by every task.

:meth:`PostureState.at` evaluates both arms in one pass with the closed-form kinematics of
:func:`ergotasks.human.arm.arm_kinematics` (joint axes, elbow, wrist, wrist Jacobian) and maps
them into the torso frame, ``p_torso = shoulder + ARM_TO_TORSO[side] @ p_arm``. The Hessians
dJ/dq (and the third derivatives) are computed only when first asked for, then kept: most
states of an optimisation (band corrections, exact costs, feasibility checks) need positions
and Jacobians only. Every array of a state is read-only.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ergotasks.exceptions import InputError
from ergotasks.human.arm import (
    ARM_TO_TORSO,
    ArmKinematics,
    ProjectedDerivatives,
    arm_pair_kinematics,
    jacobian_derivatives,
    jacobian_second_derivatives,
    projected_jacobian_derivatives,
)
from ergotasks.human.model import HumanModel

N_DOF = 8  # q = [q_l1..q_l4, q_r1..q_r4]
LEFT = slice(0, 4)
RIGHT = slice(4, 8)
#: Arm frames in the torso frame, (2, 3, 3) [left, right] (:data:`ARM_TO_TORSO`).
ARM_FRAMES = np.stack([ARM_TO_TORSO["left"], ARM_TO_TORSO["right"]])
_FRAMES_T = ARM_FRAMES.transpose(0, 2, 1)
_SIGNS = np.array([[1.0], [-1.0]])  # d||p_wl - p_wr|| / dq: + on the left arm, - on the right


def stack_q(q_left: np.ndarray, q_right: np.ndarray) -> np.ndarray:
    """The 8-vector [q_l; q_r] [rad]."""
    q = np.concatenate(
        [np.asarray(q_left, dtype=float).reshape(4), np.asarray(q_right, dtype=float).reshape(4)]
    )
    if not np.isfinite(q).all():
        raise InputError(f"posture angles must be finite, got {q.tolist()}")
    return q


class ModelConstants(NamedTuple):
    """What :meth:`PostureState.at` needs of a :class:`HumanModel`, as arrays and floats.

    Attributes:
        model: The model.
        shoulders: Shoulder positions (2, 1, 3) in the torso frame [m] (left, right).
        upper_arms, forearms: Segment lengths [m] (left, right).
    """

    model: HumanModel
    shoulders: np.ndarray
    upper_arms: list[float]
    forearms: list[float]

    @classmethod
    def of(cls, model: HumanModel) -> ModelConstants:
        """The constants of ``model``."""
        if not isinstance(model, HumanModel):
            raise InputError(f"expected a HumanModel, got {type(model).__name__}")
        shoulders = np.stack([model.left.shoulder, model.right.shoulder])[:, None, :]
        return cls(
            model,
            shoulders,
            [model.left.upper_arm, model.right.upper_arm],
            [model.left.forearm, model.right.forearm],
        )


_CONSTANTS: dict[int, ModelConstants] = {}
_CONSTANTS_SIZE = 16


def model_constants(model: HumanModel) -> ModelConstants:
    """:class:`ModelConstants` of ``model``, kept for the last few models used."""
    hit = _CONSTANTS.get(id(model))
    if hit is not None and hit.model is model:
        return hit
    consts = ModelConstants.of(model)
    if len(_CONSTANTS) >= _CONSTANTS_SIZE:
        _CONSTANTS.clear()
    _CONSTANTS[id(model)] = consts
    return consts


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class ArmState:
    """Kinematics of one arm in the torso frame (its arrays are read-only views of the state).

    Attributes:
        q: (4,) [rad]; elbow, wrist: (3,) [m]; jacobian: wrist Jacobian (3, 4) [m/rad];
        hessian: dJ/dq (3, 4, 4) [m/rad^2], ``hessian[:, :, j] = dJ/dq_j`` (computed on first
        access when the state came from :meth:`PostureState.at`).
    """

    __slots__ = ("q", "elbow", "wrist", "jacobian", "_hessian", "_owner", "_index")

    def __init__(
        self,
        q: np.ndarray,
        elbow: np.ndarray,
        wrist: np.ndarray,
        jacobian: np.ndarray,
        hessian: np.ndarray,
    ) -> None:
        self.q = q
        self.elbow = elbow
        self.wrist = wrist
        self.jacobian = jacobian
        self._hessian = hessian
        self._owner: PostureState | None = None
        self._index = 0

    @classmethod
    def _of(cls, state: PostureState, k: int) -> ArmState:
        arm = cls(
            state.q[4 * k : 4 * k + 4], state.elbows[k], state.wrists[k], state.jacobians[k], None
        )
        arm._owner, arm._index = state, k
        return arm

    @property
    def hessian(self) -> np.ndarray:
        """dJ/dq (3, 4, 4) [m/rad^2] in the torso frame."""
        if self._hessian is None and self._owner is not None:
            self._hessian = self._owner.hessians[self._index]
        return self._hessian

    def __repr__(self) -> str:
        return (
            f"ArmState(q={np.round(self.q, 6).tolist()}, wrist={np.round(self.wrist, 6).tolist()})"
        )


class PostureState:
    """Both arms at q = [q_l; q_r] (8,) [rad], torso frame (every array read-only).

    Build it with :meth:`at`. Stacked arrays have a leading (left, right) axis.

    Attributes:
        q: (8,) [rad].
        elbows, wrists: (2, 3) [m].
        jacobians: Wrist Jacobians (2, 3, 4) [m/rad].
        kinematics: Arm-frame :class:`~ergotasks.human.arm.ArmKinematics` of both arms
            (leading axis 2), or None for a state assembled from :class:`ArmState` objects.
        left, right: The arms as :class:`ArmState`.
    """

    __slots__ = (
        "q",
        "elbows",
        "wrists",
        "jacobians",
        "kinematics",
        "_hessians",
        "_derivatives",
        "_third",
        "_left",
        "_right",
        "_distance",
        "_gradient",
    )

    def __init__(self, q: np.ndarray, left: ArmState, right: ArmState) -> None:
        """A state from two :class:`ArmState` (prefer :meth:`at`)."""
        self.q = _frozen(np.array(q, dtype=float).reshape(N_DOF))
        self.elbows = _frozen(np.stack([left.elbow, right.elbow]))
        self.wrists = _frozen(np.stack([left.wrist, right.wrist]))
        self.jacobians = _frozen(np.stack([left.jacobian, right.jacobian]))
        self.kinematics: ArmKinematics | None = None
        self._hessians = _frozen(np.stack([left.hessian, right.hessian]))
        self._derivatives = self._third = None
        self._left, self._right = left, right
        self._distance: float | None = None
        self._gradient: np.ndarray | None = None

    @classmethod
    def at(cls, model: HumanModel | ModelConstants, q: np.ndarray) -> PostureState:
        """FK and wrist Jacobians of both arms at q = [q_l; q_r] (8,) [rad], in one pass.

        ``model`` may also be its :class:`ModelConstants`. Hessians follow on demand.
        """
        consts = model if isinstance(model, ModelConstants) else model_constants(model)
        qa = np.array(q, dtype=float)
        if qa.size != N_DOF:
            raise InputError(f"a posture has {N_DOF} angles [q_l; q_r], got shape {qa.shape}")
        kin = arm_pair_kinematics(qa, consts.upper_arms, consts.forearms)
        self = cls.__new__(cls)
        pts = _frozen(kin.points @ _FRAMES_T + consts.shoulders)
        self.q = _frozen(qa.reshape(N_DOF))
        self.elbows = pts[:, 0]
        self.wrists = pts[:, 1]
        self.jacobians = _frozen(ARM_FRAMES @ kin.columns.transpose(0, 2, 1))
        self.kinematics = kin
        self._hessians = self._derivatives = self._third = None
        self._left = self._right = None
        self._distance = self._gradient = None
        return self

    @property
    def nv(self) -> int:
        """Number of variables of q (8: the arm joints [q_l; q_r]); tasks size their
        Jacobians (k, nv) by it."""
        return self.q.size

    # ----------------------------------------------------------------- arms
    @property
    def left(self) -> ArmState:
        """The left arm."""
        if self._left is None:
            self._left = ArmState._of(self, 0)
        return self._left

    @property
    def right(self) -> ArmState:
        """The right arm."""
        if self._right is None:
            self._right = ArmState._of(self, 1)
        return self._right

    # ----------------------------------------------------------------- derivatives (lazy)
    @property
    def derivatives(self) -> np.ndarray:
        """Arm-frame dJ_a/dq_j as rows, (2, 4, 4, 3) [arm, a, j, xyz] [m/rad^2].

        :func:`ergotasks.human.arm.jacobian_derivatives`; computed once, on first use.
        """
        if self._derivatives is None:
            if self.kinematics is None:  # assembled from ArmStates: back from the torso frame
                h = np.einsum("kxy,kxaj->kajy", ARM_FRAMES, self._hessians)
                self._derivatives = _frozen(np.ascontiguousarray(h))
            else:
                self._derivatives = _frozen(jacobian_derivatives(self.kinematics))
        return self._derivatives

    @property
    def hessians(self) -> np.ndarray:
        """dJ/dq in the torso frame, (2, 3, 4, 4) [m/rad^2], ``[k, :, :, j] = dJ_k/dq_j``."""
        if self._hessians is None:
            d = self.derivatives.reshape(2, 16, 3) @ _FRAMES_T
            self._hessians = _frozen(d.reshape(2, 4, 4, 3).transpose(0, 3, 1, 2))
        return self._hessians

    def wrist_third_derivatives(self) -> np.ndarray:
        """d2J/dq_j dq_k in the torso frame, (2, 3, 4, 4, 4) [arm, xyz, a, j, k] [m/rad^3]."""
        if self._third is None:
            kin = self._arm_kinematics()
            t = jacobian_second_derivatives(kin, self.derivatives)  # (2, a, j, k, xyz)
            self._third = _frozen(np.einsum("kxy,kajly->kxajl", ARM_FRAMES, t))
        return self._third

    def projected_derivatives(
        self, u_arm: np.ndarray, second: bool = False, u_cross: np.ndarray | None = None
    ) -> ProjectedDerivatives:
        """u_k . dJ/dq (2, 4, 4) and u_k . d2J/dq2 (2, 4, 4, 4) of each arm k, u_arm (2, 3).

        u_arm is in the ARM frames (``u_cross``: its cross-product matrices, optional);
        :func:`ergotasks.human.arm.projected_jacobian_derivatives` (nothing is cached).
        """
        return projected_jacobian_derivatives(self._arm_kinematics(), u_arm, second, u_cross)

    def _arm_kinematics(self) -> ArmKinematics:
        if self.kinematics is None:
            raise InputError("arm-frame kinematics need a state built by PostureState.at")
        return self.kinematics

    # ----------------------------------------------------------------- wrist distance
    @property
    def wrist_vector(self) -> np.ndarray:
        """p_wl - p_wr [m]."""
        return self.wrists[0] - self.wrists[1]

    @property
    def wrist_distance(self) -> float:
        """||p_wl - p_wr|| [m]."""
        if self._distance is None:
            x, y, z = (self.wrists[0] - self.wrists[1]).tolist()
            self._distance = math.sqrt(x * x + y * y + z * z)
        return self._distance

    def wrist_distance_gradient(self) -> np.ndarray:
        """d ||p_wl - p_wr|| / dq, (8,) [m/rad] (read-only; zero where the wrists meet)."""
        if self._gradient is None:
            v = self.wrists[0] - self.wrists[1]
            n = self.wrist_distance
            unit = v / n if n > 1e-12 else np.zeros(3)
            self._gradient = _frozen((_SIGNS * (unit @ self.jacobians)).reshape(N_DOF))
        return self._gradient

    def __repr__(self) -> str:
        return f"PostureState(q={np.round(self.q, 6).tolist()})"
