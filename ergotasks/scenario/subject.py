"""Resolve a scenario's subject into a human model, an initial posture and a torso frame.

Every subject kind ends as the same :class:`ResolvedSubject`, in the scene frame W of
``scenarios/README.md`` (origin on the floor below the shoulder midpoint, x forward, y left,
z up); the torso frame is W lifted to the shoulders::

    torso = TorsoFrame(origin=[0, 0, shoulder_height], rotation=I)

* ``height``: :meth:`HumanModel.from_height`, posture :data:`.schema.DEFAULT_POSTURE_DEG`.
* ``joint_angles``: :meth:`HumanModel.from_height`, the given angles.
* ``markers``: segment lengths and shoulders measured from the six markers
  (:func:`ergotasks.human.ik.model_from_markers`), angles by IK (paper eq. 5,
  :func:`ergotasks.human.ik.solve_ik`).
* ``recording``: the same on one frame of a CSV or C3D recording, with the segment lengths
  measured over the whole recording (medians).

With ``optimization.trunk`` the subject also has a whole body (:attr:`ResolvedSubject.body`,
a :class:`~ergotasks.posture.trunk.TrunkBody` in the scene frame):

* ``height`` with ``body_deg``: :meth:`ergotasks.human.trunk.BodyGeometry.from_height` in
  that posture. The torso frame is level at the shoulders' midpoint, its y axis along the
  horizontal part of the shoulder line (as IK builds it from markers,
  :func:`ergotasks.human.torso.torso_frame_from_shoulders`); the arm model's shoulders are the
  body's, in that frame, and its lengths the height's. The arm angles are relative to it, as
  for measured subjects.
* ``recording`` of a full-body file: :func:`ergotasks.human.trunk.fit_recording` on the whole
  recording (z up; a recording with another ``up`` is turned first) at the subject's frame,
  the IK torso frame of that frame fixed on its thorax.

Either way the scene frame is the torso frame lowered to the floor (as above), and, unless
``subject.shoulder_height`` is given, the shoulder height is the body's: its lower ankle
:data:`ergotasks.human.trunk.ANKLE_HEIGHT_FRACTION` H above the floor.

For measured subjects the frame the markers were captured in is kept as
:attr:`ResolvedSubject.capture_torso` (the torso frame in capture coordinates), and the
shoulder height, unknown from markers, is estimated from the arm length
(:data:`.schema.ARM_LENGTH_FRACTION`, :data:`.schema.SHOULDER_HEIGHT_FRACTION`) unless the
scenario gives ``subject.shoulder_height``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ergotasks.exceptions import InputError, RecordingError, ScenarioError
from ergotasks.human.arm import JOINT_LIMITS, ArmPoints
from ergotasks.human.ik import MAX_IK_RESIDUAL, solve_ik
from ergotasks.human.ik import model_from_markers as _model_from_markers
from ergotasks.human.model import HumanModel
from ergotasks.human.torso import TorsoFrame
from ergotasks.io.markers import read_marked
from ergotasks.io.recording import Recording
from ergotasks.posture.state import stack_q
from ergotasks.scenario.schema import (
    ARM_LENGTH_FRACTION,
    RECORDING_FORMATS,
    SHOULDER_HEIGHT_FRACTION,
    HeightSubject,
    JointAnglesSubject,
    MarkersSubject,
    RecordingSubject,
    Scenario,
    Subject,
)

__all__ = ["MAX_IK_RESIDUAL", "ResolvedSubject", "read_subject_recording", "resolve_subject"]


@dataclass(frozen=True)
class ResolvedSubject:
    """A subject ready for the posture optimisation.

    Attributes:
        kind: ``height``, ``joint_angles``, ``markers`` or ``recording``.
        model: Human model (torso frame).
        q_left, q_right: Initial posture (4,) [rad], inside the joint limits.
        torso: Torso frame in the scene frame (origin ``[0, 0, shoulder_height]``, rotation I).
        shoulder_height: Shoulder midpoint above the floor [m].
        height: Body height [m], given or estimated from the arm length.
        capture_torso: Measured subjects: the torso frame in the marker/capture frame
            (``p_capture = capture_torso.to_world(p_torso)``); None otherwise.
        ik_residual: Measured subjects: IK residual [m] (0 for the others).
        active_limits: Joint limits the IK had to respect, e.g. ``'l_q4'`` ('' if none).
        source: Where the subject came from, for reports.
        notes: What the recording reader chose and why (units, axes), for reports.
        body: The whole body in the scene frame (:class:`~ergotasks.posture.trunk.TrunkBody`,
            its arm frame at the initial trunk is :attr:`torso`), with
            ``optimization.trunk``; None otherwise.
    """

    kind: str
    model: HumanModel
    q_left: np.ndarray
    q_right: np.ndarray
    torso: TorsoFrame
    shoulder_height: float
    height: float
    capture_torso: TorsoFrame | None = None
    ik_residual: float = 0.0
    active_limits: str = ""
    source: str = ""
    notes: tuple[str, ...] = ()
    body: Any = None

    @property
    def q(self) -> np.ndarray:
        """[q_l; q_r] (8,) [rad], the ``q_init`` of :class:`PostureProblem`."""
        return stack_q(self.q_left, self.q_right)

    def points(self) -> dict[str, ArmPoints]:
        """Elbow and wrist of each arm in the scene frame [m]."""
        fk = self.model.fk(self.q_left, self.q_right)
        return {
            s: ArmPoints(self.torso.to_world(p.elbow), self.torso.to_world(p.wrist))
            for s, p in fk.items()
        }

    @property
    def wrists(self) -> np.ndarray:
        """(2, 3) initial wrist positions in the scene frame [m], rows left, right."""
        pts = self.points()
        return np.stack([pts["left"].wrist, pts["right"].wrist])

    def shoulders(self) -> np.ndarray:
        """(2, 3) shoulder positions in the scene frame [m]."""
        return np.stack(
            [
                self.torso.to_world(self.model.left.shoulder),
                self.torso.to_world(self.model.right.shoulder),
            ]
        )

    def to_capture(self, p_scene: np.ndarray) -> np.ndarray:
        """Scene-frame points (..., 3) in the capture frame (measured subjects only)."""
        if self.capture_torso is None:
            raise InputError(f"{self.kind} subjects have no capture frame")
        return self.capture_torso.to_world(self.torso.to_torso(p_scene))


def _fail(scenario: Scenario, key: str, message: str) -> ScenarioError:
    return ScenarioError(f"{scenario.source}: subject.{key}: {message}")


def _scene_torso(shoulder_height: float) -> TorsoFrame:
    return TorsoFrame(np.array([0.0, 0.0, shoulder_height]), np.eye(3))


def read_subject_recording(
    subject: RecordingSubject, on_message: Callable[[str], None] | None = None
) -> Recording:
    """The whole recording of a recording subject in metres, read by
    :func:`ergotasks.io.markers.read_marked`; its messages, the marker set's summary line,
    warnings (segment lengths) and notes go to ``on_message``.

    Raises:
        RecordingError: unreadable file, missing markers, unknown units (the reader's).
        InputError: the file is not set (``file: null`` without an override).
    """
    if subject.file is None:
        raise InputError(
            "subject.recording.file is null: pass the recording file as the "
            "override subject.recording.file"
        )
    fmt = subject.format or Path(subject.file).suffix.lower().lstrip(".")
    if fmt not in RECORDING_FORMATS:
        raise InputError(
            f"{subject.file}: unknown recording format {fmt!r}; use {', '.join(RECORDING_FORMATS)}"
        )
    marked = read_marked(
        subject.file,
        subject.units,
        subject.markers,
        np.asarray(subject.up, dtype=float),
        on_message,
        fmt,
    )
    if on_message is not None:
        report = marked.report
        line = report.summary_line()
        for message in ([line] if line else []) + [*report.warnings, *report.notes]:
            on_message(message)
    return marked.recording


def _measured(
    scenario: Scenario,
    key: str,
    frame_rec: Recording,
    model: HumanModel,
    up: np.ndarray,
    shoulder_height: float | None,
    max_residual: float,
) -> ResolvedSubject:
    res = solve_ik(frame_rec, model, up=up, max_residual=max_residual)
    residual = float(res.residual[0])
    labels = res.active_limit_labels()[0]
    if not res.valid[0]:
        detail = (
            f" (residual {residual:.3f} m; limits at: {labels or 'none'})"
            if np.isfinite(residual)
            else ""
        )
        raise _fail(scenario, key, f"{frame_rec.source} is unusable: {res.reasons[0]}{detail}")
    arm_length = 0.5 * sum(a.upper_arm + a.forearm for a in model.arms)
    height = arm_length / ARM_LENGTH_FRACTION
    sh = SHOULDER_HEIGHT_FRACTION * height if shoulder_height is None else shoulder_height
    capture = TorsoFrame(res.torso.origin[0], res.torso.rotation[0])
    return ResolvedSubject(
        kind="markers" if key == "markers" else "recording",
        model=model,
        q_left=res.q_left[0].copy(),
        q_right=res.q_right[0].copy(),
        torso=_scene_torso(sh),
        shoulder_height=float(sh),
        height=float(height),
        capture_torso=capture,
        ik_residual=residual,
        active_limits=labels,
        source=frame_rec.source,
    )


def resolve_subject(scenario: Scenario, max_residual: float = MAX_IK_RESIDUAL) -> ResolvedSubject:
    """Human model, initial posture and torso frame of ``scenario.subject``.

    Raises:
        ScenarioError: the recording file is not set or unreadable, the frame index is out of
            range, the frame is unusable (missing markers, zero-length segment) or the markers
            cannot be reached within the joint limits (residual above ``max_residual`` [m]).
    """
    s: Subject = scenario.subject
    if isinstance(s, HeightSubject | JointAnglesSubject):
        model = HumanModel.from_height(s.height, s.mass)
        q_l = np.radians(np.array(s.q_left_deg, dtype=float))
        q_r = np.radians(np.array(s.q_right_deg, dtype=float))
        for side, q in (("left", q_l), ("right", q_r)):
            if np.any(q < JOINT_LIMITS[:, 0] - 1e-9) or np.any(q > JOINT_LIMITS[:, 1] + 1e-9):
                raise _fail(scenario, f"joint_angles_deg.{side}", "outside the joint limits")
        if s.body_deg is not None:
            return _height_body(s, model, q_l, q_r)
        sh = SHOULDER_HEIGHT_FRACTION * s.height if s.shoulder_height is None else s.shoulder_height
        return ResolvedSubject(
            kind=s.kind,
            model=model,
            q_left=q_l,
            q_right=q_r,
            torso=_scene_torso(sh),
            shoulder_height=float(sh),
            height=float(s.height),
            source=model.source,
        )
    up = np.array(s.up)
    if isinstance(s, MarkersSubject):
        rec = Recording(
            np.zeros(1),
            {k: np.array([v]) for k, v in s.markers.items()},
            f"{scenario.source} subject.markers",
        )
        try:
            model = _model_from_markers(rec, s.mass, up)
        except InputError as exc:  # RecordingError, or segment lengths out of range
            raise _fail(scenario, "markers", str(exc)) from None
        return _measured(scenario, "markers", rec, model, up, s.shoulder_height, max_residual)
    assert isinstance(s, RecordingSubject)  # the Subject union has four kinds
    if s.file is None:
        raise _fail(
            scenario,
            "recording.file",
            "is null: pass the recording file as the override subject.recording.file",
        )
    try:
        notes: list[str] = []
        rec = read_subject_recording(s, notes.append)
    except (RecordingError, InputError) as exc:
        raise _fail(scenario, "recording", str(exc)) from None
    if not -rec.n_frames <= s.frame < rec.n_frames:
        raise _fail(
            scenario,
            "recording.frame",
            f"frame {s.frame} out of range: {s.file} has {rec.n_frames} frames "
            f"(valid: 0 to {rec.n_frames - 1}, or negative from the end)",
        )
    try:
        model = _model_from_markers(rec, s.mass, up)
    except InputError as exc:  # RecordingError, or segment lengths out of range (units?)
        why = str(exc)  # names the file already when it comes from the IK's length check
        raise _fail(
            scenario, "recording", why if str(s.file) in why else f"{s.file}: {why}"
        ) from None
    resolved = _measured(
        scenario, "recording", rec.frame(s.frame), model, up, s.shoulder_height, max_residual
    )
    resolved = replace(resolved, notes=tuple(notes))
    return _recording_body(scenario, rec, resolved) if scenario.optimization.trunk else resolved


# --------------------------------------------------------------------------- whole body


def _compose(a: TorsoFrame, b: TorsoFrame) -> TorsoFrame:
    """The map ``p -> a.to_world(b.to_world(p))``."""
    return TorsoFrame(a.to_world(np.asarray(b.origin)), a.rotation @ b.rotation)


def _inverse(a: TorsoFrame) -> TorsoFrame:
    return TorsoFrame(-a.rotation.T @ np.asarray(a.origin), a.rotation.T.copy())


def _with_body(
    resolved: ResolvedSubject, body: Any, arm_frame: TorsoFrame, shoulder_height: float | None
) -> ResolvedSubject:
    """``resolved`` with ``body`` (in the world where ``arm_frame`` is the torso frame) moved
    into the scene frame; the shoulder height from the feet unless given."""
    from ergotasks.human.trunk import ANKLE_HEIGHT_FRACTION

    sh = shoulder_height
    if sh is None:
        pts = body.points_world(body.theta_init)
        ankle = min(pts["left_ankle"][2], pts["right_ankle"][2])
        sh = float(arm_frame.origin[2] - ankle + ANKLE_HEIGHT_FRACTION * resolved.height)
    torso = _scene_torso(sh)
    scene_body = body.moved(_compose(torso, _inverse(arm_frame)))
    return replace(resolved, torso=torso, shoulder_height=sh, body=scene_body)


def _height_body(
    s: HeightSubject | JointAnglesSubject, model: HumanModel, q_l: np.ndarray, q_r: np.ndarray
) -> ResolvedSubject:
    """A height subject with ``body_deg`` (module docstring)."""
    from ergotasks.human.model import ArmGeometry
    from ergotasks.human.torso import torso_frame_from_shoulders
    from ergotasks.human.trunk import JOINT_NAMES, NQ, BodyGeometry, forward_kinematics
    from ergotasks.posture.trunk import TrunkBody

    geometry = BodyGeometry.from_height(s.height, s.mass)
    q_body = np.zeros(NQ)
    for name, deg in (s.body_deg or {}).items():
        q_body[JOINT_NAMES.index(name)] = np.radians(deg)
    pts = forward_kinematics(geometry, q_body)  # base frame (pelvis, z up)
    arm_frame, _ = torso_frame_from_shoulders(pts["left_shoulder"], pts["right_shoulder"])
    arms = HumanModel(
        ArmGeometry(
            "left", arm_frame.to_torso(pts["left_shoulder"]), model.left.upper_arm,
            model.left.forearm,
        ),
        ArmGeometry(
            "right", arm_frame.to_torso(pts["right_shoulder"]), model.right.upper_arm,
            model.right.forearm,
        ),
        model.body_mass,
        source=f"{model.source}, whole body",
    )  # fmt: skip
    base = TorsoFrame(np.zeros(3), np.eye(3))
    body = TrunkBody.with_arm_frame(geometry, q_body, base, arm_frame)
    resolved = ResolvedSubject(
        kind=s.kind, model=arms, q_left=q_l, q_right=q_r, torso=arm_frame, shoulder_height=0.0,
        height=float(s.height), source=arms.source,
    )  # fmt: skip
    return _with_body(resolved, body, arm_frame, s.shoulder_height)


def _recording_body(
    scenario: Scenario, rec: Recording, resolved: ResolvedSubject
) -> ResolvedSubject:
    """A full-body recording subject with ``optimization.trunk`` (module docstring)."""
    from ergotasks.human.torso import WORLD_UP
    from ergotasks.human.trunk import fit_recording
    from ergotasks.human.wholebody import has_wholebody
    from ergotasks.posegen import rotation_between
    from ergotasks.posture.trunk import TrunkBody

    s = scenario.subject
    assert isinstance(s, RecordingSubject)
    try:
        whole = has_wholebody(rec)
    except InputError as exc:  # some of the whole-body joints only
        raise _fail(scenario, "recording", str(exc)) from None
    if not whole:
        raise _fail(
            scenario,
            "recording",
            f"{s.file}: optimization.trunk needs a full-body recording (pelvis, spine, neck, "
            "head_top, hip, knee and ankle joint centres); this one has the arm joints only",
        )
    up = np.asarray(s.up, dtype=float)
    up = up / np.linalg.norm(up)
    turn = np.eye(3) if np.allclose(up, WORLD_UP) else rotation_between(up, WORLD_UP).rotation
    body_rec = rec if np.allclose(turn, np.eye(3)) else rec.transformed(turn, np.zeros(3))
    try:
        fit = fit_recording(body_rec, s.mass)
    except (RecordingError, InputError) as exc:
        raise _fail(scenario, "recording", str(exc)) from None
    cap = resolved.capture_torso
    assert cap is not None
    arm_frame = TorsoFrame(turn @ np.asarray(cap.origin), turn @ np.asarray(cap.rotation))
    body = TrunkBody.from_fit(fit, arm_frame, s.frame % rec.n_frames)
    return _with_body(resolved, body, arm_frame, s.shoulder_height)
