"""Whole-body posture angles from joint centres, and the whole-body REBA score.

Definitions (issue #16), vectorised over any leading axes; positions in the world frame
[m], z up:

* pelvis frame: z = world up; y = the horizontal part of ``left_hip - right_hip``,
  normalised; x = y x z (forward). It is :func:`ergotasks.human.torso.torso_frame_from_shoulders`
  applied to the hips (the same construction as the torso frame).
* trunk axis t = ``neck - pelvis`` and head axis n = ``head_top - neck``, both expressed in
  the pelvis frame.
* trunk flexion = atan2(t_x, t_z) (positive forward); trunk side bending = atan2(t_y, t_z)
  (positive toward the subject's left); trunk twist = the signed angle about z from the
  horizontal hip line (``left_hip - right_hip``) to the horizontal shoulder line
  (``left_shoulder - right_shoulder``), positive counter-clockwise seen from above (the
  shoulders turned to the left).
* neck flexion = atan2(n_x, n_z) - trunk flexion; neck side bending = atan2(n_y, n_z) -
  trunk side bending (each wrapped to (-180, 180] deg).
* knee flexion = the angle between ``knee - hip`` and ``ankle - knee`` (0 = straight); the
  legs score uses the larger of the two knees.

All angles are returned in degrees, the unit of REBA's bands.

REBA group A (Hignett & McAtamney 2000, through :mod:`ergotasks.metrics.reba`, whose tables
are used as they are):

* trunk: upright (score 1) while |flexion| <= :data:`TRUNK_UPRIGHT_TOLERANCE_DEG` (5 deg;
  REBA gives no number, the issue's choice), then the published bands; +1 when |side bending|
  > :data:`SIDE_BENDING_THRESHOLD_DEG` or |twist| > :data:`TWIST_THRESHOLD_DEG` (10 deg each,
  ergotasks choices: REBA says only "twisting or side flexed");
* neck: score 1 for flexion in [-:data:`NECK_EXTENSION_TOLERANCE_DEG`, 20] deg, otherwise 2;
  +1 when |neck side bending| > :data:`NECK_SIDE_BENDING_THRESHOLD_DEG` (10 deg). The neck's
  twist is not measured (the head's own rotation about its axis is not in the data);
* legs: bilateral weight bearing assumed (1: no force data says otherwise), +1 for knee
  flexion in [30, 60] deg, +2 beyond 60 deg.

Band edges follow :mod:`ergotasks.metrics.reba` (an edge belongs to the band below it), so a
trunk flexion of exactly 5 deg scores 1 where the issue wrote "< 5 deg" (a set of measure
zero on recorded data).

The final score is Table C(Table A + load, Table B + coupling) + activity, with the arm of
the larger Table B score (REBA rates one side; ergotasks takes the worse) and the wrist
assumed neutral (score 1: no marker measures the hand), see :class:`REBAOptions`. The arm
scores are those of :func:`ergotasks.metrics.reba.arm_reba` on the IK angles, which are
relative to the gravity-aligned torso frame (as everywhere in ergotasks), not to the
flexed trunk as REBA's worksheet measures them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ergotasks.exceptions import InputError, RecordingError
from ergotasks.human.torso import torso_frame_from_shoulders
from ergotasks.io.recording import Recording
from ergotasks.metrics import reba

SIDES = ("left", "right")
# Joint centres the angles need (``Recording.markers`` and ``Recording.extra`` together).
ANGLE_POINTS = (
    "pelvis",
    "neck",
    "head_top",
    "left_shoulder",
    "right_shoulder",
    *(f"{s}_{j}" for s in SIDES for j in ("hip", "knee", "ankle")),
)

TRUNK_UPRIGHT_TOLERANCE_DEG = 5.0
SIDE_BENDING_THRESHOLD_DEG = 10.0
TWIST_THRESHOLD_DEG = 10.0
NECK_EXTENSION_TOLERANCE_DEG = 5.0
NECK_SIDE_BENDING_THRESHOLD_DEG = 10.0

# frames.csv column names, in order, added by :func:`wholebody_columns`.
ANGLE_COLUMNS = (
    "trunk_flexion_deg",
    "trunk_side_bending_deg",
    "trunk_twist_deg",
    "neck_flexion_deg",
    "neck_side_bending_deg",
    "knee_flexion_deg",
)
SCORE_COLUMNS = ("reba_trunk", "reba_neck", "reba_legs", "reba_table_a", "reba_score")


class BodyAngles(NamedTuple):
    """Whole-body angles [deg], each of the points' leading shape; NaN where undefined."""

    trunk_flexion: np.ndarray
    trunk_side_bending: np.ndarray
    trunk_twist: np.ndarray
    neck_flexion: np.ndarray
    neck_side_bending: np.ndarray
    knee_flexion_left: np.ndarray
    knee_flexion_right: np.ndarray

    @property
    def knee_flexion(self) -> np.ndarray:
        """The larger of the two knee flexions [deg] (what the legs score uses)."""
        return np.fmax(self.knee_flexion_left, self.knee_flexion_right)

    @property
    def valid(self) -> np.ndarray:
        """True where every angle is defined (finite)."""
        stacked = np.stack([np.asarray(a) for a in self])
        return np.all(np.isfinite(stacked), axis=0)


