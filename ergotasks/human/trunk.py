"""The whole-body kinematic model: pelvis, trunk, neck and legs around the arm model.

Frames. The base frame B is the pelvis frame of :mod:`ergotasks.human.wholebody` (origin at
the pelvis joint centre, z up, y along the horizontal hip line, x = y x z forward). Every link
frame is aligned with B at q = 0, as in the arm description (:mod:`robots.human.build`), so a
joint is an origin in its parent link [m] plus a signed unit axis, and the rotation of a link
is the product of its joints' rotations: for joint j with parent link P and child link C,

    R_C = R_P R(a_j, q_j),   p_C = p_P + R_P o_j,

and the position Jacobian of a point x on any link below j has the column
``(R_P a_j) x (x - p_C)`` [m/rad] (zero for joints not above it).

Joints (:data:`JOINT_NAMES` order, the configuration order of :func:`forward_kinematics`):

============================  =========  ==========================================
joint                          axis      meaning (q > 0)
============================  =========  ==========================================
``pelvis_obliquity``           +x        left hip up
``pelvis_tilt``                +y        anterior tilt (spine forward)
``{side}_hip_flexion``         -y        thigh forward, at the hip (left leg, then right)
``{side}_hip_abduction``       +x / -x   thigh away from the midline (left / right)
``{side}_hip_rotation``        -z / +z   internal rotation (left / right)
``{side}_knee_flexion``        +y        shank backward (0 = straight knee)
``trunk_flexion``              +y        forward flexion, at the lumbar joint
``trunk_lateral_bending``      -x        bending to the left
``trunk_axial_rotation``       +z        shoulders turned to the left
``neck_flexion``               +y        head forward, at the neck joint
``neck_lateral_bending``       -x        head to the left
============================  =========  ==========================================

The pelvis pair is not an anatomical joint: it is the orientation of the pelvis segment
relative to the gravity-aligned base, ``R = Rx(obliquity) Ry(tilt)``, exact for a pelvis
whose heading the base already carries. The trunk, neck and hip sequences are the joint
coordinate systems of the ISB recommendation (G. Wu et al., "ISB recommendation on
definitions of joint coordinate system of various joints ...", J. Biomech. 35:543-548, 2002):
flexion about the proximal segment's lateral axis, then the floating (lateral bending /
abduction) axis, then the axial rotation of the distal segment. The neck has no axial
rotation (no marker gives the head's rotation about its own axis).

The arms hang from the ``torso`` link, fixed on the thorax at the shoulders' midpoint, with
the shoulders of :class:`BodyGeometry`; their angles (:mod:`ergotasks.human.arm`) are then
relative to the thorax.

Joint limits (:data:`JOINT_LIMITS`): the normal active ranges of motion of the American
Academy of Orthopaedic Surgeons (AAOS, *Joint Motion: Method of Measuring and Recording*,
1965, as tabulated by C. C. Norkin and D. J. White, *Measurement of Joint Motion*, F. A.
Davis): thoracolumbar flexion 80 deg, extension 25, lateral flexion 35, rotation 45; cervical
flexion 45, extension 45, lateral flexion 45; hip flexion 120, extension 30, abduction 45,
adduction 30, internal and external rotation 45; knee flexion 0-135. The pelvis pair has no
such range: obliquity +-45 deg and tilt -45..90 deg are ergotasks bounds that keep the
Cardan angles away from their singularity (+-90 deg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ergotasks.exceptions import InputError, RecordingError
from ergotasks.human import anthropometry as anthro
from ergotasks.human.model import ArmGeometry, HumanModel
from ergotasks.human.torso import TorsoFrame, torso_frame_from_shoulders
from ergotasks.human.wholebody import TRUNK_ANGLES, body_angles, cross, trunk_angle_gradients
from ergotasks.io.recording import Recording
from ergotasks.metrics.trunk_score import continuous_trunk_score

SIDES = ("left", "right")
BASE_LINK = "base"
TORSO_LINK = "torso"

_X, _Y, _Z = np.eye(3)

#: Heights above the floor and breadths as fractions of body height H, Drillis and Contini
#: (1966) in D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed.,
#: Fig. 4.1: shoulder (acromion) 0.818 H, chin 0.870 H, hip (greater trochanter) 0.530 H,
#: knee 0.285 H, ankle 0.039 H, hip breadth 0.191 H, foot length 0.152 H (the shoulder
#: breadth, 0.259 H, is :data:`ergotasks.human.anthropometry.SHOULDER_WIDTH_FRACTION`).
SHOULDER_HEIGHT_FRACTION = 0.818
CHIN_HEIGHT_FRACTION = 0.870
FOOT_LENGTH_FRACTION = 0.152
HIP_HEIGHT_FRACTION = 0.530
KNEE_HEIGHT_FRACTION = 0.285
ANKLE_HEIGHT_FRACTION = 0.039
HIP_BREADTH_FRACTION = 0.191


def _deg(lo: float, hi: float) -> tuple[float, float]:
    return (math.radians(lo), math.radians(hi))


class Joint(NamedTuple):
    """One joint of the body tree: a revolute joint (``axis`` set) or a fixed one."""

    name: str
    parent: str
    child: str
    origin: np.ndarray  # in the parent link frame [m]
    axis: np.ndarray | None  # unit axis in the child (= parent at q_j = 0) frame
    limits: tuple[float, float] | None  # [rad]


# name -> (axis, limits [rad]); sides filled in below.
_REVOLUTE: dict[str, tuple[np.ndarray, tuple[float, float]]] = {
    "pelvis_obliquity": (_X, _deg(-45.0, 45.0)),
    "pelvis_tilt": (_Y, _deg(-45.0, 90.0)),
}
for _s, _sign in (("left", 1.0), ("right", -1.0)):
    _REVOLUTE[f"{_s}_hip_flexion"] = (-_Y, _deg(-30.0, 120.0))
    _REVOLUTE[f"{_s}_hip_abduction"] = (_sign * _X, _deg(-30.0, 45.0))
    _REVOLUTE[f"{_s}_hip_rotation"] = (-_sign * _Z, _deg(-45.0, 45.0))
    _REVOLUTE[f"{_s}_knee_flexion"] = (_Y, _deg(0.0, 135.0))
_REVOLUTE |= {
    "trunk_flexion": (_Y, _deg(-25.0, 80.0)),
    "trunk_lateral_bending": (-_X, _deg(-35.0, 35.0)),
    "trunk_axial_rotation": (_Z, _deg(-45.0, 45.0)),
    "neck_flexion": (_Y, _deg(-45.0, 45.0)),
    "neck_lateral_bending": (-_X, _deg(-45.0, 45.0)),
}

JOINT_NAMES: tuple[str, ...] = tuple(_REVOLUTE)
JOINT_LIMITS = np.array([_REVOLUTE[n][1] for n in JOINT_NAMES])
JOINT_LIMITS.setflags(write=False)
NQ = len(JOINT_NAMES)
TRUNK_JOINTS = ("trunk_flexion", "trunk_lateral_bending", "trunk_axial_rotation")

# Points of the body (the recording's joint-centre names) -> the link they are fixed on.
POINT_LINKS = {
    "pelvis": "pelvis",
    "spine": "thorax",
    "neck": "head",
    "head_top": "head",
    "left_shoulder": TORSO_LINK,
    "right_shoulder": TORSO_LINK,
    **{f"{s}_hip": f"{s}_thigh" for s in SIDES},
    **{f"{s}_knee": f"{s}_shank" for s in SIDES},
    **{f"{s}_ankle": f"{s}_shank" for s in SIDES},
}
POINT_NAMES = tuple(POINT_LINKS)


class Segment(NamedTuple):
    """A massive link of the body tree: a uniform solid cylinder from the link origin to
    ``end`` (link frame [m]), of ``radius`` [m] and ``mass`` [kg] (Dempster's fraction)."""

    link: str
    mass: float
    radius: float
    end: np.ndarray


def _vec3(where: str, value: object) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{where} must be a finite 3-vector [m], got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{where} must be a finite 3-vector [m], got {value!r}")
    return arr


@dataclass(frozen=True)
class BodyGeometry:
    """Segment geometry of the whole-body model [m], each point in its segment's frame.

    Attributes:
        lumbar: Lumbar (trunk) joint centre in the pelvis segment frame (the recording's
            ``spine`` joint).
        left_hip, right_hip: Hip centres in the pelvis segment frame.
        left_shoulder, right_shoulder, neck: Relative to the lumbar joint, in the thorax frame.
        head_length: Neck joint to ``head_top`` along the head's axis.
        thigh, shank: Hip-knee and knee-ankle lengths (both legs).
        body_mass: Body mass [kg] (segment masses of the generated descriptions).
    """

    lumbar: np.ndarray
    left_hip: np.ndarray
    right_hip: np.ndarray
    left_shoulder: np.ndarray
    right_shoulder: np.ndarray
    neck: np.ndarray
    head_length: float
    thigh: float
    shank: float
    body_mass: float = 70.0
    source: str = field(default="explicit", compare=False)

    def __post_init__(self) -> None:
        for name in ("lumbar", "left_hip", "right_hip", "left_shoulder", "right_shoulder", "neck"):
            object.__setattr__(self, name, _vec3(f"body geometry {name}", getattr(self, name)))
        for name, upper in (("head_length", 1.0), ("thigh", 1.5), ("shank", 1.5)):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and 0.01 < value < upper):
                raise InputError(
                    f"body geometry {name} must be in (0.01, {upper}) m, got {value!r}"
                )
            object.__setattr__(self, name, value)
        if not (math.isfinite(self.body_mass) and 1.0 < self.body_mass < 500.0):
            raise InputError(f"body mass must be in (1, 500) kg, got {self.body_mass!r}")

    @property
    def shoulder_midpoint(self) -> np.ndarray:
        """Origin of the ``torso`` link relative to the lumbar joint, thorax frame [m]."""
        return 0.5 * (self.left_shoulder + self.right_shoulder)

    def shoulder_in_torso(self, side: str) -> np.ndarray:
        """Shoulder centre in the ``torso`` link frame [m] (an arm's ``ArmGeometry.shoulder``)."""
        if side not in SIDES:
            raise InputError(f"side must be 'left' or 'right', got {side!r}")
        return getattr(self, f"{side}_shoulder") - self.shoulder_midpoint

    def human_model(self, upper_arm: float, forearm: float) -> HumanModel:
        """The arm model hanging from this body's ``torso`` link: shoulders
        :meth:`shoulder_in_torso`, segment lengths [m], the body mass."""
        return HumanModel(
            ArmGeometry("left", self.shoulder_in_torso("left"), upper_arm, forearm),
            ArmGeometry("right", self.shoulder_in_torso("right"), upper_arm, forearm),
            self.body_mass,
            source=f"body {self.source}",
        )

    @classmethod
    def from_height(cls, height: float, body_mass: float = 70.0) -> BodyGeometry:
        """A body of height H [m] from the fractions above (:data:`SHOULDER_HEIGHT_FRACTION`
        ...): thigh (0.530 - 0.285) H, shank (0.285 - 0.039) H, so the straight legs put the
        ankles 0.039 H above the floor; shoulders 0.259 H apart at 0.818 H; head_top at H,
        the neck joint at shoulder height (head length 0.182 H). Two ergotasks choices, both
        inside the ranges of the shared full-body recording's fit: the hip centres a quarter
        of the hip breadth either side of the pelvis centre (0.048 H), the lumbar joint
        midway between hip and shoulder heights (0.144 H above the hips)."""
        h = float(height)
        if not (math.isfinite(h) and 0.5 <= h <= 2.5):
            raise InputError(f"body height must be in [0.5, 2.5] m, got {height!r}")
        trunk = 0.5 * (SHOULDER_HEIGHT_FRACTION - HIP_HEIGHT_FRACTION) * h
        hip = 0.25 * HIP_BREADTH_FRACTION * h
        half = 0.5 * anthro.SHOULDER_WIDTH_FRACTION * h
        return cls(
            lumbar=np.array([0.0, 0.0, trunk]),
            left_hip=np.array([0.0, hip, 0.0]),
            right_hip=np.array([0.0, -hip, 0.0]),
            left_shoulder=np.array([0.0, half, trunk]),
            right_shoulder=np.array([0.0, -half, trunk]),
            neck=np.array([0.0, 0.0, trunk]),
            head_length=(1.0 - SHOULDER_HEIGHT_FRACTION) * h,
            thigh=(HIP_HEIGHT_FRACTION - KNEE_HEIGHT_FRACTION) * h,
            shank=(KNEE_HEIGHT_FRACTION - ANKLE_HEIGHT_FRACTION) * h,
            body_mass=float(body_mass),
            source=f"height {h:.3f} m",
        )

    def joints(self) -> tuple[Joint, ...]:
        """The body tree, parents before children (revolute joints in :data:`JOINT_NAMES`
        order); built once per geometry."""
        cached = self.__dict__.get("_joints")
        if cached is None:
            cached = self._build_joints()
            object.__setattr__(self, "_joints", cached)
        return cached

    def _build_joints(self) -> tuple[Joint, ...]:
        zero = np.zeros(3)

        def rev(name: str, parent: str, child: str, origin: np.ndarray = zero) -> Joint:
            axis, limits = _REVOLUTE[name]
            return Joint(name, parent, child, np.asarray(origin, dtype=float), axis, limits)

        def fixed(name: str, parent: str, child: str, origin: np.ndarray) -> Joint:
            return Joint(name, parent, child, np.asarray(origin, dtype=float), None, None)

        out = [
            rev("pelvis_obliquity", BASE_LINK, "pelvis_link1"),
            rev("pelvis_tilt", "pelvis_link1", "pelvis"),
        ]
        for s in SIDES:
            out += [
                rev(f"{s}_hip_flexion", "pelvis", f"{s}_hip_link1", getattr(self, f"{s}_hip")),
                rev(f"{s}_hip_abduction", f"{s}_hip_link1", f"{s}_hip_link2"),
                rev(f"{s}_hip_rotation", f"{s}_hip_link2", f"{s}_thigh"),
                rev(f"{s}_knee_flexion", f"{s}_thigh", f"{s}_shank", [0.0, 0.0, -self.thigh]),
            ]
        out += [
            rev("trunk_flexion", "pelvis", "trunk_link1", self.lumbar),
            rev("trunk_lateral_bending", "trunk_link1", "trunk_link2"),
            rev("trunk_axial_rotation", "trunk_link2", "thorax"),
            rev("neck_flexion", "thorax", "neck_link1", self.neck),
            rev("neck_lateral_bending", "neck_link1", "head"),
            fixed("torso_fixed", "thorax", TORSO_LINK, self.shoulder_midpoint),
        ]
        return tuple(out)

    def segments(self) -> tuple[Segment, ...]:
        """The massive links (the generated descriptions' inertials and capsules). Radii are
        nominal (pelvis 0.12, thorax 0.14, head 0.09, thigh 0.06, shank 0.045 m)."""
        m = self.body_mass
        out = [
            Segment("pelvis", anthro.PELVIS_MASS_FRACTION * m, 0.12, self.lumbar),
            Segment("thorax", anthro.THORAX_ABDOMEN_MASS_FRACTION * m, 0.14, self.neck),
            Segment(
                "head", anthro.HEAD_NECK_MASS_FRACTION * m, 0.09, self.point_offset("head_top")
            ),
        ]
        for s in SIDES:
            out += [
                Segment(
                    f"{s}_thigh",
                    anthro.THIGH_MASS_FRACTION * m,
                    0.06,
                    np.array([0, 0, -self.thigh]),
                ),
                Segment(
                    f"{s}_shank",
                    anthro.LEG_FOOT_MASS_FRACTION * m,
                    0.045,
                    np.array([0, 0, -self.shank]),
                ),
            ]
        return tuple(out)

    def point_offset(self, point: str) -> np.ndarray:
        """Position of ``point`` (:data:`POINT_NAMES`) in its link (:data:`POINT_LINKS`) [m]."""
        if point in ("left_shoulder", "right_shoulder"):
            return self.shoulder_in_torso(point.split("_")[0])
        if point == "head_top":
            return np.array([0.0, 0.0, self.head_length])
        if point.endswith("_ankle"):
            return np.array([0.0, 0.0, -self.shank])
        if point not in POINT_LINKS:
            raise InputError(f"unknown body point {point!r}, expected one of {POINT_NAMES}")
        return np.zeros(3)


