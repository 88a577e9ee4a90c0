"""Inverse kinematics of the 4-DoF arms from shoulder, elbow and wrist markers (paper eq. 5).

The paper solves a bounded least-squares problem over the elbow and wrist positions. With both
positions known the chain also has a closed form (``../shared/paper/NOTES.md``), used here,
vectorised over frames. In the arm frame, with u the unit shoulder-to-elbow direction and f the
unit elbow-to-wrist direction::

    u = R1 R2 [0, 0, -1]       = (-s1 c2, s2, -c1 c2)   ->  q2 = asin(u_y), q1 = atan2(-u_x, -u_z)
    (R1 R2)^T f = R3 R4 [0, 1, 0] = (-s3 c4, c3 c4, s4)  ->  q4 = asin(v_z), q3 = atan2(-v_x, v_y)

The elbow direction has a second solution (q1 + pi, pi - q2); both are tried and the one inside
the joint limits kept. Where the exact solution leaves the limits, it is clamped and refined by
a bounded least squares on the elbow and wrist errors (projected Levenberg-Marquardt on all
such frames at once, analytic Jacobian), and the active limits are reported. Degenerate
directions (upper arm pointing straight forward or back, elbow fully straight) leave one angle
free; it is set to 0 and the frame is still exact.

:func:`solve_frame_ik` is the same IK for one frame (``live``), on Python floats where the
closed form is exact, :func:`solve_ik` itself elsewhere.

Bad frames (NaN or missing marker, zero-length segment, segment lengths that disagree with the
model by more than a tolerance, undefined torso frame, an IK residual above
:data:`MAX_IK_RESIDUAL`) are flagged with a reason; their angles are NaN. IK never raises for
a bad frame. The residual test is the one place that decides whether markers describe a
posture the arms can take: ``assess``, ``optimize`` and ``run`` all go through it. A recording
read with the wrong vertical fails it on most frames (its arms "point" sideways).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ergotasks.exceptions import InputError, RecordingError
from ergotasks.human import arm
from ergotasks.human.model import ArmGeometry, HumanModel
from ergotasks.human.torso import WORLD_UP, TorsoFrame, torso_frame_from_shoulders, up_vector
from ergotasks.io.recording import Recording

DEFAULT_LENGTH_TOLERANCE = 0.05  # relative disagreement of a segment length with the model
MAX_IK_RESIDUAL = 0.02
"""Largest IK residual [m] of a valid frame: beyond it the markers describe a posture the 4-DoF
arms cannot take within the joint limits (a wrong vertical, swapped or misnamed markers)."""
LIMIT_TOL = 1e-9  # [rad] below which a joint counts as being at its limit
_DEGENERATE = 1e-9
_REFINE_ITERATIONS = 100
_CHUNK = 20_000  # frames solved at once
_ARM_JOINTS = ("shoulder", "elbow", "wrist")
_MAX_STEP = 0.1  # [rad] largest joint change of one refinement step (a trust region)


@dataclass(frozen=True)
class IKResult:
    """Per-frame IK result of a recording.

    Attributes:
        q_left, q_right: Joint angles (N, 4) [rad]; NaN on invalid frames.
        valid: (N,) True where the frame was solved within the residual tolerance.
        reasons: (N,) why each invalid frame was rejected ('' when valid).
        residual: (N,) IK residual, both arms: max distance between the markers and the
            elbow/wrist of the solved angles with the frame's own segment lengths [m]
            (:func:`direction_residual`).
        residual_left, residual_right: the same per arm [m].
        length_error: (N,) max |measured - model| segment length over both arms [m]: the part
            of the marker data that no angles of the fixed-length model can explain.
        active_limits: (N, 2, 4) True where arm (0 left, 1 right) joint i is at a limit.
        refined: (N, 2) True where a limit forced the bounded refinement.
        torso: Per-frame torso frames (origin (N, 3), rotation (N, 3, 3)).
        model: The human model whose segment lengths were used.
        unreachable: (N,) True where the frame was solved but flagged invalid for its
            residual (above ``max_residual`` of :func:`solve_ik`).
    """

    q_left: np.ndarray
    q_right: np.ndarray
    valid: np.ndarray
    reasons: list[str]
    residual: np.ndarray
    residual_left: np.ndarray
    residual_right: np.ndarray
    length_error: np.ndarray
    active_limits: np.ndarray
    refined: np.ndarray
    torso: TorsoFrame
    model: HumanModel
    unreachable: np.ndarray

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.valid.size)

    def q(self, side: str) -> np.ndarray:
        """Joint angles (N, 4) of ``side``."""
        return self.q_left if side == "left" else self.q_right

    def active_limit_labels(self, start: int = 0, stop: int | None = None) -> list[str]:
        """Per frame (of ``start:stop``), the active limits as text, e.g. ``'l_q1 r_q4'``
        ('' if none)."""
        active = self.active_limits[start:stop].reshape(-1, 8)
        names = [f"{s[0]}_q{i + 1}" for s in arm.SIDES for i in range(4)]
        out = [""] * active.shape[0]
        for f in np.flatnonzero(active.any(axis=1)):
            out[f] = " ".join(n for n, on in zip(names, active[f], strict=True) if on)
        return out


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(angle), np.cos(angle))


def _limit_violation(q: np.ndarray) -> np.ndarray:
    lo, hi = arm.JOINT_LIMITS[:, 0], arm.JOINT_LIMITS[:, 1]
    return np.sum(np.maximum(lo - q, 0.0) + np.maximum(q - hi, 0.0), axis=-1)


def closed_form_candidates(elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Both exact IK branches for arm-frame elbow and wrist positions (N, 3) [m].

    Returns an array (2, N, 4) [rad], angles wrapped into (-pi, pi]. Only directions are used:
    segment lengths do not enter the closed form.
    """
    e = np.asarray(elbow, dtype=float)
    fw = np.asarray(wrist, dtype=float) - e
    u = e / np.linalg.norm(e, axis=-1, keepdims=True)
    f = fw / np.linalg.norm(fw, axis=-1, keepdims=True)
    q2a = np.arcsin(np.clip(u[..., 1], -1.0, 1.0))
    degenerate = np.hypot(u[..., 0], u[..., 2]) < _DEGENERATE
    q1a = np.where(degenerate, 0.0, np.arctan2(-u[..., 0], -u[..., 2]))
    # Both elbow branches at once, (2, N).
    q1 = np.stack([q1a, _wrap(q1a + np.pi)])
    q2 = np.stack([q2a, _wrap(np.pi - q2a)])
    zero = np.zeros_like(q1)
    rot = arm.joint_rotations(np.stack([q1, q2, zero, zero], axis=-1))
    r12 = rot[..., 0, :, :] @ rot[..., 1, :, :]
    v = np.einsum("...ji,...j->...i", r12, f)
    q4 = np.arcsin(np.clip(v[..., 2], -1.0, 1.0))
    straight = np.hypot(v[..., 0], v[..., 1]) < _DEGENERATE
    q3 = np.where(straight, 0.0, np.arctan2(-v[..., 0], v[..., 1]))
    return np.stack([q1, q2, q3, q4], axis=-1)