class GroupAScores(NamedTuple):
    """REBA group-A scores (int arrays): trunk 1..5, neck 1..3, legs 1..4, Table A 1..9."""

    trunk: np.ndarray
    neck: np.ndarray
    legs: np.ndarray
    table_a: np.ndarray


@dataclass(frozen=True)
class REBAOptions:
    """The REBA inputs no marker measures, with their defaults.

    Attributes:
        load_kg: Load or force handled [kg] (default 0: under 5 kg, load score 0).
        shock: Shock or rapid build-up of force (+1 to the load score; default False).
        coupling: Coupling name (good, fair, poor, unacceptable) or score 0..3 (default
            "good", 0).
        activity: Activity score 0..3 (default 0: nothing static over 1 min, repeated or
            rapidly changing is assumed).
        wrist: Wrist score 1..3 (default 1, neutral: the wrist is assumed, not measured).
    """

    load_kg: float = 0.0
    shock: bool = False
    coupling: str | int = "good"
    activity: int = 0
    wrist: int = 1

    def __post_init__(self) -> None:
        reba.load_score(self.load_kg, self.shock)  # validates, raises InputError
        reba.coupling_score(self.coupling)
        if not (isinstance(self.activity, (int, np.integer)) and 0 <= self.activity <= 3):
            raise InputError(f"REBA activity score must be an integer 0..3, got {self.activity!r}")
        if not (isinstance(self.wrist, (int, np.integer)) and 1 <= self.wrist <= 3):
            raise InputError(f"REBA wrist score must be an integer 1..3, got {self.wrist!r}")

    @property
    def load_score(self) -> int:
        """REBA load/force score 0..3 of :attr:`load_kg` and :attr:`shock`."""
        return int(reba.load_score(self.load_kg, self.shock))

    @property
    def coupling_score(self) -> int:
        """REBA coupling score 0..3."""
        return int(reba.coupling_score(self.coupling))


# --------------------------------------------------------------------------- angles


def _wrap_deg(angle: np.ndarray) -> np.ndarray:
    """Angles [deg] wrapped to (-180, 180]."""
    return 180.0 - np.mod(180.0 - angle, 360.0)


def _horizontal(v: np.ndarray) -> np.ndarray:
    out = np.array(v, dtype=float, copy=True)
    out[..., 2] = 0.0
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (numpy's cross without its axis handling: about 20 times
    faster on the small arrays of one posture)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def knee_flexion(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray) -> np.ndarray:
    """Knee flexion [deg]: the angle between ``knee - hip`` and ``ankle - knee`` (..., 3) [m].

    ``atan2(|a x b|, a . b)`` (accurate near 0 and 180 deg); NaN for a zero-length segment.
    """
    a = np.asarray(knee, dtype=float) - np.asarray(hip, dtype=float)
    b = np.asarray(ankle, dtype=float) - np.asarray(knee, dtype=float)
    sine = np.linalg.norm(cross(a, b), axis=-1)
    dot = np.einsum("...i,...i->...", a, b)
    short = (np.linalg.norm(a, axis=-1) < 1e-9) | (np.linalg.norm(b, axis=-1) < 1e-9)
    return np.where(short, np.nan, np.degrees(np.arctan2(sine, dot)))


