"""Marker sets: from a recording's labelled points to ergotasks' joint centres.

A reader gives labelled point trajectories in the file's unit and axes
(:class:`~ergotasks.io.points.PointSet`; :data:`POINT_READERS` by file extension). A
:class:`MarkerSet` says how each joint centre (``left_shoulder`` ... ``right_wrist``, and the
whole-body joints of :attr:`~ergotasks.io.recording.Recording.extra`) is made from those
labels, by one rule each:

- a label, or a tuple of labels whose mean is the joint centre (labels that *are* joint centres:
  the project's names, BVH joints, a user's mapping; or two markers straddling a joint, e.g. the
  radial and ulnar styloid markers, whose midpoint is the wrist centre, Wu et al. 2005);
- :class:`Acromion`: a skin marker on the acromion; the shoulder (glenohumeral) centre lies
  ``shoulder_offset_m`` below it along the trunk's vertical (Plug-in Gait's shoulder offset);
- :class:`Epicondyles`: elbow skin markers; with both epicondyles the centre is their midpoint
  (Wu et al. 2005), with the lateral one only it lies ``elbow_offset_m`` from it along the
  flexion axis (Plug-in Gait's elbow offset; :func:`elbow_from_lateral`).

Labels match ignoring case and any namespace prefix (``mixamorig:LeftArm``, ``Sub01:LSHO``).
With no set given, the project's names or the BVH names are recognised (:func:`detect`).
Every recording's segment lengths are checked (:func:`segment_lengths`): joint centres keep a
segment's length, skin markers read as joint centres do not.

:func:`read_marked` is the one reader pipeline (:func:`ergotasks.io.recording.read_recording`
returns its recording): points by extension -> marker set (labels -> joint centres) -> units
(:func:`ergotasks.io.points.resolve_units`; from segment lengths needs the arm joints) ->
skin-marker estimate in metres -> axes (a y-up BVH turned to z up).

Sources:
    Vicon, *Plug-in Gait Reference Guide* (2016-2018), upper body modelling and kinematics
    (marker placement: LSHO/RSHO on the acromio-clavicular joint, LELB/RELB on the lateral
    epicondyle, LWRA/LWRB on the thumb and little-finger ends of a wrist bar, C7, T10, CLAV,
    STRN on the thorax; the shoulder offset below the SHO marker along the thorax, the elbow
    offset ``(elbow width + marker diameter) / 2``; the thorax vertical from the midpoint of
    STRN and T10 to that of CLAV and C7), https://docs.vicon.com (Nexus 2.12, "Upper body
    kinematics").
    G. Wu et al., "ISB recommendation on definitions of joint coordinate systems ... Part II:
    shoulder, elbow, wrist and hand", J. Biomech. 38 (2005) 981-992 (elbow centre the
    midpoint of the epicondyles EL and EM; the wrist between the styloids RS and US).
"""

from __future__ import annotations

import csv
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ergotasks.exceptions import RecordingError, one_line
from ergotasks.io.motive import is_motive_csv, read_motive_csv
from ergotasks.io.points import UNITS, PointSet, resolve_units, scaled
from ergotasks.io.recording import (
    EXTRA_MARKER_NAMES,
    MARKER_NAMES,
    SIDES,
    TIME_COLUMN,
    Recording,
    check_file,
    numeric_table,
    read_csv,
    read_csv_rows,
)

__all__ = [
    "BUILTIN_SETS",
    "DEFAULT_ELBOW_OFFSET",
    "DEFAULT_SHOULDER_OFFSET",
    "POINT_READERS",
    "SEGMENT_SPREAD_TOLERANCE",
    "Acromion",
    "Epicondyles",
    "MarkerReport",
    "MarkerSet",
    "Marked",
    "apply_marker_set",
    "detect",
    "elbow_from_lateral",
    "load_marker_set",
    "read_marked",
    "read_points",
    "segment_lengths",
]

#: Shoulder centre below the acromion marker's centre [m] and its assumed SD: a typical adult
#: value (Plug-in Gait asks for the measured offset plus the marker radius; give yours as
#: ``shoulder_offset_m`` in a mapping YAML).
DEFAULT_SHOULDER_OFFSET = (0.05, 0.01)
#: Elbow centre from the lateral epicondyle marker's centre [m] and its assumed SD: half of a
#: 7 cm elbow width plus the radius of a 14 mm marker, a typical adult (Plug-in Gait asks for
#: the measured elbow width; give yours as ``elbow_offset_m``).
DEFAULT_ELBOW_OFFSET = (0.042, 0.005)
#: Assumed SD [m] of a joint centre taken as the midpoint of two markers around the joint (a
#: wrist bar sits on the back of the wrist, its midpoint a few millimetres off the centre).
MIDPOINT_SD = 0.005
#: A segment whose length varies more than this over the recording (5th to 95th percentile)
#: [m] is reported: joint centres keep segment lengths, skin markers read as centres do not.
SEGMENT_SPREAD_TOLERANCE = 0.02
#: Within this angle of parallel [deg], the directions from the lateral elbow marker to the
#: shoulder and wrist centres do not fix the flexion axis (:func:`elbow_from_lateral` then
#: takes the shoulders' left-right axis).
DEGENERATE_DEG = 5.0

