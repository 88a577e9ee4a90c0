"""Robot pose generation: new object and end-effector targets from the optimised wrists.

Paper section "Robot Pose Generation", with the corrections of ``../shared/paper/NOTES.md``.
Every quantity is expressed in one frame, the robot frame R of the paper (any fixed world
frame works); positions are in [m], angles in [rad], poses are 4x4 homogeneous matrices
``[[R, p], [0, 0, 0, 1]]``.

The human holds the object at fixed contact points, so when the wrists move from
(p_wl, p_wr) to the optimised (p_wl_opt, p_wr_opt) the object turns with the wrist-to-wrist
vector::

    v_init = p_wl - p_wr                      (printed as p_wl - p_wl: typo)
    v_opt  = p_wl_opt - p_wr_opt
    theta  = arccos(clip(v_init_n . v_opt_n, -1, 1))    (printed as the dot product itself)
    r      = (v_init_n x v_opt_n) / ||v_init_n x v_opt_n||
    R_o    = I + sin(theta) S_r + (1 - cos(theta)) S_r^2          (Rodrigues, paper eq. 9)

with ``v_n = v / ||v||`` and ``S_r`` the skew matrix of r. ``theta`` is computed as
``atan2(||v_init_n x v_opt_n||, v_init_n . v_opt_n)``, which equals the arccos above but keeps
full precision near 0 and pi.

Degenerate cases:

* parallel vectors (``||v_init_n x v_opt_n|| <= PARALLEL_TOL`` and positive dot product):
  ``R_o = I``, ``angle = 0`` and ``axis = 0``;
* anti-parallel vectors (the wrists swapped sides): every axis perpendicular to v_init turns
  it onto v_opt by pi. We take the one closest to the world vertical z (the object turns about
  a vertical axis, as when the partners walk around each other); if v_init is itself
  vertical, the one closest to world x.

New object pose (the object keeps its grasp on the **left** wrist)::

    R_obj_opt = R_o R_obj_init
    p_obj_opt = p_wl_opt + R_o v_l_init,     v_l_init = p_obj_init - p_wl_init

Each robot end effector keeps its offset from the object, rotated by R_o::

    p_ee_opt = p_obj_opt + R_o (p_ee_init - p_obj_init),     R_ee_opt = R_o R_ee_init

All three are the same rigid motion ``T = [[R_o, p_obj_opt - R_o p_obj_init], [0, 1]]``
applied on the left: ``X_opt = T X_init``. The distance between the robot hands and each
hand's pose relative to the object are therefore preserved exactly.

The posture optimisation (eq. 8) lets the human wrist distance change by up to eps. Only the
direction of the wrist vector enters R_o; the object is placed relative to the left wrist, so
the right wrist's contact point is then off by up to eps (the paper does the same).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ergotasks.exceptions import InputError

PARALLEL_TOL = 1e-12
"""Below this norm of ``v_init_n x v_opt_n`` the two wrist vectors count as (anti-)parallel."""

ORTHONORMAL_TOL = 1e-6
"""Largest accepted entry of ``R^T R - I`` for an input rotation matrix."""

MIN_WRIST_DISTANCE = 1e-6
"""Wrist-to-wrist distances below this [m] leave the vector's direction undefined."""

RotationCase = Literal["general", "parallel", "antiparallel"]

__all__ = [
    "MIN_WRIST_DISTANCE",
    "ORTHONORMAL_TOL",
    "PARALLEL_TOL",
    "PoseTargets",
    "VectorRotation",
    "generate_robot_targets",
    "make_pose",
    "pose_inverse",
    "pose_pair",
    "position_pair",
    "rotation_between",
    "skew",
    "validate_pose",
    "validate_position",
    "validate_rotation",
]


# ----------------------------------------------------------------------------------------
# Small SE(3) helpers and boundary validation (also used by ergotasks.references)
# ----------------------------------------------------------------------------------------