def body_angles(points: Mapping[str, np.ndarray]) -> BodyAngles:
    """Trunk, neck and knee angles [deg] of the module docstring.

    Args:
        points: Joint centres (..., 3) [m], world frame, z up, for every name of
            :data:`ANGLE_POINTS` (:func:`recording_points` builds it from a recording).

    Non-finite points, or hips with no horizontal separation (< 1 mm), give NaN angles.
    """
    missing = [n for n in ANGLE_POINTS if n not in points]
    if missing:
        raise InputError(f"body_angles needs the joint centres {', '.join(missing)}")
    p = {n: np.asarray(points[n], dtype=float) for n in ANGLE_POINTS}
    frame, ok = torso_frame_from_shoulders(p["left_hip"], p["right_hip"])
    rot = frame.rotation  # columns x, y, z of the pelvis frame

    def in_pelvis(v: np.ndarray) -> np.ndarray:
        return np.einsum("...ji,...j->...i", rot, v)

    t = in_pelvis(p["neck"] - p["pelvis"])
    n = in_pelvis(p["head_top"] - p["neck"])
    flex = np.degrees(np.arctan2(t[..., 0], t[..., 2]))
    side = np.degrees(np.arctan2(t[..., 1], t[..., 2]))
    hips = _horizontal(p["left_hip"] - p["right_hip"])
    shoulders = _horizontal(p["left_shoulder"] - p["right_shoulder"])
    twist = np.degrees(
        np.arctan2(cross(hips, shoulders)[..., 2], np.einsum("...i,...i->...", hips, shoulders))
    )
    neck_flex = _wrap_deg(np.degrees(np.arctan2(n[..., 0], n[..., 2])) - flex)
    neck_side = _wrap_deg(np.degrees(np.arctan2(n[..., 1], n[..., 2])) - side)
    shoulder_ok = np.linalg.norm(shoulders, axis=-1) > 1e-3

    def masked(a: np.ndarray, extra_ok: np.ndarray | bool = True) -> np.ndarray:
        return np.where(ok & extra_ok, a, np.nan)

    return BodyAngles(
        trunk_flexion=masked(flex),
        trunk_side_bending=masked(side),
        trunk_twist=masked(twist, shoulder_ok),
        neck_flexion=masked(neck_flex),
        neck_side_bending=masked(neck_side),
        knee_flexion_left=knee_flexion(p["left_hip"], p["left_knee"], p["left_ankle"]),
        knee_flexion_right=knee_flexion(p["right_hip"], p["right_knee"], p["right_ankle"]),
    )


TRUNK_ANGLES = ("flexion", "side_bending", "twist")


