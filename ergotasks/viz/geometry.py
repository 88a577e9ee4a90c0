"""Pure geometry of the Meshcat scenes (no meshcat here): the value types, input checks,
segment and ellipsoid poses, and the human's joint centres and force ellipsoids in the world.

World frame: the robot frame R of the paper (z up, metres).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ergotasks.exceptions import InputError
from ergotasks.human.arm import SIDES
from ergotasks.human.torso import TorsoFrame
from ergotasks.human.trunk import (
    ANKLE_HEIGHT_FRACTION,
    CHIN_HEIGHT_FRACTION,
    FOOT_LENGTH_FRACTION,
    HIP_BREADTH_FRACTION,
    HIP_HEIGHT_FRACTION,
    KNEE_HEIGHT_FRACTION,
    SHOULDER_HEIGHT_FRACTION,
)
from ergotasks.metrics.manipulability import force_ellipsoid
from ergotasks.posegen import rotation_between, validate_position

if TYPE_CHECKING:
    from ergotasks.human.model import HumanModel

KINDS = ("robots", "objects", "skeletons", "ellipsoids", "frames", "bodies")
"""The folders of a scene, one per kind of item."""

JOINTS = ("shoulder", "elbow", "wrist")
"""The joints of one skeleton arm."""

INITIAL_COLOR = 0x9E9E9E
"""Grey: the measured (initial) posture."""

OPTIMISED_COLOR = 0x2CA02C
"""Green: the optimised posture."""

OBJECT_COLOR = 0xC8A165
"""Cardboard brown: the carried object."""

ELLIPSOID_COLORS = {"left": 0x1F77B4, "right": 0xD62728}
"""Force ellipsoid colours per arm (the tab:blue / tab:red of :mod:`ergotasks.viz.plots`)."""

HUMAN_COLOR = 0xE4572E
"""Vermilion (a work vest): the human body that the simulation moves; unlike every other
colour of the scene (the cardboard object included), so a screenshot can find it."""

ROBOT_PRIMITIVE_COLOR = 0x4C5B6B
"""Slate: CURI's torso and base (the Panda meshes keep their own colour)."""

FLOOR_COLOR = 0xD9D4CC
"""Light warm grey: the floor."""

FLOOR_THICKNESS = 0.01  # [m]

MIN_LENGTH = 1e-9  # [m] segments shorter than this are drawn with this length
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")
_Y = np.array([0.0, 1.0, 0.0])
# meshcat cylinders run along y, URDF / coal cylinders along z: this turns y onto z.
_Y_TO_Z = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


class SkeletonArm(NamedTuple):
    """Joint centres of one arm in the world frame [m], each (3,)."""

    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray


class SegmentPose(NamedTuple):
    """Pose of a segment drawn as a y-axis cylinder.

    Attributes:
        pose: 4x4 rigid pose; origin at the segment midpoint, local y along start -> end.
        length: Segment length [m] (at least :data:`MIN_LENGTH`).
    """

    pose: np.ndarray
    length: float


class WorldEllipsoid(NamedTuple):
    """A force ellipsoid placed in the world.

    Attributes:
        center: Ellipsoid centre (the wrist) [m], (3,).
        semi_axes: Semi-axis lengths [1/m] (force per unit joint torque), (3,).
        directions: Unit semi-axis directions in world axes, as columns, (3, 3).
        near_singular: True when the singular floor of
            :func:`~ergotasks.metrics.manipulability.force_ellipsoid` binds.
    """

    center: np.ndarray
    semi_axes: np.ndarray
    directions: np.ndarray
    near_singular: bool = False


class NodePose(NamedTuple):
    """A transform for one scene node (path relative to the scene root)."""

    path: str
    matrix: np.ndarray
    scaled: bool = False  # True: the matrix carries a scale (animated as a scale track)


class CameraFraming(NamedTuple):
    """Where :meth:`Scene.frame_camera <ergotasks.viz.meshcat_scene.Scene.frame_camera>` put
    the camera: ``position`` and ``target`` [m] (world), the framed box ``lower``/``upper``."""

    position: np.ndarray
    target: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class AnimationInfo(NamedTuple):
    """What :meth:`Scene.animate` sent.

    Attributes:
        duration: Clip duration [s] (last time minus first time).
        n_frames: Number of key frames.
        fps: Frame rate the key times were expressed in [1/s].
        paths: Animated node paths (the nodes that move), relative to the scene root.
    """

    duration: float
    n_frames: int
    fps: float
    paths: tuple[str, ...]