def _clamp_circular(q: np.ndarray) -> np.ndarray:
    """Angles moved into the joint limits to the nearest limit along the circle (an angle just
    past pi lands on an upper limit near pi, not on the far lower limit)."""
    lo, hi = arm.JOINT_LIMITS[:, 0], arm.JOINT_LIMITS[:, 1]
    shifted = lo + np.mod(q - lo, 2.0 * np.pi)  # in [lo, lo + 2 pi)
    to_lo = lo + 2.0 * np.pi - shifted
    outside = np.where(to_lo < shifted - hi, lo, hi)
    return np.where(shifted <= hi, shifted, outside)


def _refine(q0: np.ndarray, elbow: np.ndarray, wrist: np.ndarray, geom: ArmGeometry) -> np.ndarray:
    """Bounded least squares min ||[p_e(q) - e; p_w(q) - w]||^2, lo <= q <= hi, for M frames
    at once: projected Levenberg-Marquardt from starts q0 inside the limits; q0, e, w (M, 4),
    (M, 3), (M, 3) -> q (M, 4).

    Each iteration frees the joints not held at a bound by their gradient, takes the damped
    Gauss-Newton step on them (at most 0.1 rad per joint, so that it stays in the start's
    basin), clips it into the box and keeps it if the cost drops (damping / 3), else retries
    with damping x 4; a frame stops when its projected gradient is below 1e-11 m^2/rad (first
    order stationary) or its step below 1e-13 rad.
    """
    lo, hi = arm.JOINT_LIMITS[:, 0], arm.JOINT_LIMITS[:, 1]
    ua, fa = geom.upper_arm, geom.forearm

    def residual(q: np.ndarray, rows: np.ndarray | slice) -> np.ndarray:
        pts = arm.arm_fk(q, ua, fa)
        return np.concatenate([pts.elbow - elbow[rows], pts.wrist - wrist[rows]], axis=-1)

    q = np.asarray(q0, dtype=float)
    r = residual(q, slice(None))
    cost = np.einsum("mk,mk->m", r, r)
    damping = np.full(q.shape[0], 1e-6)
    active = np.ones(q.shape[0], dtype=bool)
    eye = np.eye(4)
    for _ in range(_REFINE_ITERATIONS):
        a = np.flatnonzero(active)
        if a.size == 0:
            break
        qa, ra = q[a], r[a]
        jac = np.concatenate(
            [arm.elbow_jacobian(qa, ua, fa), arm.wrist_jacobian(qa, ua, fa)], axis=-2
        )
        grad = np.einsum("mki,mk->mi", jac, ra)
        held = ((qa <= lo + 1e-12) & (grad > 0)) | ((qa >= hi - 1e-12) & (grad < 0))
        free = (~held).astype(float)
        jtj = np.einsum("mki,mkj->mij", jac, jac)
        mask = free[:, :, None] * free[:, None, :]
        lhs = jtj * mask + eye * (1.0 - free)[:, :, None]
        lhs = lhs + damping[a, None, None] * (eye * (np.einsum("mii->mi", jtj) + 1e-12)[:, None])
        step = np.linalg.solve(lhs, (-grad * free)[..., None])[..., 0]
        size = np.max(np.abs(step), axis=-1, keepdims=True)
        step *= np.minimum(1.0, _MAX_STEP / np.maximum(size, 1e-300))
        q_new = np.clip(qa + step, lo, hi)
        r_new = residual(q_new, a)
        cost_new = np.einsum("mk,mk->m", r_new, r_new)
        better = cost_new < cost[a]
        stalled = np.max(np.abs(grad * free), axis=-1) < 1e-11  # first-order stationary
        moved = np.max(np.abs(q_new - qa), axis=-1)
        q[a[better]], r[a[better]], cost[a[better]] = q_new[better], r_new[better], cost_new[better]
        damping[a] = np.where(better, damping[a] / 3.0, damping[a] * 4.0)
        active[a] = (moved > 1e-13) & (damping[a] < 1e12) & ~stalled
    return q