def trunk_angle_gradients(points: Mapping[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    """Gradients of the trunk flexion, side bending and twist [rad/m] with respect to the
    points they depend on, each (..., 3): ``grads[angle][point]``.

    With P the horizontal projection, h = P (left_hip - right_hip), y = h / |h|, x = y x z,
    t = neck - pelvis and s = P (left_shoulder - right_shoulder)::

        d flexion / d neck      = (t_z x - (t.x) z) / ((t.x)^2 + t_z^2)   (= -d / d pelvis)
        d flexion / d left_hip  = t_z / ((t.x)^2 + t_z^2) P (I - y y^T) S^T t / |h|
        d side_bending / d neck = (t_z y - (t.y) z) / ((t.y)^2 + t_z^2)   (= -d / d pelvis)
        d side_bending / d left_hip = t_z / ((t.y)^2 + t_z^2) P (I - y y^T) t / |h|
        d twist / d left_shoulder = ((h.s) z x h - (h x s)_z h) / ((h x s)_z^2 + (h.s)^2)
        d twist / d left_hip      = ((h.s) s x z - (h x s)_z s) / ((h x s)_z^2 + (h.s)^2)

    with S the matrix of y -> y x z; the right hip and right shoulder get the opposite
    sign of the left ones. Undefined where :func:`body_angles` is.
    """
    p = {n: np.asarray(points[n], dtype=float) for n in ANGLE_POINTS}
    z = np.array([0.0, 0.0, 1.0])
    h = _horizontal(p["left_hip"] - p["right_hip"])
    nh = np.linalg.norm(h, axis=-1)[..., None]
    y = h / nh
    x = cross(y, z)
    t = p["neck"] - p["pelvis"]
    tz = t[..., 2:3]

    def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.einsum("...i,...i->...", a, b)[..., None]

    def through_y(v: np.ndarray) -> np.ndarray:  # (I - y y^T) P v / |h|: d y / d h applied
        return _horizontal(v - dot(v, y) * y) / nh

    st_t = np.stack([-t[..., 1], t[..., 0], np.zeros_like(t[..., 0])], axis=-1)  # S^T t
    tx, ty = dot(t, x), dot(t, y)
    df = tx**2 + tz**2
    ds = ty**2 + tz**2
    flex_neck = (tz * x - tx * z) / df
    flex_hip = tz / df * through_y(st_t)
    side_neck = (tz * y - ty * z) / ds
    side_hip = tz / ds * through_y(t)
    sh = _horizontal(p["left_shoulder"] - p["right_shoulder"])
    num = cross(h, sh)[..., 2:3]
    den = dot(h, sh)
    dt = num**2 + den**2
    tw_sh = (den * cross(z, h) - num * h) / dt
    tw_hip = (den * cross(sh, z) - num * sh) / dt
    return {
        "flexion": {
            "neck": flex_neck,
            "pelvis": -flex_neck,
            "left_hip": flex_hip,
            "right_hip": -flex_hip,
        },
        "side_bending": {
            "neck": side_neck,
            "pelvis": -side_neck,
            "left_hip": side_hip,
            "right_hip": -side_hip,
        },
        "twist": {
            "left_shoulder": tw_sh,
            "right_shoulder": -tw_sh,
            "left_hip": tw_hip,
            "right_hip": -tw_hip,
        },
    }


def has_wholebody(recording: Recording) -> bool:
    """True when ``recording`` carries every joint :func:`body_angles` needs.

    Raises:
        RecordingError: it carries some whole-body joints but not all of them (named).
    """
    if not recording.extra:
        return False
    have = set(recording.markers) | set(recording.extra)
    missing = [n for n in ANGLE_POINTS if n not in have]
    if missing:
        raise RecordingError(
            f"{recording.source}: whole-body joints incomplete, missing columns "
            f"{', '.join(f'{m}_{{x,y,z}}' for m in missing)}"
        )
    return True


def recording_points(recording: Recording) -> dict[str, np.ndarray]:
    """Arm markers and whole-body joints of ``recording`` in one mapping (N, 3) [m]."""
    return {**recording.markers, **recording.extra}


# --------------------------------------------------------------------------- REBA


def group_a_scores(angles: BodyAngles) -> GroupAScores:
    """REBA trunk, neck, legs and Table A scores of finite ``angles`` (rules above).

    Raises:
        InputError: an angle is NaN (mask frames with :attr:`BodyAngles.valid` first).
    """
    trunk_adj = (np.abs(angles.trunk_side_bending) > SIDE_BENDING_THRESHOLD_DEG) | (
        np.abs(angles.trunk_twist) > TWIST_THRESHOLD_DEG
    )
    trunk = reba.trunk_score(
        angles.trunk_flexion, trunk_adj, upright_tolerance_deg=TRUNK_UPRIGHT_TOLERANCE_DEG
    )
    neck = reba.neck_score(
        angles.neck_flexion,
        np.abs(angles.neck_side_bending) > NECK_SIDE_BENDING_THRESHOLD_DEG,
        extension_tolerance_deg=NECK_EXTENSION_TOLERANCE_DEG,
    )
    legs = reba.legs_score(angles.knee_flexion)
    table = reba.table_a(trunk, neck, legs)
    return GroupAScores(*(np.asarray(s) for s in (trunk, neck, legs, table)))


def wholebody_reba(
    group_a: GroupAScores,
    upper_arm: object,
    lower_arm: object,
    options: REBAOptions | None = None,
) -> reba.REBAResult:
    """Full REBA score: Table C(Table A + load, Table B(upper, lower, wrist) + coupling) +
    activity (Hignett & McAtamney 2000), load/coupling/activity/wrist from ``options``
    (defaults: :class:`REBAOptions`)."""
    opt = REBAOptions() if options is None else options
    return reba.reba_score(
        group_a.trunk,
        group_a.neck,
        group_a.legs,
        upper_arm,
        lower_arm,
        np.full(np.shape(group_a.trunk), opt.wrist),
        load=opt.load_score,
        coupling=opt.coupling_score,
        activity=opt.activity,
    )


def worse_arm(
    q_left: np.ndarray, q_right: np.ndarray, wrist: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """REBA (upper arm, lower arm) scores of the arm with the larger Table B, per frame.

    Args:
        q_left, q_right: arm configurations (..., 4) [rad] (finite).
        wrist: wrist score 1..3 used in Table B.
    """
    arms = [reba.arm_reba(q) for q in (q_left, q_right)]
    tb = [np.asarray(reba.table_b(a.upper_arm, a.lower_arm, wrist)) for a in arms]
    right = tb[1] > tb[0]
    upper = np.where(right, arms[1].upper_arm, arms[0].upper_arm)
    lower = np.where(right, arms[1].lower_arm, arms[0].lower_arm)
    return upper, lower


def wholebody_columns(
    recording: Recording,
    q_left: np.ndarray,
    q_right: np.ndarray,
    options: REBAOptions | None = None,
) -> dict[str, np.ndarray]:
    """Per-frame whole-body columns for ``frames.csv``; ``{}`` for an arms-only recording.

    Columns :data:`ANGLE_COLUMNS` [deg] (NaN where undefined) and :data:`SCORE_COLUMNS`
    (integers stored as floats, NaN where an angle or, for ``reba_score``, an arm is
    undefined).

    Args:
        recording: The recording (its :attr:`~ergotasks.io.recording.Recording.extra`).
        q_left, q_right: IK arm angles (N, 4) [rad], NaN on unsolved frames.
        options: REBA inputs no marker measures (:class:`REBAOptions`).
    """
    if not has_wholebody(recording):
        return {}
    n = recording.n_frames
    angles = body_angles(recording_points(recording))
    cols = dict(
        zip(
            ANGLE_COLUMNS,
            (
                angles.trunk_flexion,
                angles.trunk_side_bending,
                angles.trunk_twist,
                angles.neck_flexion,
                angles.neck_side_bending,
                angles.knee_flexion,
            ),
            strict=True,
        )
    )
    for name in SCORE_COLUMNS:
        cols[name] = np.full(n, np.nan)
    ok = angles.valid
    if ok.any():
        sub = BodyAngles(*(np.asarray(a)[ok] for a in angles))
        group_a = group_a_scores(sub)
        for name, values in zip(SCORE_COLUMNS[:4], group_a, strict=True):
            cols[name][ok] = values
    ql, qr = np.asarray(q_left, dtype=float), np.asarray(q_right, dtype=float)
    both = ok & np.all(np.isfinite(ql), axis=-1) & np.all(np.isfinite(qr), axis=-1)
    if both.any():
        opt = REBAOptions() if options is None else options
        sub = BodyAngles(*(np.asarray(a)[both] for a in angles))
        upper, lower = worse_arm(ql[both], qr[both], opt.wrist)
        cols["reba_score"][both] = wholebody_reba(group_a_scores(sub), upper, lower, opt).score
    return cols