def _name(value: object, what: str) -> str:
    if not isinstance(value, str) or not _NAME.match(value):
        raise InputError(
            f"{what} name must be a non-empty string of letters, digits, '_', '.' or '-', "
            f"got {value!r}"
        )
    return value


def _positive(value: object, what: str) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be a positive number, got {value!r}") from exc
    if not (math.isfinite(x) and x > 0.0):
        raise InputError(f"{what} must be a positive finite number, got {value!r}")
    return x


def _color(value: object, opacity: float | None, what: str) -> tuple[int, float]:
    """(0xRRGGBB, opacity) from 0xRRGGBB, '#rrggbb' or RGB(A) floats in [0, 1]."""
    alpha = 1.0
    if isinstance(value, bool):
        raise InputError(f"{what} colour must be 0xRRGGBB, '#rrggbb' or RGB(A), got {value!r}")
    if isinstance(value, int | np.integer):
        rgb = int(value)
        if not 0 <= rgb <= 0xFFFFFF:
            raise InputError(f"{what} colour must be in [0, 0xFFFFFF], got {value!r}")
    elif isinstance(value, str) and re.fullmatch(r"#[0-9A-Fa-f]{6}", value):
        rgb = int(value[1:], 16)
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(
                f"{what} colour must be 0xRRGGBB, '#rrggbb' or RGB(A), got {value!r}"
            ) from exc
        if arr.shape not in ((3,), (4,)) or not np.all((arr >= 0.0) & (arr <= 1.0)):
            raise InputError(f"{what} colour must be RGB(A) floats in [0, 1], got {value!r}")
        r, g, b = (int(round(255 * c)) for c in arr[:3])
        rgb = (r << 16) | (g << 8) | b
        if arr.shape == (4,):
            alpha = float(arr[3])
    if opacity is not None:
        alpha = float(opacity)
    if not (math.isfinite(alpha) and 0.0 <= alpha <= 1.0):
        raise InputError(f"{what} opacity must be in [0, 1], got {alpha!r}")
    return rgb, alpha


def segment_pose(start: np.ndarray, end: np.ndarray) -> SegmentPose:
    """Pose that draws a unit-height y-axis cylinder from ``start`` to ``end`` [m].

    With ``S = diag(1, length, 1)``, ``pose @ S`` maps the cylinder's end caps (local
    y = -1/2, +1/2) onto ``start`` and ``end``. The rotation is the smallest one turning y onto
    the segment direction (:func:`ergotasks.posegen.rotation_between`). Shorter than
    :data:`MIN_LENGTH`: no rotation and length :data:`MIN_LENGTH`.
    """
    a = validate_position(start, "segment start")
    b = validate_position(end, "segment end")
    d = b - a
    length = float(np.linalg.norm(d))
    rot = np.eye(3) if length < 1e-6 else rotation_between(_Y, d).rotation
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = 0.5 * (a + b)
    return SegmentPose(pose, max(length, MIN_LENGTH))


def _check_ellipsoid(
    semi_axes: object, directions: object, what: str
) -> tuple[np.ndarray, np.ndarray]:
    """Positive finite (3,) semi-axes and right-handed orthonormal (3, 3) directions.

    Directions with determinant -1 (``numpy.linalg.eigh`` may return them) get their last
    column negated: the ellipsoid is symmetric, so it is the same set.
    """
    axes = np.asarray(semi_axes, dtype=float)
    if axes.shape != (3,) or not np.all(np.isfinite(axes)) or np.any(axes <= 0.0):
        raise InputError(f"{what} semi-axes must be 3 positive finite numbers, got {semi_axes!r}")
    dirs = np.asarray(directions, dtype=float)
    if dirs.shape != (3, 3) or not np.all(np.isfinite(dirs)):
        raise InputError(f"{what} directions must be a finite 3x3 matrix, got {directions!r}")
    err = float(np.max(np.abs(dirs.T @ dirs - np.eye(3))))
    if err > 1e-6:
        raise InputError(
            f"{what} directions must be orthonormal columns: max |D^T D - I| = {err:.3g}"
        )
    if np.linalg.det(dirs) < 0.0:
        dirs = dirs.copy()
        dirs[:, 2] *= -1.0
    return axes.copy(), dirs.copy()