JOINT_NAMES = MARKER_NAMES + EXTRA_MARKER_NAMES


@dataclass(frozen=True)
class Acromion:
    """Shoulder centre = marker - shoulder_offset_m * trunk vertical (Plug-in Gait)."""

    label: str


@dataclass(frozen=True)
class Epicondyles:
    """Elbow centre from the lateral epicondyle marker, and the medial one when recorded."""

    lateral: str
    medial: str | None = None


Rule = tuple[str, ...] | Acromion | Epicondyles


@dataclass(frozen=True)
class MarkerSet:
    """How each joint centre comes from the labels.

    Attributes:
        name: The set's name (or the mapping file), for messages and the summary.
        joints: Joint centre (of :data:`JOINT_NAMES`) -> rule (module docstring).
        optional: Joints used only when all their labels are in the file.
        trunk: (lower labels, upper labels): the trunk vertical of :class:`Acromion` goes from
            the mean of the lower to the mean of the upper ones, when all are recorded;
            otherwise the recording's vertical (``up``).
        shoulder_offset_m, elbow_offset_m: (value, assumed SD) [m], as
            :data:`DEFAULT_SHOULDER_OFFSET`, :data:`DEFAULT_ELBOW_OFFSET`.
        description: One line on the set's convention and source.
        whole_body_together: Use the whole-body joints only when every one is found
            (otherwise the arms alone, with a note naming what is missing).
    """

    name: str
    joints: Mapping[str, Rule]
    optional: frozenset[str] = frozenset()
    trunk: tuple[tuple[str, ...], tuple[str, ...]] | None = None
    shoulder_offset_m: tuple[float, float] = DEFAULT_SHOULDER_OFFSET
    elbow_offset_m: tuple[float, float] = DEFAULT_ELBOW_OFFSET
    description: str = ""
    whole_body_together: bool = False

    def labels(self, joint: str) -> tuple[str, ...]:
        """The labels a joint's rule reads (a medial epicondyle included)."""
        rule = self.joints[joint]
        if isinstance(rule, Acromion):
            return (rule.label,)
        if isinstance(rule, Epicondyles):
            return (rule.lateral,) + ((rule.medial,) if rule.medial else ())
        return rule

    def describe(self, joint: str) -> str:
        """``joint <- rule`` in words, for messages."""
        rule = self.joints[joint]
        if isinstance(rule, Acromion):
            return f"{joint} <- {rule.label} - {self.shoulder_offset_m[0]:g} m along the trunk"
        if isinstance(rule, Epicondyles):
            medial = f" (or midpoint with {rule.medial})" if rule.medial else ""
            return f"{joint} <- {rule.lateral} + {self.elbow_offset_m[0]:g} m medially{medial}"
        return f"{joint} <- {rule[0] if len(rule) == 1 else 'mean(' + ', '.join(rule) + ')'}"


def _side_joints(rules: Callable[[str, str], Rule | None]) -> dict[str, Rule]:
    out = {}
    for name in JOINT_NAMES:
        side, _, joint = name.partition("_") if name.startswith(SIDES) else ("", "", name)
        rule = rules(side, joint)
        if rule is not None:
            out[name] = rule
    return out


def _bvh_rule(side: str, joint: str) -> Rule | None:
    names = {
        "shoulder": "Arm",
        "elbow": "ForeArm",
        "wrist": "Hand",
        "hip": "UpLeg",
        "knee": "Leg",
        "ankle": "Foot",
        "pelvis": "Hips",
        "spine": "Spine",
        "neck": "Neck",
        "head_top": "Head",
    }
    return (f"{side.capitalize()}{names[joint]}",)


def _motive_rule(side: str, joint: str) -> Rule | None:
    s = side[:1].upper()
    bones = {"shoulder": "UArm", "elbow": "FArm", "wrist": "Hand"}
    bones |= {"hip": "Thigh", "knee": "Shin", "ankle": "Foot"}
    trunk = {"pelvis": "Hip", "spine": "Ab", "neck": "Head", "head_top": "HeadTop"}
    return (f"{s}{bones[joint]}",) if side else (trunk[joint],)


def _pig_rule(side: str, joint: str) -> Rule | None:
    s = side[:1].upper()
    if joint == "shoulder":
        return Acromion(f"{s}SHO")
    if joint == "elbow":
        return Epicondyles(f"{s}ELB")
    if joint == "wrist":
        return (f"{s}WRA", f"{s}WRB")
    return None


