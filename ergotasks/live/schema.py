"""Message schemas of ``ergotasks stream`` and ``ergotasks live`` (ZeroMQ, one JSON object
per message, UTF-8).

Marker frame (``stream`` -> ``live``; any capture-system bridge sends the same)::

    {"schema": "ergotasks.markers/1",
     "frame": 17,                      # frame number, int >= 0, increasing
     "time_s": 0.141667,               # capture time stamp [s] (the recording's time_s)
     "sent_unix_s": 1797456000.123,    # sender's wall clock at sending [s] (information)
     "units": "m",                     # "m" or "mm" (positions are scaled to metres)
     "up": [0, 0, 1],                  # world vertical of the capture frame
     "markers": {"left_shoulder": [x, y, z], ..., "right_wrist": [x, y, z]}}

The six joint centres of :data:`ergotasks.io.recording.MARKER_NAMES` are required. A marker
the capture system lost is ``null`` (or has a non-finite coordinate): the frame is then
*invalid* and ``live`` keeps the last good posture. End of stream (optional; ``live`` stops
on it): ``{"schema": "ergotasks.markers/1", "end": true, "frames": N}``.

Targets (``live --publish``; one per handled frame)::

    {"schema": "ergotasks.targets/1",
     "frame": 17, "time_s": 0.141667,
     "status": "ok" | "held",          # held: invalid markers, the last good posture repeated
     "reason": "",                      # why the frame was held
     "q_opt": {"left": [q1..q4], "right": [q1..q4]},   # optimised angles [rad]
     "score_init": 2.7, "score_opt": 1.9,               # worst-arm score (variant named)
     "variant": "linear",
     "wrists_opt": {"left": [x, y, z], "right": [x, y, z]},   # world frame [m]
     "object_pose": 4x4 | null, "ee_left": 4x4 | null, "ee_right": 4x4 | null,
     "latency_ms": 0.8}                 # receipt of the frame -> this message

(Robot targets are ``null`` without ``--scenario``.)
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ergotasks.io.recording import MARKER_NAMES

MARKERS_SCHEMA = "ergotasks.markers/1"
TARGETS_SCHEMA = "ergotasks.targets/1"
#: Length units a marker message may use, and their scale to metres.
UNITS = {"m": 1.0, "mm": 1e-3}


class MessageError(ValueError):
    """A malformed message; ``kind`` is a short category (counted and logged once each)."""

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f"{kind}: {detail}")
        self.kind = kind


@dataclass(frozen=True)
class MarkerFrame:
    """A decoded marker frame.

    Attributes:
        frame: Frame number.
        time_s: Capture time stamp [s].
        markers: ``MARKER_NAMES`` -> position (3,) [m] (NaN where the capture lost it).
        up: World vertical (3,).
        sent_unix_s: Sender's wall clock at sending [s] (NaN if not given).
    """

    frame: int
    time_s: float
    markers: dict[str, np.ndarray]
    up: np.ndarray
    sent_unix_s: float = math.nan

    @property
    def invalid_markers(self) -> list[str]:
        """Names of the markers that are missing or non-finite."""
        return [m for m in MARKER_NAMES if not all(map(math.isfinite, self.markers[m].tolist()))]


def encode_markers(
    frame: int,
    time_s: float,
    markers: dict[str, np.ndarray],
    *,
    sent_unix_s: float,
    units: str = "m",
    up: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> bytes:
    """One marker-frame message (non-finite positions are sent as ``null``)."""
    body = {
        "schema": MARKERS_SCHEMA,
        "frame": int(frame),
        "time_s": float(time_s),
        "sent_unix_s": float(sent_unix_s),
        "units": units,
        "up": [float(x) for x in up],
        "markers": {
            m: ([float(x) for x in markers[m]] if np.all(np.isfinite(markers[m])) else None)
            for m in MARKER_NAMES
        },
    }
    return json.dumps(body).encode()


def encode_end(frames: int) -> bytes:
    """The end-of-stream message."""
    return json.dumps({"schema": MARKERS_SCHEMA, "end": True, "frames": int(frames)}).encode()


def _vector(value: Any, name: str) -> np.ndarray:
    if value is None:
        return np.full(3, np.nan)
    if not (isinstance(value, list) and len(value) == 3):
        raise MessageError("bad marker", f"{name} must be [x, y, z] or null, got {value!r}")
    try:
        out = np.array([math.nan if v is None else float(v) for v in value])
    except (TypeError, ValueError):
        raise MessageError("bad marker", f"{name} has a non-numeric coordinate") from None
    return out


def decode_markers(data: bytes) -> MarkerFrame | None:
    """Decode a marker message; ``None`` for the end-of-stream message.

    Raises:
        MessageError: not JSON, another schema, a missing or malformed field (``kind`` says
            which).
    """
    try:
        body = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise MessageError("not JSON", "the message is not a UTF-8 JSON object") from None
    if not isinstance(body, dict):
        raise MessageError("not an object", f"expected a JSON object, got {type(body).__name__}")
    if body.get("schema") != MARKERS_SCHEMA:
        raise MessageError(
            "wrong schema", f"schema {body.get('schema')!r}, expected {MARKERS_SCHEMA!r}"
        )
    if body.get("end") is True:
        return None
    frame = body.get("frame")
    if not (isinstance(frame, int) and not isinstance(frame, bool) and frame >= 0):
        raise MessageError("bad frame", f"frame must be an integer >= 0, got {frame!r}")
    time_s = body.get("time_s")
    if not (isinstance(time_s, (int, float)) and not isinstance(time_s, bool)) or not math.isfinite(
        time_s
    ):
        raise MessageError("bad time_s", f"time_s must be a finite number, got {time_s!r}")
    units = body.get("units", "m")
    if units not in UNITS:
        raise MessageError("bad units", f"units {units!r}; valid: {', '.join(UNITS)}")
    up = _vector(body.get("up", [0.0, 0.0, 1.0]), "up")
    if not (np.all(np.isfinite(up)) and np.linalg.norm(up) > 0):
        raise MessageError("bad up", f"up must be a non-zero [x, y, z], got {body.get('up')!r}")
    markers = body.get("markers")
    if not isinstance(markers, dict):
        raise MessageError("no markers", "markers must be an object of joint centre -> [x, y, z]")
    missing = [m for m in MARKER_NAMES if m not in markers]
    if missing:
        raise MessageError("missing markers", f"markers lack {', '.join(missing)}")
    scale = UNITS[units]
    positions = {m: _vector(markers[m], m) for m in MARKER_NAMES}
    if scale != 1.0:
        positions = {m: scale * p for m, p in positions.items()}
    sent = body.get("sent_unix_s", math.nan)
    sent = (
        float(sent) if isinstance(sent, (int, float)) and not isinstance(sent, bool) else math.nan
    )
    return MarkerFrame(frame, float(time_s), positions, up / np.linalg.norm(up), sent)


def _list(value: np.ndarray | None) -> list | None:
    """Nested list of an array, NaN as ``null`` (JSON has no NaN)."""
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    out = arr.tolist()
    if arr.ndim in (1, 2):  # a finite sum: every entry is finite (else, or on overflow, below)
        total = sum(out) if arr.ndim == 1 else sum(map(sum, out))
        if math.isfinite(total):
            return out
    return np.where(np.isfinite(arr), arr, None).tolist()


def encode_targets(
    frame: MarkerFrame,
    *,
    status: str,
    reason: str,
    q_opt: np.ndarray,
    score_init: float,
    score_opt: float,
    variant: str,
    wrists_opt: np.ndarray,
    object_pose: np.ndarray | None,
    ee_left: np.ndarray | None,
    ee_right: np.ndarray | None,
    latency_ms: float,
) -> bytes:
    """One targets message (schema in the module docstring)."""

    def num(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    body = {
        "schema": TARGETS_SCHEMA,
        "frame": frame.frame,
        "time_s": frame.time_s,
        "status": status,
        "reason": reason,
        "q_opt": {"left": _list(q_opt[:4]), "right": _list(q_opt[4:])},
        "score_init": num(score_init),
        "score_opt": num(score_opt),
        "variant": variant,
        "wrists_opt": {"left": _list(wrists_opt[0]), "right": _list(wrists_opt[1])},
        "object_pose": _list(object_pose),
        "ee_left": _list(ee_left),
        "ee_right": _list(ee_right),
        "latency_ms": latency_ms,
    }
    return json.dumps(body).encode()