def _ellipsoid_parts(
    center: object,
    semi_axes: object,
    directions: object,
    scale: float,
    max_radius: float | None,
    what: str,
) -> tuple[np.ndarray, np.ndarray]:
    """(rigid pose [R, c], radii [m]) of an ellipsoid drawn in metres."""
    c = validate_position(center, f"{what} centre")
    axes, dirs = _check_ellipsoid(semi_axes, directions, what)
    radii = scale * axes
    if max_radius is not None:
        radii = np.minimum(radii, max_radius)
    pose = np.eye(4)
    pose[:3, :3] = dirs
    pose[:3, 3] = c
    return pose, radii


def ellipsoid_matrix(
    center: np.ndarray,
    semi_axes: np.ndarray,
    directions: np.ndarray,
    scale: float = 1.0,
    max_radius: float | None = None,
) -> np.ndarray:
    """4x4 affine map of the unit sphere onto the ellipsoid, ``[[D diag(r), c], [0, 1]]``.

    Args:
        center: Centre c [m], (3,).
        semi_axes: Semi-axis lengths a, (3,), in any unit (force ellipsoids: [1/m]).
        directions: Orthonormal semi-axis directions D as columns, (3, 3).
        scale: Drawing scale [m per unit of ``semi_axes``]; radii r = scale * a [m].
        max_radius: Optional cap on each drawn radius [m].

    Column i of the 3x3 block is r_i d_i: its norm is the drawn radius and its direction the
    semi-axis direction (sign flipped on the last column when det D = -1, see
    :func:`_check_ellipsoid`).
    """
    scale = _positive(scale, "ellipsoid scale")
    cap = None if max_radius is None else _positive(max_radius, "ellipsoid max_radius")
    pose, radii = _ellipsoid_parts(center, semi_axes, directions, scale, cap, "ellipsoid")
    out = pose.copy()
    out[:3, :3] = pose[:3, :3] * radii
    return out


def _to_skeleton_arm(value: object, side: str) -> SkeletonArm:
    if isinstance(value, Mapping):
        missing = [j for j in JOINTS if j not in value]
        extra = sorted(set(value) - set(JOINTS))
        if missing or extra:
            raise InputError(
                f"skeleton {side} arm needs exactly the keys {JOINTS}; "
                f"missing {missing}, unknown {extra}"
            )
        items = [value[j] for j in JOINTS]
    elif all(hasattr(value, j) for j in JOINTS):
        items = [getattr(value, j) for j in JOINTS]
    else:
        raise InputError(
            f"skeleton {side} arm must be a mapping or object with {JOINTS}, got {value!r}"
        )
    return SkeletonArm(
        *(validate_position(p, f"skeleton {side} {j}") for p, j in zip(items, JOINTS, strict=True))
    )


def _to_skeleton(points: object) -> dict[str, SkeletonArm]:
    if not isinstance(points, Mapping) or not points:
        raise InputError(
            "skeleton points must be a mapping side -> {shoulder, elbow, wrist}, "
            f"with side in {SIDES}, got {points!r}"
        )
    unknown = sorted(set(points) - set(SIDES))
    if unknown:
        raise InputError(f"skeleton sides must be in {SIDES}, got {unknown}")
    return {s: _to_skeleton_arm(points[s], s) for s in SIDES if s in points}


def skeleton_points(
    model: HumanModel,
    q_left: np.ndarray,
    q_right: np.ndarray,
    torso: TorsoFrame | None = None,
) -> dict[str, SkeletonArm]:
    """World joint centres of ``model`` at (q_left, q_right) (4,) [rad], per side.

    ``torso`` places the torso frame in the world (default: the identity); positions come from
    :meth:`ArmGeometry.fk <ergotasks.human.model.ArmGeometry.fk>` (paper eq. 1, 4).
    """
    frame = TorsoFrame.identity() if torso is None else torso
    out = {}
    for side, q in (("left", q_left), ("right", q_right)):
        q = np.asarray(q, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)):
            raise InputError(f"{side} arm q must be 4 finite angles [rad], got {q!r}")
        arm = model.arm(side)
        pts = arm.fk(q)
        out[side] = SkeletonArm(
            frame.to_world(arm.shoulder), frame.to_world(pts.elbow), frame.to_world(pts.wrist)
        )
    return out