_EXTRAS = frozenset(EXTRA_MARKER_NAMES)
#: The marker sets ``--markers NAME`` names.
BUILTIN_SETS: dict[str, MarkerSet] = {
    "ergotasks": MarkerSet(
        "ergotasks",
        {name: (name,) for name in JOINT_NAMES},
        _EXTRAS,
        description="joint centres under ergotasks' names (left_shoulder ... right_wrist)",
    ),
    "bvh": MarkerSet(
        "bvh",
        _side_joints(_bvh_rule),
        _EXTRAS,
        description="BVH joints: Left/RightArm, Left/RightForeArm, Left/RightHand (shoulder, "
        "elbow, wrist); Hips, Spine, Neck, Head; Left/RightUpLeg, Left/RightLeg, Left/RightFoot",
    ),
    "motive": MarkerSet(
        "motive",
        _side_joints(_motive_rule),
        _EXTRAS,
        description="OptiTrack Motive skeleton bones (a bone's position is its proximal joint): "
        "LUArm/RUArm, LFArm/RFArm, LHand/RHand (shoulder, elbow, wrist); Hip, Ab, Head "
        "(pelvis, lower spine, base of the head) and the HeadTop marker; LThigh/RThigh, "
        "LShin/RShin, LFoot/RFoot (hip, knee, ankle)",
        whole_body_together=True,
    ),
    "plug-in-gait": MarkerSet(
        "plug-in-gait",
        _side_joints(_pig_rule),
        trunk=(("T10", "STRN"), ("C7", "CLAV")),
        description="Vicon Plug-in Gait skin markers: LSHO/RSHO acromion, LELB/RELB lateral "
        "epicondyle, LWRA+LWRB/RWRA+RWRB wrist bar (Plug-in Gait Reference Guide)",
    ),
}
_ALIASES = {"default": "ergotasks", "pig": "plug-in-gait", "plugin-gait": "plug-in-gait"}


#: Exporter prefixes joined without a namespace separator (Mixamo's FBX-to-BVH names).
UNDERSCORE_PREFIXES = ("mixamorig_",)


def _key(label: str) -> str:
    """A label as matched: no namespace prefix (``a:b``, ``a|b``, ``mixamorig_``), no case."""
    key = re.split(r"[:|]", str(label).strip())[-1].strip().lower()
    for prefix in UNDERSCORE_PREFIXES:
        key = key.removeprefix(prefix)
    return key


class MarkerReport(NamedTuple):
    """What a marker set did to a recording (the ``markers`` field of ``summary.json``).

    Attributes:
        marker_set: The set's name.
        joints: Joint centre -> ``{"method", "labels", "uncertainty_m", ...}``:
            ``uncertainty_m`` is sqrt(assumed offset SD^2 + noise^2), noise the largest
            length SD of the joint's segments over sqrt(2) (two ends).
        segments: Segment -> length statistics over the finite frames [m].
        warnings: One-line warnings (segment lengths varying more than the tolerance).
        notes: What the estimate did (trunk axis used, straight-arm frames).
    """

    marker_set: str
    joints: dict[str, dict[str, Any]]
    segments: dict[str, dict[str, float]]
    warnings: tuple[str, ...]
    notes: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {
            "set": self.marker_set,
            "joints": self.joints,
            "segments": self.segments,
            "warnings": list(self.warnings),
            "notes": list(self.notes),
        }

    def summary_line(self) -> str | None:
        """One line on the estimated joint centres and their uncertainty; None when every
        joint centre is a label of the file."""
        estimated = {j: v for j, v in self.joints.items() if v["method"] != "label"}
        if not estimated:
            return None
        worst = max(estimated.items(), key=lambda kv: kv[1]["uncertainty_m"])
        methods = sorted({v["method"] for v in estimated.values()})
        return (
            f"joint centres estimated from skin markers ({self.marker_set}: "
            f"{', '.join(methods)}): uncertainty up to {1e3 * worst[1]['uncertainty_m']:.0f} mm "
            f"({worst[0]})"
        )


class Marked(NamedTuple):
    """A recording in ergotasks' joint centres and the report of how they were obtained."""

    recording: Recording
    report: MarkerReport


# ------------------------------------------------------------------------------ readers
def read_csv_points(path: Path) -> PointSet:
    """Labelled points of a CSV: a Motive export (:func:`ergotasks.io.motive.read_motive_csv`),
    else metres by the project's convention: today's layout
    (:func:`ergotasks.io.recording.read_csv`, every arm column) as it reads it, else
    ``time_s`` and every ``{label}_{x,y,z}`` column triple (``_X`` ... too; bad cells NaN)."""
    if is_motive_csv(path):
        return read_motive_csv(path)
    if _has_joint_columns(path):
        rec = read_csv(path)  # the fast reader; its arrays are kept (no copy)
        return PointSet(rec.time, {**rec.markers, **rec.extra}, rec.source)
    check_file(path)
    rows = [r for r in read_csv_rows(path) if any(c.strip() for c in r)]
    if len(rows) < 2:
        raise RecordingError(f"{path}: expected a header row and data rows")
    header = [h.strip() for h in rows[0]]
    if TIME_COLUMN not in header:
        raise RecordingError(f"{path}: no {TIME_COLUMN} column (header: {', '.join(header)})")
    data = numeric_table(rows[1:], len(header))
    time = data[:, header.index(TIME_COLUMN)]
    if not np.all(np.isfinite(time)):
        bad = int(np.flatnonzero(~np.isfinite(time))[0])
        raise RecordingError(f"{path}: non-numeric {TIME_COLUMN} on data row {bad + 1}")
    points = {}
    for k, h in enumerate(header):
        if len(h) > 2 and h[-2:] in ("_x", "_X"):
            label = h[:-2]
            cols = [k] + [_index(header, f"{label}_{a}", f"{label}_{a.upper()}") for a in "yz"]
            if None not in cols and label not in points:
                points[label] = data[:, cols]
    return PointSet(time, points, str(path))