def skew(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix S(v) with ``S(v) @ w == cross(v, w)``, shape ``(3, 3)``."""
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def make_pose(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    """Homogeneous 4x4 pose ``[[R, p], [0, 0, 0, 1]]`` (no validation)."""
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = position
    return pose


def pose_inverse(pose: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 pose, ``[[R^T, -R^T p], [0, 1]]``."""
    rot = pose[:3, :3]
    return make_pose(rot.T, -rot.T @ pose[:3, 3])


def validate_position(value: object, name: str) -> np.ndarray:
    """``value`` as a finite float 3-vector; :class:`InputError` naming ``name`` otherwise."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a 3-vector of numbers [m], got {value!r}") from exc
    if arr.shape != (3,):
        raise InputError(f"{name} must have shape (3,) [m], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {arr.tolist()}")
    return arr.copy()


def validate_rotation(value: object, name: str, tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """``value`` as a proper rotation matrix (R^T R = I within ``tol``, det R = +1)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a 3x3 rotation matrix, got {value!r}") from exc
    if arr.shape != (3, 3):
        raise InputError(f"{name} must have shape (3, 3), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {arr.tolist()}")
    err = float(np.max(np.abs(arr.T @ arr - np.eye(3))))
    if err > tol:
        raise InputError(
            f"{name} is not orthonormal: max |R^T R - I| = {err:.3g} > {tol:g}; "
            "pass a rotation matrix"
        )
    if np.linalg.det(arr) <= 0.0:
        raise InputError(f"{name} has determinant {np.linalg.det(arr):.3g}: it is a reflection")
    return arr.copy()


def validate_pose(value: object, name: str, tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """A rigid pose as a 4x4 array.

    Accepts a 4x4 homogeneous matrix (last row ``[0, 0, 0, 1]``) or a pair
    ``(position (3,), rotation (3, 3))``. Raises :class:`InputError` naming ``name``.
    """
    if isinstance(value, tuple | list) and len(value) == 2:
        pos = validate_position(value[0], f"{name} position")
        rot = validate_rotation(value[1], f"{name} rotation", tol)
        return make_pose(rot, pos)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(
            f"{name} must be a 4x4 pose or a (position, rotation) pair, got {value!r}"
        ) from exc
    if arr.shape != (4, 4):
        raise InputError(
            f"{name} must be a 4x4 pose or a (position, rotation) pair, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {arr.tolist()}")
    if np.max(np.abs(arr[3] - [0.0, 0.0, 0.0, 1.0])) > tol:
        raise InputError(f"{name} last row must be [0, 0, 0, 1], got {arr[3].tolist()}")
    validate_rotation(arr[:3, :3], f"{name} rotation block", tol)
    out = arr.copy()
    out[3] = [0.0, 0.0, 0.0, 1.0]
    return out


def _pair(value: object, name: str) -> tuple[object, object]:
    """Split a (left, right) pair; arrays with a leading axis of 2 are accepted."""
    if isinstance(value, np.ndarray):
        if value.ndim < 1 or value.shape[0] != 2:
            raise InputError(f"{name} must be a (left, right) pair, got shape {value.shape}")
        return value[0], value[1]
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise InputError(f"{name} must be a (left, right) pair, got {value!r}")
    return value[0], value[1]


def position_pair(value: object, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) 3-vectors [m] from a pair or a (2, 3) array."""
    left, right = _pair(value, name)
    return validate_position(left, f"{name}[left]"), validate_position(right, f"{name}[right]")


def pose_pair(value: object, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) 4x4 poses from a pair of poses or a (2, 4, 4) array."""
    left, right = _pair(value, name)
    return validate_pose(left, f"{name}[left]"), validate_pose(right, f"{name}[right]")


# ----------------------------------------------------------------------------------------
# Rotation between the wrist vectors
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VectorRotation:
    """The rotation that turns one direction onto another.

    Attributes:
        rotation: R with ``R @ v_from_n == v_to_n``, shape ``(3, 3)``.
        angle: theta in [0, pi] [rad].
        axis: unit axis r, or zeros(3) in the parallel case (angle 0).
        case: "general", "parallel" (R = I) or "antiparallel" (angle pi, axis chosen).
    """

    rotation: np.ndarray
    angle: float
    axis: np.ndarray
    case: RotationCase


def _perpendicular_axis(v: np.ndarray) -> np.ndarray:
    """Unit vector perpendicular to unit ``v``, closest to world z (world x if v is vertical)."""
    for ref in (np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])):
        w = ref - v * float(v @ ref)
        norm = float(np.linalg.norm(w))
        if norm > 1e-6:
            return w / norm
    raise AssertionError("unreachable: z and x cannot both be parallel to a unit vector")