def wrist_force_ellipsoids(
    model: HumanModel,
    q_left: np.ndarray,
    q_right: np.ndarray,
    torso: TorsoFrame | None = None,
) -> dict[str, WorldEllipsoid]:
    """Force manipulability ellipsoids of both wrists, in the world, per side.

    {f : f^T J J^T f <= 1} with J the 3x4 wrist Jacobian (torso frame), i.e. the ellipsoid of
    M^F = (J J^T)^-1 (:func:`~ergotasks.metrics.manipulability.force_ellipsoid`): semi-axes
    sqrt(eig(M^F)) [1/m], directions rotated into world axes by the torso rotation.
    """
    frame = TorsoFrame.identity() if torso is None else torso
    points = skeleton_points(model, q_left, q_right, frame)
    out = {}
    for side, q in (("left", q_left), ("right", q_right)):
        ell = force_ellipsoid(model.arm(side).wrist_jacobian(np.asarray(q, dtype=float)))
        out[side] = WorldEllipsoid(
            points[side].wrist,
            np.asarray(ell.semi_axes, dtype=float),
            np.asarray(frame.rotation, dtype=float) @ ell.directions,
            bool(ell.near_singular),
        )
    return out


# ----------------------------------------------------------------------------------------
# The human drawn as a body of capsules
# ----------------------------------------------------------------------------------------

# Heights above the floor and widths as fractions of body height H (Drillis and Contini in
# Winter, Fig. 4.1): :mod:`ergotasks.human.trunk`.
HIP_WIDTH_FRACTION = HIP_BREADTH_FRACTION

# Capsule radii as fractions of H: an ergotasks drawing choice (a slim adult at H = 1.75 m:
# trunk 0.13 m, upper arm 0.045 m, forearm 0.035 m, head 0.10 m).
BODY_RADIUS_FRACTIONS = {
    "trunk": 0.075,
    "shoulders": 0.035,
    "neck": 0.03,
    "head": 0.057,
    "upper_arm": 0.026,
    "forearm": 0.02,
    "hand": 0.024,
    "thigh": 0.04,
    "shank": 0.03,
    "foot": 0.02,
}


class Capsule(NamedTuple):
    """A capsule from ``start`` to ``end`` [m] (3,) of ``radius`` [m] (a sphere if they meet)."""

    start: np.ndarray
    end: np.ndarray
    radius: float


def body_segment_names(legs: bool) -> tuple[str, ...]:
    """The capsules of a body: trunk, shoulders, neck, head, each arm (and each leg)."""
    names = ["trunk", "shoulders", "neck", "head"]
    for side in SIDES:
        names += [f"{side}_upper_arm", f"{side}_forearm", f"{side}_hand"]
    if legs:
        for side in SIDES:
            names += [f"{side}_thigh", f"{side}_shank", f"{side}_foot"]
    return tuple(names)