def _index(header: list[str], *names: str) -> int | None:
    return next((header.index(n) for n in names if n in header), None)


def _read_c3d(path: Path) -> PointSet:
    from ergotasks.io.c3d import read_c3d_points

    return read_c3d_points(path)


def _read_trc(path: Path) -> PointSet:
    from ergotasks.io.trc import read_trc

    return read_trc(path)


def _read_bvh(path: Path) -> PointSet:
    from ergotasks.io.bvh import read_bvh

    return read_bvh(path)


#: Labelled-point readers by file extension: ``reader(path) -> PointSet`` (the file's unit
#: and axes, its declared unit and conventional vertical).
POINT_READERS: dict[str, Callable[[Path], PointSet]] = {
    ".csv": read_csv_points,
    ".c3d": _read_c3d,
    ".trc": _read_trc,
    ".bvh": _read_bvh,
}


def read_points(path: str | Path, fmt: str | None = None) -> PointSet:
    """The labelled points of a recording file, by ``fmt`` (``csv``, ``c3d``, ``trc``,
    ``bvh``) or else by extension (CSV for an unknown one)."""
    path = Path(path)
    return _reader(path, fmt)(path)


# ------------------------------------------------------------------------------ sets
def load_marker_set(spec: str | Path | Mapping[str, Any] | MarkerSet | None) -> MarkerSet | None:
    """A marker set from a name (:data:`BUILTIN_SETS`), a mapping YAML file, or a mapping.

    A mapping (YAML) is ``{joint: LABEL | [LABELS] | {acromion: L} | {lateral: L, medial:
    L}}``, either at its top level or under ``joints:`` beside the optional keys ``name``,
    ``trunk: {lower: [...], upper: [...]}``, ``shoulder_offset_m``, ``elbow_offset_m``
    ([m]). Every joint listed is required; arm joints not listed keep their own names.

    Raises:
        RecordingError: unknown name, unreadable file, unknown joint or key, bad value.
    """
    if spec is None or isinstance(spec, MarkerSet):
        return spec
    if isinstance(spec, Mapping):
        return _from_mapping(spec, "the marker mapping")
    text = str(spec).strip()
    name = _ALIASES.get(text.lower(), text.lower())
    if name in BUILTIN_SETS:
        return BUILTIN_SETS[name]
    path = Path(text).expanduser()
    if path.suffix.lower() not in (".yaml", ".yml") and not path.is_file():
        raise RecordingError(
            f"unknown marker set {text!r}; valid: {', '.join(BUILTIN_SETS)} or a mapping "
            "YAML file (joint centre -> marker labels)"
        )
    import yaml

    check_file(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeError, yaml.YAMLError) as exc:
        raise RecordingError(f"{path}: cannot read marker mapping ({one_line(exc)})") from None
    if not isinstance(data, Mapping):
        raise RecordingError(
            f"{path}: a marker mapping must be a mapping joint centre -> labels, got "
            f"{type(data).__name__}"
        )
    return _from_mapping(data, str(path))


_MAPPING_KEYS = ("name", "joints", "trunk", "shoulder_offset_m", "elbow_offset_m")


def _from_mapping(data: Mapping[str, Any], where: str) -> MarkerSet:
    nested = "joints" in data
    if nested:
        unknown = [k for k in data if k not in _MAPPING_KEYS]
        if unknown:
            raise RecordingError(
                f"{where}: unknown keys {', '.join(map(str, unknown))}; valid: "
                f"{', '.join(_MAPPING_KEYS)}"
            )
    joints_data = data["joints"] if nested else data
    if not isinstance(joints_data, Mapping) or not joints_data:
        raise RecordingError(f"{where}: joints must be a non-empty mapping joint -> labels")
    joints: dict[str, Rule] = {}
    for joint, value in joints_data.items():
        if joint not in JOINT_NAMES:
            raise RecordingError(
                f"{where}: unknown joint centre {joint!r}; valid: {', '.join(JOINT_NAMES)}"
            )
        joints[joint] = _rule(value, joint, where)
    for joint in MARKER_NAMES:
        joints.setdefault(joint, (joint,))
    optional = frozenset(j for j in EXTRA_MARKER_NAMES if j not in joints)
    for joint in optional:  # whole-body joints not listed: their own names, when recorded
        joints[joint] = (joint,)
    trunk = None
    if nested and data.get("trunk") is not None:
        t = data["trunk"]
        if not isinstance(t, Mapping) or set(t) != {"lower", "upper"}:
            raise RecordingError(f"{where}: trunk must be {{lower: [labels], upper: [labels]}}")
        trunk = (
            _labels(t["lower"], "trunk.lower", where),
            _labels(t["upper"], "trunk.upper", where),
        )
    offsets = {}
    for key, default in (
        ("shoulder_offset_m", DEFAULT_SHOULDER_OFFSET),
        ("elbow_offset_m", DEFAULT_ELBOW_OFFSET),
    ):
        value = data.get(key) if nested else None
        if value is None:
            offsets[key] = default
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value < 0.2:
            raise RecordingError(f"{where}: {key} must be a length in [0, 0.2) m, got {value!r}")
        offsets[key] = (float(value), default[1])
    name = str(data.get("name", where)) if nested else where
    return MarkerSet(name, joints, optional, trunk, description=f"mapping {where}", **offsets)