# --------------------------------------------------------------------------- kinematics


def _axis_rotation(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotations about the unit ``axis`` by q (...) [rad]: I + sin q K + (1 - cos q) K^2."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    if np.ndim(q) == 0:  # one posture: scalar trigonometry, no broadcasting
        s, c = math.sin(float(q)), math.cos(float(q))
        return _EYE3 + s * k + (1.0 - c) * (k @ k)
    s, c = np.sin(q)[..., None, None], np.cos(q)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


class LinkPoses(NamedTuple):
    """Link rotations (..., 3, 3) and origins (..., 3) [m] in the base frame, by link name."""

    rotation: dict[str, np.ndarray]
    origin: dict[str, np.ndarray]


def _check_q(q: object) -> np.ndarray:
    arr = np.asarray(q, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != NQ:
        raise InputError(
            f"body q must have shape (..., {NQ}) ordered as JOINT_NAMES, got {arr.shape}"
        )
    return arr


def link_poses(geometry: BodyGeometry, q: object) -> LinkPoses:
    """Poses of every link of the body tree for q (..., :data:`NQ`) [rad] (module docstring)."""
    qq = _check_q(q)
    lead = qq.shape[:-1]
    rot = {BASE_LINK: np.broadcast_to(np.eye(3), lead + (3, 3))}
    org = {BASE_LINK: np.zeros(lead + (3,))}
    index = {n: i for i, n in enumerate(JOINT_NAMES)}
    for j in geometry.joints():
        r_p, p_p = rot[j.parent], org[j.parent]
        org[j.child] = p_p + r_p @ j.origin
        rot[j.child] = (
            r_p if j.axis is None else r_p @ _axis_rotation(j.axis, qq[..., index[j.name]])
        )
    return LinkPoses(rot, org)


def forward_kinematics(geometry: BodyGeometry, q: object) -> dict[str, np.ndarray]:
    """Every point of :data:`POINT_NAMES` in the base (pelvis) frame, (..., 3) [m]."""
    return _points(geometry, link_poses(geometry, q))


def point_jacobians(
    geometry: BodyGeometry, q: object, columns: tuple[str, ...] = JOINT_NAMES
) -> dict[str, np.ndarray]:
    """Position Jacobians d point / d q (..., 3, :data:`NQ`) [m/rad] of every point, base frame.

    Column j is ``(R_P a_j) x (x - p_C)`` when joint j is above the point's link, else 0.
    ``columns``: only these joints' columns, in that order (..., 3, len(columns)).
    """
    qq = _check_q(q)
    poses = link_poses(geometry, qq)
    return _jacobians(geometry, poses, _points(geometry, poses), columns, qq.shape[:-1])


def _points(geometry: BodyGeometry, poses: LinkPoses) -> dict[str, np.ndarray]:
    return {
        p: poses.origin[link] + poses.rotation[link] @ geometry.point_offset(p)
        for p, link in POINT_LINKS.items()
    }


def _jacobians(
    geometry: BodyGeometry,
    poses: LinkPoses,
    points: dict[str, np.ndarray],
    columns: tuple[str, ...],
    lead: tuple[int, ...],
    names: tuple[str, ...] = POINT_NAMES,
) -> dict[str, np.ndarray]:
    joints = {j.child: j for j in geometry.joints()}
    index = {n: i for i, n in enumerate(columns)}
    out = {}
    for p in names:
        link = POINT_LINKS[p]
        jac = np.zeros(lead + (3, len(columns)))
        node = link
        while node != BASE_LINK:
            j = joints[node]
            if j.axis is not None and j.name in index:
                w = poses.rotation[j.parent] @ j.axis
                jac[..., :, index[j.name]] = cross(w, points[p] - poses.origin[j.child])
            node = j.parent
        out[p] = jac
    return out


class BodyScore(NamedTuple):
    """A score of the body configuration (...,) and its gradient d s / d q (..., NQ) [1/rad];
    for the trunk score also the trunk angles' Jacobian d angle / d q (..., 3, NQ) [1/rad] and
    the score's Hessian in the angles (..., 3, 3) [1/rad^2]."""

    value: np.ndarray
    gradient: np.ndarray
    angle_jacobian: np.ndarray | None = None
    angle_hessian: np.ndarray | None = None
    angles: np.ndarray | None = None  # (flexion, side bending, twist) (..., 3) [rad]
    angle_gradient: np.ndarray | None = None  # ds / d angle (..., 3) [1/rad]


def trunk_score(
    geometry: BodyGeometry,
    q: object,
    columns: tuple[str, ...] = JOINT_NAMES,
    margin_deg: float = 0.0,
    poses: LinkPoses | None = None,
) -> BodyScore:
    """Continuous REBA trunk score (:func:`ergotasks.metrics.trunk_score.continuous_trunk_score`)
    of the body configuration q (..., :data:`NQ`) [rad], and its gradient (with respect to
    the joints ``columns``, by default all of them: (..., :data:`NQ`)); ``margin_deg`` is the
    score's band margin.

    The trunk angles are those of :func:`ergotasks.human.wholebody.body_angles` on the points
    of :func:`forward_kinematics` (the base frame is z up); the gradient is the chain rule
    ``sum_angle ds/d angle sum_point (d angle / d point) J_point`` with
    :func:`ergotasks.human.wholebody.trunk_angle_gradients` and :func:`point_jacobians`.
    ``poses``: :func:`link_poses` at q, when the caller has them.
    """
    qq = _check_q(q)
    poses = link_poses(geometry, qq) if poses is None else poses
    points = _points(geometry, poses)
    grads = trunk_angle_gradients(points)
    needed = tuple({p for g in grads.values() for p in g})  # the points the angles use
    jac = _jacobians(geometry, poses, points, columns, qq.shape[:-1], needed)
    angles = body_angles(points)
    rad = np.stack(
        [
            np.radians(a)
            for a in (angles.trunk_flexion, angles.trunk_side_bending, angles.trunk_twist)
        ],
        axis=-1,
    )
    score = continuous_trunk_score(rad[..., 0], rad[..., 1], rad[..., 2], margin_deg=margin_deg)
    d_angles = np.stack(
        [
            sum(np.einsum("...i,...ij->...j", g, jac[p]) for p, g in grads[angle].items())
            for angle in TRUNK_ANGLES
        ],
        axis=-2,
    )  # (..., 3, len(columns))
    gradient = np.einsum("...k,...kj->...j", score.gradient, d_angles)
    return BodyScore(score.value, gradient, d_angles, score.hessian, rad, score.gradient)


# --------------------------------------------------------------------------- fit to a recording


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _frame_zy(z_dir: np.ndarray, y_dir: np.ndarray) -> np.ndarray:
    """Rotation (..., 3, 3) with z along ``z_dir`` and y the part of ``y_dir`` normal to z."""
    z = _unit(z_dir)
    y = _unit(y_dir - np.einsum("...i,...i->...", y_dir, z)[..., None] * z)
    return np.stack([np.cross(y, z), y, z], axis=-1)


def _yxz(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, c) [rad] with ``r = Ry(a) Rx(b) Rz(c)``: z column (cos b sin a, -sin b,
    cos b cos a), row y (cos b sin c, cos b cos c, -sin b)."""
    a = np.arctan2(r[..., 0, 2], r[..., 2, 2])
    b = -np.arcsin(np.clip(r[..., 1, 2], -1.0, 1.0))
    c = np.arctan2(r[..., 1, 0], r[..., 1, 1])
    return a, b, c


class BodyFit(NamedTuple):
    """The whole-body model fitted to a recording.

    Attributes:
        geometry: Segment geometry (means over the frames).
        base: Pelvis frame per frame (origin: pelvis joint centre, world frame).
        q: Joint angles (N, :data:`NQ`) [rad], :data:`JOINT_NAMES` order.
        residual: Largest distance between a fitted and a recorded point, per frame [m].
    """

    geometry: BodyGeometry
    base: TorsoFrame
    q: np.ndarray
    residual: np.ndarray

    def points_world(self, q: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Every point of :data:`POINT_NAMES` (N, 3) in the world frame [m], at the fitted
        angles or at ``q`` (N, :data:`NQ`) [rad] (e.g. an optimised trunk)."""
        pts = forward_kinematics(self.geometry, self.q if q is None else q)
        return {k: self.base.to_world(v) for k, v in pts.items()}

    def torso_world(self, q: np.ndarray | None = None) -> TorsoFrame:
        """World pose of the ``torso`` link (origin between the shoulders, axes of the
        thorax), at the fitted angles or at ``q``: where the arm model
        (:meth:`BodyGeometry.human_model`) hangs, so ``torso_world(q).to_world(p)`` maps its
        torso-frame points (wrists, elbows) to the world."""
        poses = link_poses(self.geometry, self.q if q is None else q)
        rot = np.einsum("...ij,...jk->...ik", self.base.rotation, poses.rotation[TORSO_LINK])
        return TorsoFrame(self.base.to_world(poses.origin[TORSO_LINK]), rot)


def fit_recording(recording: Recording, body_mass: float = 70.0) -> BodyFit:
    """Geometry and joint angles of the whole-body model from a full-body recording.

    Segment frames from the joint centres (z up along each segment, y from the left-right
    pair): pelvis segment (hips, ``spine - pelvis``), thorax (``neck - spine``, shoulders),
    thigh (``hip - knee``; x forward, normal to the shank's bend). Their rotations relative to
    the parent give the Cardan angles of the module docstring; the head's axis gives the two
    neck angles; the geometry is the mean over frames of each point in its segment's frame.

    Raises:
        RecordingError: the recording lacks a joint or a frame has a non-finite one.
    """
    pts = {**recording.markers, **recording.extra}
    missing = [p for p in POINT_NAMES if p not in pts]
    if missing:
        raise RecordingError(f"{recording.source}: the body fit needs joints {', '.join(missing)}")
    p = {k: np.asarray(pts[k], dtype=float) for k in POINT_NAMES}
    bad = ~np.all(np.isfinite(np.stack(list(p.values()))), axis=(0, 2))
    if bad.any():
        raise RecordingError(
            f"{recording.source}: frame {int(np.flatnonzero(bad)[0])} has a non-finite joint centre"
        )
    base, ok = torso_frame_from_shoulders(p["left_hip"], p["right_hip"])
    if not ok.all():
        raise RecordingError(
            f"{recording.source}: frame {int(np.flatnonzero(~ok)[0])} has no horizontal hip line"
        )
    base = TorsoFrame(p["pelvis"], base.rotation)
    loc = {k: base.to_torso(v) for k, v in p.items()}  # base-frame coordinates
    # pelvis segment: y exactly along the hip line (so that Rx(obliquity) Ry(tilt) is exact)
    y_pel = _unit(loc["left_hip"] - loc["right_hip"])
    up = loc["spine"] - loc["pelvis"]
    z_pel = _unit(up - np.einsum("...i,...i->...", up, y_pel)[..., None] * y_pel)
    r_pel = np.stack([np.cross(y_pel, z_pel), y_pel, z_pel], axis=-1)
    r_th = _frame_zy(loc["neck"] - loc["spine"], loc["left_shoulder"] - loc["right_shoulder"])

    def local(r: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.einsum("...ji,...j->...i", r, v)

    q = np.zeros((recording.n_frames, NQ))
    col = {n: i for i, n in enumerate(JOINT_NAMES)}
    q[:, col["pelvis_tilt"]] = np.arctan2(r_pel[:, 0, 2], r_pel[:, 0, 0])
    q[:, col["pelvis_obliquity"]] = np.arctan2(r_pel[:, 2, 1], r_pel[:, 1, 1])
    a, b, c = _yxz(np.einsum("...ji,...jk->...ik", r_pel, r_th))
    q[:, col["trunk_flexion"]], q[:, col["trunk_lateral_bending"]] = a, -b
    q[:, col["trunk_axial_rotation"]] = c
    n = _unit(local(r_th, loc["head_top"] - loc["neck"]))
    q[:, col["neck_flexion"]] = np.arctan2(n[:, 0], n[:, 2])
    q[:, col["neck_lateral_bending"]] = np.arcsin(np.clip(n[:, 1], -1.0, 1.0))
    lengths = {"thigh": [], "shank": []}
    hips = {}
    for s, sign in (("left", 1.0), ("right", -1.0)):
        up = loc[f"{s}_hip"] - loc[f"{s}_knee"]  # the thigh, knee to hip
        shank = loc[f"{s}_ankle"] - loc[f"{s}_knee"]
        bend = shank - np.einsum("...i,...i->...", shank, _unit(up))[..., None] * _unit(up)
        straight = np.linalg.norm(bend, axis=-1) < 1e-9
        fallback = np.broadcast_to(r_pel[..., :, 0], bend.shape)  # the pelvis' forward axis
        forward = np.where(straight[:, None], fallback, -bend)
        z = _unit(up)
        x = _unit(forward - np.einsum("...i,...i->...", forward, z)[..., None] * z)
        r_thigh = np.stack([x, np.cross(z, x), z], axis=-1)
        a, b, c = _yxz(np.einsum("...ji,...jk->...ik", r_pel, r_thigh))
        # left: Ry(-flex) Rx(abd) Rz(-rot); right: Ry(-flex) Rx(-abd) Rz(rot)
        q[:, col[f"{s}_hip_flexion"]] = -a
        q[:, col[f"{s}_hip_abduction"]] = sign * b
        q[:, col[f"{s}_hip_rotation"]] = -sign * c
        cross = np.linalg.norm(np.cross(-up, shank), axis=-1)
        q[:, col[f"{s}_knee_flexion"]] = np.arctan2(cross, np.einsum("...i,...i->...", -up, shank))
        lengths["thigh"].append(np.linalg.norm(up, axis=-1))
        lengths["shank"].append(np.linalg.norm(shank, axis=-1))
        hips[s] = local(r_pel, loc[f"{s}_hip"] - loc["pelvis"]).mean(axis=0)

    geometry = BodyGeometry(
        lumbar=local(r_pel, loc["spine"] - loc["pelvis"]).mean(axis=0),
        left_hip=hips["left"],
        right_hip=hips["right"],
        left_shoulder=local(r_th, loc["left_shoulder"] - loc["spine"]).mean(axis=0),
        right_shoulder=local(r_th, loc["right_shoulder"] - loc["spine"]).mean(axis=0),
        neck=local(r_th, loc["neck"] - loc["spine"]).mean(axis=0),
        head_length=float(np.linalg.norm(loc["head_top"] - loc["neck"], axis=-1).mean()),
        thigh=float(np.mean(lengths["thigh"])),
        shank=float(np.mean(lengths["shank"])),
        body_mass=body_mass,
        source=recording.source,
    )
    fitted = forward_kinematics(geometry, q)
    residual = np.max(
        np.stack([np.linalg.norm(fitted[k] - loc[k], axis=-1) for k in POINT_NAMES]), axis=0
    )
    return BodyFit(geometry, base, q, residual)