def body_capsules(
    arms: Mapping[str, SkeletonArm],
    torso: TorsoFrame,
    height: float,
    floor_z: float | None = 0.0,
) -> dict[str, Capsule]:
    """Capsules of a standing human body in the world [m].

    The arms come from the joint centres (:func:`skeleton_points`); the rest is placed from
    the torso frame (origin at the shoulder midpoint, z up, x forward) with the Drillis and
    Contini height fractions of body height ``height`` H [m]: the hips 0.288 H below the
    shoulders, the chin 0.052 H above them. Legs are drawn only when the floor is known
    (``floor_z`` [m], world z) and lies below the hips: straight legs from the hips to the
    ankles 0.039 H above the floor, the knees at the Drillis and Contini ratio between them,
    the feet forward on the floor. The trunk, neck, head and legs do not depend on the arms.
    """
    h = _positive(height, "body height")
    missing = [s for s in SIDES if s not in arms]
    if missing:
        raise InputError(f"a body needs both arms; missing {missing}")
    r = {k: v * h for k, v in BODY_RADIUS_FRACTIONS.items()}
    rot = np.asarray(torso.rotation, dtype=float)
    fwd, left, up = rot[:, 0], rot[:, 1], rot[:, 2]
    mid = np.asarray(torso.origin, dtype=float)
    hip = mid - (SHOULDER_HEIGHT_FRACTION - HIP_HEIGHT_FRACTION) * h * up
    chin = mid + (CHIN_HEIGHT_FRACTION - SHOULDER_HEIGHT_FRACTION) * h * up
    trunk = (mid - 0.5 * r["trunk"] * up, hip + 0.3 * r["trunk"] * up)
    out = _upper_body(arms, trunk, (mid, chin), up, r)
    if floor_z is None or float(hip[2]) <= float(floor_z) + ANKLE_HEIGHT_FRACTION * h:
        return out
    ankle_z = float(floor_z) + ANKLE_HEIGHT_FRACTION * h
    knee_ratio = (KNEE_HEIGHT_FRACTION - ANKLE_HEIGHT_FRACTION) / (
        HIP_HEIGHT_FRACTION - ANKLE_HEIGHT_FRACTION
    )
    for side, sign in (("left", 1.0), ("right", -1.0)):
        top = hip + sign * 0.5 * HIP_WIDTH_FRACTION * h * left
        ankle = top.copy()
        ankle[2] = ankle_z
        knee = ankle + knee_ratio * (top - ankle)
        out |= _leg(side, top, knee, ankle, fwd, h, r)
    return out


def _upper_body(
    arms: Mapping[str, SkeletonArm], trunk: tuple[np.ndarray, np.ndarray],
    neck: tuple[np.ndarray, np.ndarray], head_axis: np.ndarray, radius: Mapping[str, float],
) -> dict[str, Capsule]:  # fmt: skip
    """Trunk and neck (start, end), the shoulder line, the head (a sphere one head radius
    beyond the neck's end along ``head_axis``) and both arms."""
    head = neck[1] + radius["head"] * head_axis
    out = {
        "trunk": Capsule(*trunk, radius["trunk"]),
        "shoulders": Capsule(arms["right"].shoulder, arms["left"].shoulder, radius["shoulders"]),
        "neck": Capsule(*neck, radius["neck"]),
        "head": Capsule(head, head, radius["head"]),
    }
    for side in SIDES:
        a = arms[side]
        out[f"{side}_upper_arm"] = Capsule(a.shoulder, a.elbow, radius["upper_arm"])
        out[f"{side}_forearm"] = Capsule(a.elbow, a.wrist, radius["forearm"])
        out[f"{side}_hand"] = Capsule(a.wrist, a.wrist, radius["hand"])
    return out


def _leg(
    side: str, hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, fwd: np.ndarray,
    height: float, radius: Mapping[str, float],
) -> dict[str, Capsule]:  # fmt: skip
    """Thigh, shank and the foot forward along ``fwd`` (0.75 of the foot length) of a leg."""
    toe = ankle + 0.75 * FOOT_LENGTH_FRACTION * height * fwd
    return {
        f"{side}_thigh": Capsule(hip, knee, radius["thigh"]),
        f"{side}_shank": Capsule(knee, ankle, radius["shank"]),
        f"{side}_foot": Capsule(ankle, toe, radius["foot"]),
    }


#: The whole-body points a body or skeleton drawing needs
#: (:meth:`ergotasks.posture.trunk.TrunkBody.points_world`).
BODY_POINTS = (
    "pelvis", "spine", "neck", "head_top", "left_hip", "right_hip", "left_knee", "right_knee",
    "left_ankle", "right_ankle",
)  # fmt: skip


def check_body_points(points: object, what: str) -> dict[str, np.ndarray]:
    """``points`` as finite (3,) arrays for every name of :data:`BODY_POINTS`, or
    :class:`InputError` naming ``what`` and the point."""
    if not isinstance(points, Mapping):
        raise InputError(f"{what} body points must be a mapping name -> [x, y, z]")
    out = {}
    for name in BODY_POINTS:
        if name not in points:
            raise InputError(f"{what} body points: missing {name!r} (needs {BODY_POINTS})")
        out[name] = validate_position(points[name], f"{what} body point {name}")
    return out