def _labels(value: object, key: str, where: str) -> tuple[str, ...]:
    labels = value if isinstance(value, list | tuple) else [value]
    if not labels or not all(isinstance(v, str) and v.strip() for v in labels):
        raise RecordingError(
            f"{where}: {key} must be a marker label or a non-empty list of labels, got {value!r}"
        )
    return tuple(v.strip() for v in labels)


def _rule(value: object, joint: str, where: str) -> Rule:
    if not isinstance(value, Mapping):
        return _labels(value, joint, where)
    keys = set(value)
    if keys == {"acromion"} and joint.endswith("_shoulder"):
        return Acromion(_labels(value["acromion"], f"{joint}.acromion", where)[0])
    if keys in ({"lateral"}, {"lateral", "medial"}) and joint.endswith("_elbow"):
        lateral = _labels(value["lateral"], f"{joint}.lateral", where)[0]
        medial = value.get("medial")
        medial = _labels(medial, f"{joint}.medial", where)[0] if medial is not None else None
        return Epicondyles(lateral, medial)
    raise RecordingError(
        f"{where}: {joint}: expected a label, a list of labels, {{acromion: LABEL}} (shoulders) "
        f"or {{lateral: LABEL, medial: LABEL}} (elbows), got {dict(value)!r}"
    )


def _index_labels(points: PointSet) -> dict[str, str]:
    """Matched key -> the file's label; a key two labels share is mapped to None."""
    out: dict[str, Any] = {}
    for label in points.points:
        k = _key(label)
        out[k] = None if k in out and out[k] != label else label
    return out


def _missing(marker_set: MarkerSet, keys: Mapping[str, str | None], joints) -> list[str]:
    """``joint needs LABEL, ...`` for each of ``joints`` whose required labels are absent."""
    out = []
    for j in joints:
        if any(_key(lb) not in keys for lb in _required_labels(marker_set, j)):
            absent = [lb for lb in _required_labels(marker_set, j) if _key(lb) not in keys]
            out.append(f"{j} needs {', '.join(absent)}")
    return out


def _required_labels(marker_set: MarkerSet, joint: str) -> tuple[str, ...]:
    rule = marker_set.joints[joint]
    return (rule.lateral,) if isinstance(rule, Epicondyles) else marker_set.labels(joint)


def _detect(keys: Mapping[str, str | None]) -> MarkerSet | None:
    for name in ("ergotasks", "bvh", "motive"):
        if not _missing(BUILTIN_SETS[name], keys, MARKER_NAMES):
            return BUILTIN_SETS[name]
    return None


def _pig_hint(keys: Mapping[str, str | None]) -> str:
    if _missing(BUILTIN_SETS["plug-in-gait"], keys, MARKER_NAMES):
        return ""
    return "; these look like Plug-in Gait labels: add --markers plug-in-gait"


def detect(points: PointSet) -> MarkerSet:
    """The set whose arm labels are all in ``points``: the project's names, else BVH's, else
    Motive's skeleton bones.

    Raises:
        RecordingError: neither; the message names what each expects (and suggests
            ``plug-in-gait`` when its labels are there).
    """
    keys = _index_labels(points)
    found = _detect(keys)
    if found is None:
        _fail(points, BUILTIN_SETS["ergotasks"], keys, _pig_hint(keys), auto=True)
    return found


def _fail(points, marker_set, keys, hint="", auto=False):
    required = [j for j in marker_set.joints if j not in marker_set.optional]
    missing = _missing(marker_set, keys, required)
    labels = list(points.points)
    shown = ", ".join(labels[:24]) + (f" ... ({len(labels)} labels)" if len(labels) > 24 else "")
    what = (
        "labels match no marker set: expected the joint names left_shoulder ... right_wrist "
        "or the BVH joints LeftArm, LeftForeArm, LeftHand, RightArm, RightForeArm, RightHand "
        "or the Motive bones LUArm, LFArm, LHand, RUArm, RFArm, RHand "
        "(or give --markers NAME|MAP.yaml)"
        if auto
        else f"marker set {marker_set.name}: missing labels ({'; '.join(missing)}); the set "
        f"expects {'; '.join(marker_set.describe(j) for j in MARKER_NAMES)}"
    )
    raise RecordingError(f"{points.source}: {what}{hint}. Labels in the file: {shown or '(none)'}")