def rotation_between(v_from: np.ndarray, v_to: np.ndarray) -> VectorRotation:
    """Smallest rotation R_o that turns the direction of ``v_from`` onto that of ``v_to``.

    Paper eq. 9 (Rodrigues) with theta = arccos(v_from_n . v_to_n) and r = v_from_n x v_to_n
    normalised (NOTES.md). Vectors need not be unit length; zero vectors raise
    :class:`InputError`. See the module docstring for the (anti-)parallel cases.
    """
    a = validate_position(v_from, "v_from")
    b = validate_position(v_to, "v_to")
    for name, v in (("v_from", a), ("v_to", b)):
        if np.linalg.norm(v) < MIN_WRIST_DISTANCE:
            raise InputError(
                f"{name} has length {np.linalg.norm(v):.3g} m < {MIN_WRIST_DISTANCE:g} m: "
                "its direction is undefined (do the wrists coincide?)"
            )
    return _rotation_between(a, b)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> VectorRotation:
    """:func:`rotation_between` of finite vectors (3,) longer than MIN_WRIST_DISTANCE."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    (a0, a1, a2), (b0, b1, b2) = a.tolist(), b.tolist()
    cross = np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])  # np.cross's
    sin_norm = float(np.linalg.norm(cross))
    dot = float(a @ b)
    if sin_norm <= PARALLEL_TOL:
        if dot > 0.0:
            return VectorRotation(np.eye(3), 0.0, np.zeros(3), "parallel")
        axis = _perpendicular_axis(a)
        s = skew(axis)
        # theta = pi: R = I + 2 S^2 (sin pi = 0, 1 - cos pi = 2).
        return VectorRotation(np.eye(3) + 2.0 * s @ s, float(np.pi), axis, "antiparallel")
    axis = cross / sin_norm
    theta = float(np.arctan2(sin_norm, dot))
    s = skew(axis)
    rot = np.eye(3) + np.sin(theta) * s + (1.0 - np.cos(theta)) * (s @ s)
    return VectorRotation(rot, theta, axis, "general")


# ----------------------------------------------------------------------------------------
# Targets
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PoseTargets:
    """Generated targets, all in the robot frame.

    Attributes:
        object_pose: New object pose, 4x4.
        ee_left: New left robot end-effector pose, 4x4.
        ee_right: New right robot end-effector pose, 4x4.
        rotation: R_o, shape (3, 3).
        angle: theta [rad], in [0, pi].
        axis: Unit rotation axis r, zeros(3) when R_o = I.
        transform: The rigid motion T (4x4) with ``X_opt = T @ X_init`` for the object and
            both end effectors.
        case: "general", "parallel" or "antiparallel" (see :class:`VectorRotation`).
        wrist_distance_change: ``||v_opt|| - ||v_init||`` [m]; non-zero values mean the right
            wrist's contact point is off the object by that much (the object follows the
            left wrist).
    """

    object_pose: np.ndarray
    ee_left: np.ndarray
    ee_right: np.ndarray
    rotation: np.ndarray
    angle: float
    axis: np.ndarray
    transform: np.ndarray
    case: RotationCase
    wrist_distance_change: float


def generate_robot_targets(
    wrist_init: object,
    wrist_opt: object,
    object_pose_init: object,
    ee_init: object,
    *,
    validate: bool = True,
) -> PoseTargets:
    """New object and robot end-effector poses from the initial and optimised human wrists.

    Paper section "Robot Pose Generation" with the corrections of NOTES.md (module docstring).

    Args:
        wrist_init: (left, right) initial human wrist positions p_wl, p_wr [m], or a (2, 3)
            array.
        wrist_opt: (left, right) optimised wrist positions p_wl_opt, p_wr_opt [m].
        object_pose_init: Initial object pose x_o: 4x4 matrix or (position, rotation) pair.
        ee_init: (left, right) initial robot end-effector poses x_rl, x_rr (4x4 each), or a
            (2, 4, 4) array.
        validate: False skips the checks of shapes, finiteness and orthonormality, for
            callers whose arrays are built by ergotasks (a (2, 3), a 4x4 and a (2, 4, 4)
            array); the wrist-distance check stays.

    Returns:
        :class:`PoseTargets`.

    Raises:
        InputError: wrong shape, non-finite value, non-orthonormal rotation or coincident
            wrists; the message names the argument.
    """
    if validate:
        wl, wr = position_pair(wrist_init, "wrist_init")
        wl_opt, wr_opt = position_pair(wrist_opt, "wrist_opt")
        obj = validate_pose(object_pose_init, "object_pose_init")
        ee_l, ee_r = pose_pair(ee_init, "ee_init")
    else:
        (wl, wr), (wl_opt, wr_opt) = wrist_init, wrist_opt
        obj, (ee_l, ee_r) = object_pose_init, ee_init

    v_init = wl - wr
    v_opt = wl_opt - wr_opt
    norms = float(np.linalg.norm(v_init)), float(np.linalg.norm(v_opt))
    for name, norm in zip(("wrist_init", "wrist_opt"), norms, strict=True):
        if norm < MIN_WRIST_DISTANCE:
            raise InputError(
                f"{name}: left and right wrists are {norm:.3g} m apart "
                f"(< {MIN_WRIST_DISTANCE:g} m); the wrist-to-wrist direction is undefined"
            )
    rot = _rotation_between(v_init, v_opt)
    r_o = rot.rotation

    v_l_init = obj[:3, 3] - wl
    p_obj_opt = wl_opt + r_o @ v_l_init
    transform = make_pose(r_o, p_obj_opt - r_o @ obj[:3, 3])

    def moved(pose: np.ndarray) -> np.ndarray:
        # R_o R_init and p_obj_opt + R_o (p_init - p_obj_init), written out so that the
        # object position is exactly p_wl_opt + R_o v_l_init.
        return make_pose(r_o @ pose[:3, :3], p_obj_opt + r_o @ (pose[:3, 3] - obj[:3, 3]))

    return PoseTargets(
        object_pose=make_pose(r_o @ obj[:3, :3], p_obj_opt),
        ee_left=moved(ee_l),
        ee_right=moved(ee_r),
        rotation=r_o,
        angle=rot.angle,
        axis=rot.axis,
        transform=transform,
        case=rot.case,
        wrist_distance_change=norms[1] - norms[0],
    )