def solve_arm(
    geom: ArmGeometry, elbow: np.ndarray, wrist: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IK of one arm from elbow and wrist positions in the torso frame (N, 3) [m].

    Returns ``(q (N, 4), residual (N,) [m], refined (N,) bool)``; rows must be finite. The
    residual is :func:`direction_residual`: what the angles fail to explain, apart from any
    disagreement between the markers' and the model's segment lengths.
    """
    return solve_arms([geom], [elbow], [wrist])[0]


def solve_arms(
    geoms: list[ArmGeometry], elbows: list[np.ndarray], wrists: list[np.ndarray]
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """:func:`solve_arm` of several arms in one vectorised pass (one list entry per arm)."""
    e_parts = [g.to_arm_frame(x) for g, x in zip(geoms, elbows, strict=True)]
    w_parts = [g.to_arm_frame(x) for g, x in zip(geoms, wrists, strict=True)]
    ends = np.cumsum([0] + [p.shape[0] for p in e_parts])
    e, w = np.concatenate(e_parts), np.concatenate(w_parts)
    cands = closed_form_candidates(e, w)  # (2, N, 4)
    viol = _limit_violation(cands)  # (2, N)
    best = np.argmin(viol, axis=0)
    q = np.where((best == 0)[:, None], cands[0], cands[1])
    needs = np.min(viol, axis=0) > LIMIT_TOL
    for k, geom in enumerate(geoms):
        i = ends[k] + np.flatnonzero(needs[ends[k] : ends[k + 1]])
        if i.size:
            q[i] = _refine_candidates(cands[:, i], q[i], e[i], w[i], geom)
    res = direction_residual(q, e, w)
    return [(q[a:b], res[a:b], needs[a:b]) for a, b in zip(ends[:-1], ends[1:], strict=True)]


def _refine_candidates(
    cands: np.ndarray, q: np.ndarray, e: np.ndarray, w: np.ndarray, geom: ArmGeometry
) -> np.ndarray:
    """The best of four refined starts for frames whose exact solutions leave the limits:
    each branch of ``cands`` (2, M, 4) moved into the limits along the circle and straight."""
    lo, hi = arm.JOINT_LIMITS[:, 0], arm.JOINT_LIMITS[:, 1]
    best, err = q.copy(), np.full(q.shape[0], np.inf)
    for b in (0, 1):
        circular, straight = _clamp_circular(cands[b]), np.clip(cands[b], lo, hi)
        differs = np.any(circular != straight, axis=-1)
        for start, rows in ((circular, np.arange(q.shape[0])), (straight, np.flatnonzero(differs))):
            trial = _refine(start[rows], e[rows], w[rows], geom)
            t_err = direction_residual(trial, e[rows], w[rows])
            keep = t_err < err[rows]
            best[rows[keep]], err[rows[keep]] = trial[keep], t_err[keep]
    return best


def direction_residual(q: np.ndarray, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Max elbow/wrist position error [m] of angles q against arm-frame markers (N, 3).

    The chain is evaluated with each frame's own measured segment lengths, so the value
    measures the IK alone; the mismatch between measured and model lengths is reported
    separately (:attr:`IKResult.length_error`).
    """
    unit = arm.arm_fk(q, 1.0, 1.0)
    up_dir, fore_dir = unit.elbow, unit.wrist - unit.elbow
    l_ua = np.linalg.norm(elbow, axis=-1, keepdims=True)
    l_fa = np.linalg.norm(wrist - elbow, axis=-1, keepdims=True)
    e_fk = l_ua * up_dir
    w_fk = e_fk + l_fa * fore_dir
    return np.maximum(np.linalg.norm(e_fk - elbow, axis=-1), np.linalg.norm(w_fk - wrist, axis=-1))


def _segment_lengths(recording: Recording, side: str) -> tuple[np.ndarray, np.ndarray]:
    s, e, w = (recording.marker(side, j) for j in ("shoulder", "elbow", "wrist"))
    return np.linalg.norm(e - s, axis=-1), np.linalg.norm(w - e, axis=-1)


def vertical_warning(recording: Recording, up: np.ndarray = WORLD_UP) -> str | None:
    """A warning when ``up`` looks wrong for the recording, else None.

    Over a recording the elbows hang below the shoulders: the median of the unit
    shoulder-to-elbow direction along the vertical is negative (-0.36 on the shared
    recording, whose arms are abducted to hold a wide object). A median above -0.1 along
    ``up`` is suspicious; the warning suggests the world axis, not along the shoulder line,
    with the lowest median (the likely downward axis) as the vertical's opposite.
    """
    up = np.asarray(up, dtype=float) / np.linalg.norm(up)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        dirs = []
        for side in arm.SIDES:
            d = recording.marker(side, "elbow") - recording.marker(side, "shoulder")
            dirs.append(d / np.linalg.norm(d, axis=-1, keepdims=True))
        a = recording.marker("left", "shoulder") - recording.marker("right", "shoulder")
        across = a / np.linalg.norm(a, axis=-1, keepdims=True)
        u = np.concatenate(dirs)
        ok = np.all(np.isfinite(u), axis=-1)
        if not ok.any():
            return None
        along = float(np.median(u[ok] @ up))
        if along <= -0.1:
            return None
        axes = np.eye(3)
        ok_a = np.all(np.isfinite(across), axis=-1)
        lateral = np.median(np.abs(across[ok_a] @ axes.T), axis=0) if ok_a.any() else np.zeros(3)
        med = np.median(u[ok] @ axes.T, axis=0)
    hint = ""
    candidates = [i for i in range(3) if lateral[i] < 0.7]
    if candidates:
        i = min(candidates, key=lambda k: -abs(med[k]))
        name = ("-" if med[i] > 0 else "") + "xyz"[i]  # up is opposite to where elbows hang
        if not np.allclose(up_vector(name), up):
            hint = (
                f"; the elbows hang along the {'-' if med[i] < 0 else '+'}{'xyz'[i]} axis, "
                f"so the vertical may be {name}"
            )
    return (
        f"{recording.source}: the elbows are not below the shoulders in most frames (median "
        f"{along:+.2f} along the vertical): is the vertical right{hint}?"
    )


def _check_length_units(source: str, segment: str, length: float) -> None:
    """Refuse median segment lengths above 2 m with a hint at the unit they look like."""
    if length <= 2.0:
        return
    unit = "centimetres" if length < 200.0 else "millimetres"
    raise RecordingError(
        f"{source}: the {segment} is {length:.4g} long (median over the frames), which looks "
        f"like {unit}: recordings must be in metres (a segment is 0.01 to 2 m)"
    )


def model_from_markers(
    recording: Recording, body_mass: float = 70.0, up: np.ndarray = WORLD_UP
) -> HumanModel:
    """Human model with segment lengths and shoulder positions measured from a recording.

    Lengths are the per-arm medians over frames with all markers finite; shoulder positions
    are the medians of the shoulders in each frame's torso frame.

    Raises:
        RecordingError: no frame has all six markers finite with non-zero segments.
    """
    finite = np.all([np.all(np.isfinite(v), axis=-1) for v in recording.markers.values()], axis=0)
    torso, ok = torso_frame_from_shoulders(
        recording.marker("left", "shoulder"), recording.marker("right", "shoulder"), up
    )
    usable = finite & ok
    lengths = {s: _segment_lengths(recording, s) for s in arm.SIDES}
    for s in arm.SIDES:
        usable &= (lengths[s][0] > 1e-3) & (lengths[s][1] > 1e-3)
    if not np.any(usable):
        raise RecordingError(
            f"{recording.source}: no usable frame (every frame has a missing marker, a "
            "zero-length segment or coincident shoulders)"
        )
    geoms = {}
    for s in arm.SIDES:
        sh = torso.to_torso(recording.marker(s, "shoulder"))[usable]
        l_ua, l_fa = (float(np.median(v[usable])) for v in lengths[s])
        _check_length_units(recording.source, f"{s} upper arm", l_ua)
        _check_length_units(recording.source, f"{s} forearm", l_fa)
        try:
            geoms[s] = ArmGeometry(s, np.median(sh, axis=0), l_ua, l_fa)
        except InputError as exc:
            raise RecordingError(f"{recording.source}: {exc}") from None
    return HumanModel(
        geoms["left"], geoms["right"], body_mass, source=f"markers {recording.source}"
    )


def solve_ik(
    recording: Recording,
    model: HumanModel | None = None,
    length_tolerance: float = DEFAULT_LENGTH_TOLERANCE,
    up: np.ndarray = WORLD_UP,
    max_residual: float | None = MAX_IK_RESIDUAL,
) -> IKResult:
    """IK of both arms on every frame of ``recording``.

    Args:
        recording: Marker trajectories (world frame).
        model: Segment lengths to use; by default measured from the recording
            (:func:`model_from_markers`). Each frame's own shoulder markers place the arms.
        length_tolerance: Maximum relative disagreement between a frame's measured segment
            length and the model's before the frame is flagged invalid.
        up: World vertical, for the torso frame.
        max_residual: Frames whose IK residual exceeds it [m] are flagged invalid (their
            residual and active limits are kept, their angles set to NaN); ``None``: no limit.
    """
    if not (np.isfinite(length_tolerance) and length_tolerance > 0):
        raise InputError(f"length_tolerance must be > 0, got {length_tolerance!r}")
    if max_residual is not None and not (np.isfinite(max_residual) and max_residual > 0):
        raise InputError(f"max_residual must be > 0 m, got {max_residual!r}")
    if model is None:
        model = model_from_markers(recording, up=up)
    n = recording.n_frames
    reasons = [""] * n

    def flag(mask: np.ndarray, why: str) -> None:
        for i in np.flatnonzero(mask):
            if not reasons[i]:
                reasons[i] = why

    names = list(recording.markers)
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(np.stack([recording.markers[m] for m in names])).all(axis=-1)
    if not finite.all():
        for name, ok_m in zip(names, finite, strict=True):
            flag(~ok_m, f"missing or non-numeric {name} marker")
    torso, ok = torso_frame_from_shoulders(
        recording.marker("left", "shoulder"), recording.marker("right", "shoulder"), up
    )
    if not ok.all():
        flag(~ok, "shoulders coincide in the horizontal plane (torso frame undefined)")
    # (joint, side, frame, xyz): shoulder, elbow, wrist of the left and right arm.
    joints = np.stack([np.stack([recording.marker(s, j) for s in arm.SIDES]) for j in _ARM_JOINTS])
    with np.errstate(invalid="ignore"):
        measured = np.linalg.norm(joints[1:] - joints[:-1], axis=-1)  # (segment, side, N)
    refs = np.array(
        [[model.arm(s).upper_arm for s in arm.SIDES], [model.arm(s).forearm for s in arm.SIDES]]
    )
    with np.errstate(invalid="ignore"):
        zero = measured < 1e-3
        bad = np.abs(measured - refs[..., None]) / refs[..., None] > length_tolerance
    if zero.any() or bad.any():
        for a, s in enumerate(arm.SIDES):
            for k, label in enumerate(("upper arm", "forearm")):
                flag(zero[k, a], f"{s} {label} has zero length")
                for i in np.flatnonzero(bad[k, a]):
                    if not reasons[i]:
                        reasons[i] = (
                            f"{s} {label} {measured[k, a, i]:.3f} m differs from the model's "
                            f"{refs[k, a]:.3f} m by more than {100 * length_tolerance:.0f} %"
                        )
    valid = np.array([not r for r in reasons])
    q = np.full((n, 2, 4), np.nan)
    res = np.full((2, n), np.nan)
    refined = np.zeros((n, 2), dtype=bool)
    valid_idx = np.flatnonzero(valid)
    geoms = [model.arm(s) for s in arm.SIDES]
    shoulders = np.stack([g.shoulder for g in geoms])[:, None]  # (side, 1, xyz)
    for start in range(0, valid_idx.size, _CHUNK):  # chunks bound the intermediate arrays
        idx = valid_idx[start : start + _CHUNK]
        rot, origin = torso.rotation[idx], torso.origin[idx]
        local = np.einsum("nba,ksnb->ksna", rot, joints[:, :, idx] - origin)  # torso frame
        # Each frame's own shoulder: shift the markers so the model shoulder sits on it.
        offset = shoulders - local[0]
        solved = solve_arms(geoms, list(local[1] + offset), list(local[2] + offset))
        for a, (qs, rs, ref) in enumerate(solved):
            q[idx, a], res[a, idx], refined[idx, a] = qs, rs, ref
    with np.errstate(invalid="ignore"):
        err = np.abs(measured - refs[..., None]).max(axis=0)  # (side, N)
    length_error = np.where(valid, np.fmax(err[0], err[1]), np.nan)
    lo, hi = arm.JOINT_LIMITS[:, 0], arm.JOINT_LIMITS[:, 1]
    with np.errstate(invalid="ignore"):
        active = (np.abs(q - lo) < 1e-7) | (np.abs(q - hi) < 1e-7)
    active &= valid[:, None, None]
    residual = np.fmax(res[0], res[1])
    over = np.zeros(n, dtype=bool)
    if max_residual is not None:
        with np.errstate(invalid="ignore"):
            over = valid & (residual > max_residual)
        if over.any():
            flag(
                over,
                f"IK residual above {max_residual:g} m: the markers are farther than that from "
                "the closest posture inside the joint limits (check the vertical and the marker "
                "names)",
            )
            valid = valid & ~over
            q[over] = np.nan
    return IKResult(
        q_left=q[:, 0].copy(),
        q_right=q[:, 1].copy(),
        valid=valid,
        reasons=reasons,
        residual=residual,
        residual_left=res[0],
        residual_right=res[1],
        length_error=length_error,
        active_limits=active,
        refined=refined,
        torso=torso,
        model=model,
        unreachable=over,
    )


@dataclass(frozen=True)
class FrameIK:
    """IK of one frame (:func:`solve_frame_ik`).

    Attributes:
        q: Joint angles [q_l; q_r] (8,) [rad]; NaN when invalid.
        valid: True where the frame was solved within the tolerances.
        reason: Why the frame is invalid ('' when valid), as :attr:`IKResult.reasons`.
        torso: The frame's torso frame (origin (3,), rotation (3, 3)).
    """

    q: np.ndarray
    valid: bool
    reason: str
    torso: TorsoFrame


_LO, _HI = arm.JOINT_LIMITS[:, 0].tolist(), arm.JOINT_LIMITS[:, 1].tolist()
_MARGIN = 1e-8  # distance from any threshold below which the one-frame path defers to solve_ik


def solve_frame_ik(
    markers: dict[str, np.ndarray],
    model: HumanModel,
    up: np.ndarray = WORLD_UP,
    length_tolerance: float = DEFAULT_LENGTH_TOLERANCE,
    max_residual: float | None = MAX_IK_RESIDUAL,
) -> FrameIK:
    """:func:`solve_ik` of one frame (``markers``: name -> world position (3,) [m]).

    The same equations for a frame solved exactly by the closed form (all markers finite,
    lengths within the tolerance, one branch inside the joint limits, no degenerate
    direction), in scalar arithmetic: the angles agree with :func:`solve_ik`'s to rounding
    (tests/test_ik.py checks 1e-12 rad on the shared recording). Its residual is rounding,
    so the residual test passes. Every other frame, and any frame within 1e-8 of a
    threshold (a limit, a tolerance, a degenerate direction), goes through :func:`solve_ik`
    itself, so the reasons, the refinement and the flags are the one implementation's.
    """
    fast = _closed_form_frame(markers, model, up, length_tolerance, max_residual)
    if fast is not None:
        return fast
    recording = Recording(np.zeros(1), {m: np.asarray(markers[m])[None] for m in markers}, "frame")
    ik = solve_ik(recording, model, length_tolerance, up, max_residual)
    q = np.concatenate([ik.q_left[0], ik.q_right[0]])
    return FrameIK(
        q, bool(ik.valid[0]), ik.reasons[0], TorsoFrame(ik.torso.origin[0], ik.torso.rotation[0])
    )


def _closed_form_frame(
    markers: dict[str, np.ndarray],
    model: HumanModel,
    up: np.ndarray,
    length_tolerance: float,
    max_residual: float | None,
) -> FrameIK | None:
    """The scalar closed form of :func:`solve_frame_ik`, or None where it defers."""
    if max_residual is not None and not max_residual >= 1e-9:
        return None
    try:
        pts = {s: [markers[f"{s}_{j}"].tolist() for j in _ARM_JOINTS] for s in arm.SIDES}
        ux, uy, uz = np.asarray(up, dtype=float).tolist()
    except (KeyError, AttributeError, ValueError):
        return None
    if not all(math.isfinite(c) for s in arm.SIDES for p in pts[s] for c in p):
        return None
    n_up = math.sqrt(ux * ux + uy * uy + uz * uz)
    if not (math.isfinite(n_up) and n_up >= 1e-9):
        return None
    z = (ux / n_up, uy / n_up, uz / n_up)
    ls, rs = pts["left"][0], pts["right"][0]
    a = [ls[i] - rs[i] for i in range(3)]
    az = a[0] * z[0] + a[1] * z[1] + a[2] * z[2]
    ah = [a[i] - az * z[i] for i in range(3)]
    width = math.sqrt(ah[0] * ah[0] + ah[1] * ah[1] + ah[2] * ah[2])
    if width <= 1e-3 + _MARGIN:
        return None
    y = (ah[0] / width, ah[1] / width, ah[2] / width)
    x = (y[1] * z[2] - y[2] * z[1], y[2] * z[0] - y[0] * z[2], y[0] * z[1] - y[1] * z[0])
    q = []
    for s in arm.SIDES:
        geom = model.arm(s)
        sh, el, wr = pts[s]
        segs = [[el[i] - sh[i] for i in range(3)], [wr[i] - el[i] for i in range(3)]]
        for seg, ref in zip(segs, (geom.upper_arm, geom.forearm), strict=True):
            length = math.sqrt(seg[0] * seg[0] + seg[1] * seg[1] + seg[2] * seg[2])
            if length < 1e-3 + _MARGIN or abs(length - ref) / ref > length_tolerance - _MARGIN:
                return None
        # torso frame (rows x, y, z of the rotation's transpose), then the arm frame
        fr = geom.frame.tolist()
        arm_vecs = []
        for seg in segs:
            t = [b[0] * seg[0] + b[1] * seg[1] + b[2] * seg[2] for b in (x, y, z)]
            arm_vecs.append([t[0] * fr[0][j] + t[1] * fr[1][j] + t[2] * fr[2][j] for j in range(3)])
        q_arm = _closed_form_arm(*arm_vecs)
        if q_arm is None:
            return None
        q += q_arm
    rotation = np.array([[x[i], y[i], z[i]] for i in range(3)])
    origin = np.array([0.5 * (ls[i] + rs[i]) for i in range(3)])
    return FrameIK(np.array(q), True, "", TorsoFrame(origin, rotation))


def _closed_form_arm(upper: list[float], fore: list[float]) -> list[float] | None:
    """:func:`closed_form_candidates` and the branch choice of :func:`solve_arms` for one arm
    (arm-frame shoulder-to-elbow and elbow-to-wrist vectors), or None where it defers."""
    nu = math.sqrt(upper[0] ** 2 + upper[1] ** 2 + upper[2] ** 2)
    nf = math.sqrt(fore[0] ** 2 + fore[1] ** 2 + fore[2] ** 2)
    u = [c / nu for c in upper]
    f = [c / nf for c in fore]
    if math.hypot(u[0], u[2]) < _DEGENERATE + _MARGIN:
        return None
    q2a = math.asin(min(1.0, max(-1.0, u[1])))
    q1a = math.atan2(-u[0], -u[2])
    branches = []
    for q1, q2 in ((q1a, q2a), (_wrap1(q1a + math.pi), _wrap1(math.pi - q2a))):
        c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
        # v = (R1 R2)^T f, R1 about y by q1, R2 about x by q2
        vx = c1 * f[0] - s1 * f[2]
        vy = s1 * s2 * f[0] + c2 * f[1] + c1 * s2 * f[2]
        vz = s1 * c2 * f[0] - s2 * f[1] + c1 * c2 * f[2]
        if math.hypot(vx, vy) < _DEGENERATE + _MARGIN:
            return None
        cand = [q1, q2, math.atan2(-vx, vy), math.asin(min(1.0, max(-1.0, vz)))]
        inside = True
        for v, lo, hi in zip(cand, _LO, _HI, strict=True):
            if abs(v - lo) < _MARGIN or abs(v - hi) < _MARGIN:
                return None  # at a limit: the vectorised path decides
            inside &= lo < v < hi
        branches.append((cand, inside))
    for cand, inside in branches:  # the first branch inside the limits, as argmin
        if inside:
            return cand
    return None  # both outside: the bounded refinement


def _wrap1(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))