# ------------------------------------------------------------------------------ estimate
def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def elbow_from_lateral(
    lateral: np.ndarray,
    shoulder: np.ndarray,
    wrist: np.ndarray,
    offset: float,
    side: str,
    medial_hint: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Elbow centres E from the lateral epicondyle marker M: E = M + d n, n the unit flexion
    axis pointing medially, perpendicular to both segments at E (Plug-in Gait's chord
    condition): (S - E).n = (W - E).n = 0, i.e. n.a = n.b = d with a = S - M, b = W - M.
    So n = alpha a + beta b + s h (a x b)/|a x b| with [a.a a.b; a.b b.b][alpha beta] = [d d],
    h = sqrt(1 - |alpha a + beta b|^2) and s = -1 (left) or +1 (right): for flexion
    (a x b) points to the subject's left.

    A straight arm is the case h = 0 (n in the plane of a and b); noise making |alpha a +
    beta b| > 1 is clipped to h = 0. Where a and b are within :data:`DEGENERATE_DEG` of
    parallel (the marker on the line through S and W) the condition does not fix n: there
    n is ``medial_hint`` made perpendicular to the upper arm.

    Args:
        lateral, shoulder, wrist: (N, 3) [m]. offset: d [m]. side: "left" or "right".
        medial_hint: (N, 3), roughly medial (towards the other shoulder).

    Returns:
        (elbow centres (N, 3) [m], boolean (N,): frames where the hint was used).
    """
    a, b = shoulder - lateral, wrist - lateral
    aa, bb, ab = (a * a).sum(-1), (b * b).sum(-1), (a * b).sum(-1)
    c = np.cross(a, b)
    cn = np.linalg.norm(c, axis=-1)
    det = aa * bb - ab**2
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha = offset * (bb - ab) / det
        beta = offset * (aa - ab) / det
        p = alpha[:, None] * a + beta[:, None] * b
        h2 = 1.0 - (p * p).sum(-1)
        sin_ab = cn / np.sqrt(aa * bb)
        sign = -1.0 if side == "left" else 1.0
        n = p + sign * np.sqrt(np.clip(h2, 0.0, None))[:, None] * c / cn[:, None]
    n = _unit(n)  # |n| = 1 but where h2 < 0 was clipped
    straight = ~(np.nan_to_num(sin_ab) > np.sin(np.radians(DEGENERATE_DEG)))
    finite = np.all(np.isfinite(a), -1) & np.all(np.isfinite(b), -1)
    straight &= finite
    if straight.any():
        ua = _unit(a[straight])
        hint = medial_hint[straight]
        n[straight] = _unit(hint - (hint * ua).sum(-1, keepdims=True) * ua)
    return lateral + offset * n, straight


def _trunk_up(marker_set, get, keys, n, up) -> tuple[np.ndarray, str]:
    if marker_set.trunk is not None:
        lower, upper = marker_set.trunk
        if all(_key(lb) in keys for lb in lower + upper):
            axis = np.mean([get(lb) for lb in upper], 0) - np.mean([get(lb) for lb in lower], 0)
            return _unit(
                axis
            ), f"trunk vertical from mean({', '.join(lower)}) to mean({', '.join(upper)})"
    return np.broadcast_to(
        np.asarray(up, float), (n, 3)
    ), f"trunk vertical taken as up {list(map(float, up))}"


def apply_marker_set(
    points: PointSet,
    marker_set: MarkerSet | None = None,
    up: np.ndarray | None = None,
    tolerance: float = SEGMENT_SPREAD_TOLERANCE,
) -> Marked:
    """The joint-centre recording of ``points`` (in metres: the offsets and the segment
    tolerance are) under ``marker_set`` (None: :func:`detect`). A mean of labels is NaN in a
    frame where any of them is (the mean of the others would sit off the joint).

    Args:
        up: The recording's vertical (default z): the trunk vertical of :class:`Acromion`
            when the set's trunk markers are not recorded.
        tolerance: :data:`SEGMENT_SPREAD_TOLERANCE` [m].

    Raises:
        RecordingError: labels the set needs are missing (named, with what the set expects)
            or ambiguous (two labels matching one name).
    """
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
    marker_set = marker_set or detect(points)
    keys = _index_labels(points)
    ambiguous = sorted(
        {
            lb
            for j in marker_set.joints
            for lb in marker_set.labels(j)
            if _key(lb) in keys and keys[_key(lb)] is None
        }
    )
    if ambiguous:
        raise RecordingError(
            f"{points.source}: labels {', '.join(ambiguous)} each match several labels of the "
            "file (namespace prefixes and case are ignored); rename them or map them explicitly"
        )
    if _missing(marker_set, keys, [j for j in marker_set.joints if j not in marker_set.optional]):
        _fail(points, marker_set, keys)
    n = int(np.asarray(points.time).size)

    def get(label: str) -> np.ndarray:
        return np.asarray(points.points[keys[_key(label)]], dtype=float)

    used = {
        j: r
        for j, r in marker_set.joints.items()
        if j not in marker_set.optional or not _missing(marker_set, keys, [j])
    }
    centres: dict[str, np.ndarray] = {}
    info: dict[str, dict[str, Any]] = {}
    notes: list[str] = []
    absent = [j for j in EXTRA_MARKER_NAMES if j in marker_set.joints and j not in used]
    if marker_set.whole_body_together and absent and any(j in used for j in _EXTRAS):
        used = {j: r for j, r in used.items() if j not in _EXTRAS}
        notes.append(
            "whole-body joints not used, the arms only: missing "
            + "; ".join(marker_set.describe(j) for j in absent)
        )
    trunk_note = None
    for joint, rule in used.items():  # joint-centre labels and shoulders first
        if isinstance(rule, Acromion):
            axis, trunk_note = _trunk_up(marker_set, get, keys, n, up)
            off, sd = marker_set.shoulder_offset_m
            centres[joint] = get(rule.label) - off * axis
            info[joint] = {
                "method": "acromion offset",
                "labels": [rule.label],
                "offset_m": off,
                "offset_sd_m": sd,
            }
        elif not isinstance(rule, Epicondyles):
            midpoint = len(rule) > 1  # one label keeps the reader's array (no copy)
            centres[joint] = np.mean([get(lb) for lb in rule], 0) if midpoint else get(rule[0])
            info[joint] = {
                "method": "midpoint" if midpoint else "label",
                "labels": list(rule),
                "offset_sd_m": MIDPOINT_SD if midpoint else 0.0,
            }
    if trunk_note:
        notes.append(trunk_note)
    for joint, rule in used.items():
        if not isinstance(rule, Epicondyles):
            continue
        side = joint.split("_")[0]
        if rule.medial and _key(rule.medial) in keys:
            centres[joint] = 0.5 * (get(rule.lateral) + get(rule.medial))
            info[joint] = {
                "method": "epicondyle midpoint",
                "labels": [rule.lateral, rule.medial],
                "offset_sd_m": 0.0,
            }
            continue
        other = "right" if side == "left" else "left"
        hint = centres[f"{other}_shoulder"] - centres[f"{side}_shoulder"]
        off, sd = marker_set.elbow_offset_m
        centres[joint], straight = elbow_from_lateral(
            get(rule.lateral),
            centres[f"{side}_shoulder"],
            centres[f"{side}_wrist"],
            off,
            side,
            hint,
        )
        info[joint] = {
            "method": "lateral epicondyle offset",
            "labels": [rule.lateral],
            "offset_m": off,
            "offset_sd_m": sd,
            "axis_from_shoulders_frames": int(straight.sum()),
        }
        if straight.any():
            notes.append(
                f"{joint}: flexion axis from the shoulders on {int(straight.sum())} frames (the "
                f"marker within {DEGENERATE_DEG:g} deg of the shoulder-wrist line)"
            )
    recording = Recording(
        np.asarray(points.time, float),
        {j: centres[j] for j in MARKER_NAMES},
        points.source,
        {j: centres[j] for j in EXTRA_MARKER_NAMES if j in centres},
    )
    return _report(recording, marker_set.name, info, notes, tolerance)


def _report(recording, name, info, notes, tolerance) -> Marked:
    segments = segment_lengths(recording)
    noise = {}
    for seg, (j0, j1) in _segment_joints(recording).items():
        sd = segments[seg]["sd_m"]
        for j in (j0, j1):
            noise[j] = max(noise.get(j, 0.0), sd / np.sqrt(2.0))
    for j, v in info.items():
        v["uncertainty_m"] = float(np.hypot(v["offset_sd_m"], noise.get(j, 0.0)))
    warnings = []
    for seg, s in segments.items():
        if s["spread_m"] > tolerance:
            warnings.append(
                f"{recording.source}: {seg.replace('_', ' ')} length varies "
                f"{s['p5_m']:.3f}-{s['p95_m']:.3f} m (5-95 %) over the recording, more than "
                f"{tolerance:g} m: skin markers read as joint centres? (--markers plug-in-gait "
                "or a mapping YAML estimates the centres)"
            )
    return Marked(recording, MarkerReport(name, info, segments, tuple(warnings), tuple(notes)))


def _segment_joints(recording: Recording) -> dict[str, tuple[str, str]]:
    joints = {**recording.markers, **recording.extra}
    out = {}
    for side in SIDES:
        for seg, a, b in (
            ("upper_arm", "shoulder", "elbow"),
            ("forearm", "elbow", "wrist"),
            ("thigh", "hip", "knee"),
            ("shank", "knee", "ankle"),
        ):
            if f"{side}_{a}" in joints and f"{side}_{b}" in joints:
                out[f"{side}_{seg}"] = (f"{side}_{a}", f"{side}_{b}")
    return out


def segment_lengths(recording: Recording) -> dict[str, dict[str, float]]:
    """Per segment (``left_upper_arm``, ``left_forearm``, and thigh and shank when the legs
    are recorded): mean, SD, 5th and 95th percentile and their difference (``spread_m``) of
    its length over the frames where both ends are finite [m] (NaN without such frames)."""
    joints = {**recording.markers, **recording.extra}
    out = {}
    for seg, (a, b) in _segment_joints(recording).items():
        length = np.linalg.norm(joints[a] - joints[b], axis=1)
        length = length[np.isfinite(length)]
        if length.size == 0:
            stats = dict.fromkeys(("mean_m", "sd_m", "p5_m", "p95_m", "spread_m"), float("nan"))
        else:
            p5, p95 = np.percentile(length, [5, 95])
            stats = {
                "mean_m": float(length.mean()),
                "sd_m": float(length.std()),
                "p5_m": float(p5),
                "p95_m": float(p95),
                "spread_m": float(p95 - p5),
            }
        out[seg] = stats
    return out


# ------------------------------------------------------------------------------ entry
def _has_joint_columns(path: Path) -> bool:
    """A CSV whose header has every arm column of today's layout (the fast reader's case)."""
    from ergotasks.io.recording import MARKER_COLUMNS

    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            header = {h.strip() for h in next(csv.reader([fh.readline()]), [])}
    except (OSError, UnicodeError, csv.Error):
        return True  # the CSV reader gives the error message
    return TIME_COLUMN in header and all(c in header for c in MARKER_COLUMNS)


def _rotated(recording: Recording, rot: np.ndarray) -> Recording:
    return Recording(
        recording.time,
        {k: v @ rot.T for k, v in recording.markers.items()},
        recording.source,
        {k: v @ rot.T for k, v in recording.extra.items()},
    )


def read_marked(
    path: str | Path,
    units: str | None = None,
    markers: str | Path | Mapping[str, Any] | MarkerSet | None = None,
    up: np.ndarray | None = None,
    on_message: Callable[[str], None] | None = None,
    fmt: str | None = None,
) -> Marked:
    """A recording file in ergotasks' joint centres [m], z up, with the marker report.

    The one reader pipeline: the points by ``fmt`` or extension (:func:`read_points`) ->
    the marker set (``markers``, else :func:`detect`) -> the unit (``units``: ``m``, ``cm``,
    ``mm``, ``auto``; None: the file's, else its format's default;
    :func:`ergotasks.io.points.resolve_units`, which detects it from the set's arm segments)
    -> the joint centres from the points in metres (:func:`apply_marker_set`) -> the axes: a
    file whose format fixes a vertical other than z (BVH: y) is turned to z up by the
    smallest rotation (:func:`ergotasks.posegen.rotation_between`) when ``up``, the vertical
    the caller will use, is z or None; with another ``up`` it keeps its own axes.

    Args:
        path: The recording (reader by extension: :data:`POINT_READERS`).
        units: The file's length unit.
        markers: A set name, a mapping YAML, a mapping or a set (:func:`load_marker_set`);
            None: detected (:func:`detect`).
        up: The caller's vertical (also the trunk vertical of :class:`Acromion` without
            trunk markers).
        on_message: Receives one line on each choice made (units guessed, axes turned).
        fmt: ``csv``, ``c3d``, ``trc`` or ``bvh``, overriding the extension.

    Raises:
        RecordingError: the reader's errors; an unknown or undetectable unit; missing labels
            (:func:`apply_marker_set`).
    """
    path = Path(path)
    marker_set = load_marker_set(markers)
    csv_labels = _reader(path, fmt) is read_csv_points and not is_motive_csv(path)
    if marker_set is None and csv_labels:  # which labels, then?
        try:
            points = read_points(path, fmt)
            keys = _index_labels(points)
            if _detect(keys) is None and not _pig_hint(keys):
                raise RecordingError(f"{path}: no marker set")
        except RecordingError:
            read_csv(path)  # raises the CSV reader's message (missing columns, bad header)
            raise
    else:
        points = read_points(path, fmt)
    marker_set = marker_set or detect(points)
    z_up = up is None or np.allclose(np.asarray(up, dtype=float), [0.0, 0.0, 1.0])
    turn = points.up not in (None, "z") and z_up
    if turn:
        from ergotasks.human.torso import up_vector

        file_up = up_vector(points.up)
    else:
        file_up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
    in_file_units: list[Marked] = []  # the estimate in file units, when the unit is detected

    def raw() -> Recording:
        in_file_units.append(apply_marker_set(points, marker_set, file_up))
        return in_file_units[-1].recording

    unit, message = resolve_units(points, raw, units)
    if message and on_message is not None:
        on_message(message)
    if in_file_units and unit == "m":
        marked = in_file_units[0]
    else:
        marked = apply_marker_set(scaled(points, UNITS[unit]), marker_set, file_up)
    if not turn:
        return marked
    from ergotasks.human.torso import up_vector
    from ergotasks.posegen import rotation_between

    rot = rotation_between(up_vector(points.up), up_vector("z")).rotation
    if on_message is not None:
        kind = "Motive" if is_motive_csv(path) else (fmt or path.suffix.lstrip(".")).upper()
        on_message(
            f"{points.source}: {points.up} up (the {kind} convention) turned to z up; "
            f"--up {points.up} keeps the file's axes"
        )
    return Marked(_rotated(marked.recording, rot), marked.report)


def _reader(path: Path, fmt: str | None) -> Callable[[Path], PointSet]:
    return POINT_READERS.get(f".{fmt}" if fmt else path.suffix.lower(), read_csv_points)