def whole_body_segments() -> tuple[str, ...]:
    """The capsules of a whole-body drawing: :func:`body_segment_names` with legs, plus the
    pelvis (hip to hip) and the abdomen (pelvis to the lumbar joint)."""
    return (*body_segment_names(legs=True), "pelvis", "abdomen")


def whole_body_capsules(
    arms: Mapping[str, SkeletonArm], points: Mapping[str, np.ndarray], height: float
) -> dict[str, Capsule]:
    """Capsules of a whole-body model at its joint centres [m] (:data:`BODY_POINTS`, world),
    the arms from theirs: abdomen pelvis -> spine, trunk spine -> the shoulders' midpoint,
    neck from ``neck`` along the head axis n = head_top - neck to the chin (0.286 |n|: chin
    and shoulders of Fig. 4.1 over the head length 0.182 H), the head a sphere above it,
    thighs and shanks through the knees, the feet forward along the pelvis' heading (the
    horizontal normal of the hip line). Radii as :func:`body_capsules`."""
    h = _positive(height, "body height")
    missing = [s for s in SIDES if s not in arms]
    if missing:
        raise InputError(f"a body needs both arms; missing {missing}")
    p = check_body_points(points, "whole-body")
    r = {k: v * h for k, v in BODY_RADIUS_FRACTIONS.items()}
    mid = 0.5 * (arms["left"].shoulder + arms["right"].shoulder)
    n = p["head_top"] - p["neck"]
    chin_share = (CHIN_HEIGHT_FRACTION - SHOULDER_HEIGHT_FRACTION) / (1 - SHOULDER_HEIGHT_FRACTION)
    chin = p["neck"] + chin_share * n
    n_unit = n / max(float(np.linalg.norm(n)), MIN_LENGTH)
    across = p["left_hip"] - p["right_hip"]
    across[2] = 0.0
    fwd = np.cross(across, [0.0, 0.0, 1.0])
    fwd = fwd / max(float(np.linalg.norm(fwd)), MIN_LENGTH)
    out = _upper_body(arms, (p["spine"], mid), (p["neck"], chin), n_unit, r)
    for side in SIDES:
        out |= _leg(side, *(p[f"{side}_{j}"] for j in ("hip", "knee", "ankle")), fwd, h, r)
    out["pelvis"] = Capsule(p["right_hip"], p["left_hip"], r["trunk"] * 0.8)
    out["abdomen"] = Capsule(p["pelvis"], p["spine"], r["trunk"])
    return out


#: The lines a skeleton draws through a whole body's points (name -> from, to).
SKELETON_BODY_LINES = {
    "pelvis": ("right_hip", "left_hip"),
    "spine": ("pelvis", "spine"),
    "thorax": ("spine", "neck"),
    "head": ("neck", "head_top"),
    "left_thigh": ("left_hip", "left_knee"),
    "left_shank": ("left_knee", "left_ankle"),
    "right_thigh": ("right_hip", "right_knee"),
    "right_shank": ("right_knee", "right_ankle"),
}


def scene_bounds(points: np.ndarray, margin: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box (lower, upper) [m] around points (n, 3), grown by ``margin`` [m]."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if pts.size == 0 or not np.all(np.isfinite(pts)):
        raise InputError("scene bounds need at least one finite point")
    return pts.min(axis=0) - margin, pts.max(axis=0) + margin


def framing_camera(
    lower: np.ndarray, upper: np.ndarray, direction: np.ndarray, fov_deg: float = 75.0
) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, target) [m] that frame the box [lower, upper] seen along ``direction``.

    The target is the box centre; the camera sits on the ray ``target + d * direction``
    (normalised) at the distance d where the box's bounding sphere of radius rho fills the
    vertical field of view ``fov_deg`` (meshcat's default camera: 75 deg):
    d = rho / sin(fov / 2).
    """
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    u = np.asarray(direction, dtype=float)
    n = float(np.linalg.norm(u))
    if n < 1e-9:
        raise InputError("camera direction must be a non-zero vector")
    target = 0.5 * (lo + hi)
    rho = 0.5 * float(np.linalg.norm(hi - lo))
    d = max(rho, 1e-3) / math.sin(math.radians(fov_deg) / 2.0)
    return target + d * u / n, target
