"""Marker recordings: joint-centre positions of both shoulders, elbows and wrists over time.

The CSV layout (that of ``../shared/data/cocarry_demo_subject1.csv``) is a header row and one
row per frame with the columns ``time_s`` [s] and ``{left,right}_{shoulder,elbow,wrist}_{x,y,z}``
[m], in any order; extra columns are ignored. Empty or non-numeric cells become NaN and are
reported per frame by the IK (never silently used).

Optional whole-body joints (``{name}_{x,y,z}`` [m] for each of :data:`EXTRA_MARKER_NAMES`, the
layout of ``../shared/data/cocarry_demo_subject1_fullbody.csv``) go to
:attr:`Recording.extra` when all three columns of a joint are present; the arm markers and
everything computed from them are unchanged by their presence.
"""

from __future__ import annotations

import csv
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ergotasks.exceptions import RecordingError

JOINTS = ("shoulder", "elbow", "wrist")
SIDES = ("left", "right")
MARKER_NAMES = tuple(f"{s}_{j}" for s in SIDES for j in JOINTS)
TIME_COLUMN = "time_s"
MARKER_COLUMNS = tuple(f"{m}_{a}" for m in MARKER_NAMES for a in "xyz")
EXTRA_MARKER_NAMES = ("pelvis", "spine", "neck", "head_top") + tuple(
    f"{s}_{j}" for s in SIDES for j in ("hip", "knee", "ankle")
)


@dataclass(frozen=True)
class Recording:
    """Joint-centre trajectories.

    Attributes:
        time: Frame times, shape (N,) [s].
        markers: ``"left_shoulder"`` ... ``"right_wrist"`` -> positions (N, 3) [m], world frame.
        source: Where the data came from (a file path or a description), used in messages.
        extra: Optional whole-body joints (any of :data:`EXTRA_MARKER_NAMES`) -> positions
            (N, 3) [m], same frame; empty for an arms-only recording.
    """

    time: np.ndarray
    markers: dict[str, np.ndarray]
    source: str = field(default="<memory>")
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        time = np.asarray(self.time, dtype=float).reshape(-1)
        missing = [m for m in MARKER_NAMES if m not in self.markers]
        if missing:
            raise RecordingError(f"{self.source}: missing markers {missing}")
        markers = {}
        for name in MARKER_NAMES:
            arr = np.asarray(self.markers[name], dtype=float)
            if arr.shape != (time.size, 3):
                raise RecordingError(
                    f"{self.source}: marker {name} has shape {arr.shape}, expected ({time.size}, 3)"
                )
            markers[name] = arr
        extra = {}
        for name, value in self.extra.items():
            arr = np.asarray(value, dtype=float)
            if name not in EXTRA_MARKER_NAMES or arr.shape != (time.size, 3):
                raise RecordingError(
                    f"{self.source}: extra joint {name!r} with shape {arr.shape}: expected one "
                    f"of {', '.join(EXTRA_MARKER_NAMES)} with shape ({time.size}, 3)"
                )
            extra[name] = arr
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "markers", markers)
        object.__setattr__(self, "extra", extra)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.time.size)

    def marker(self, side: str, joint: str) -> np.ndarray:
        """Positions (N, 3) [m] of one joint centre, e.g. ``marker("left", "elbow")``."""
        return self.markers[f"{side}_{joint}"]

    def frame(self, index: int) -> Recording:
        """A one-frame recording (frame ``index``)."""
        if not -self.n_frames <= index < self.n_frames:
            raise RecordingError(
                f"{self.source}: frame {index} out of range, "
                f"the recording has {self.n_frames} frames"
            )
        sl = slice(index, index + 1) if index != -1 else slice(-1, None)
        return Recording(
            self.time[sl],
            {k: v[sl] for k, v in self.markers.items()},
            f"{self.source}[{index}]",
            {k: v[sl] for k, v in self.extra.items()},
        )

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> Recording:
        """Copy with every marker mapped by p -> rotation @ p + translation."""
        rot = np.asarray(rotation, dtype=float)
        t = np.asarray(translation, dtype=float)
        return Recording(
            self.time.copy(),
            {k: v @ rot.T + t for k, v in self.markers.items()},
            f"{self.source} (transformed)",
            {k: v @ rot.T + t for k, v in self.extra.items()},
        )


def check_file(path: Path) -> None:
    """Raise a :class:`RecordingError` unless ``path`` is an existing regular file."""
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, expected a recording file")
    if not path.exists():
        raise RecordingError(f"{path}: recording file not found")
    if not path.is_file():
        raise RecordingError(f"{path}: not a regular file, expected a recording file")


def time_warnings(recording: Recording) -> list[str]:
    """Warnings about the time stamps: the first data row (1-based) that repeats the previous
    time and the first that goes back in time. Empty when times strictly increase."""
    t = recording.time
    if t.size < 2:
        return []
    dt = np.diff(t)
    out = []
    dup = np.flatnonzero(dt == 0)
    if dup.size:
        i = int(dup[0]) + 1
        out.append(
            f"{recording.source}: duplicate time_s {t[i]:g} s on data row {i + 1} "
            f"({dup.size} repeated time stamps in all)"
        )
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0]) + 1
        out.append(
            f"{recording.source}: time_s goes back from {t[i - 1]:g} s to {t[i]:g} s on data row "
            f"{i + 1} ({back.size} backward steps in all): frames are used in file order"
        )
    return out


def _read_regular(path: Path) -> Recording | None:
    """The fast path of :func:`read_csv` (numpy's C parser) for a regular file: the required
    header and every cell of the required columns a number. None for anything else; the
    general reader then gives the same result or the error message."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            header = [h.strip() for h in next(csv.reader([fh.readline()]), [])]
        required = (TIME_COLUMN, *MARKER_COLUMNS)
        if any(header.count(c) != 1 for c in required):
            return None
        extra_names = [  # as _read_extra: all three columns present, the first of each
            m for m in EXTRA_MARKER_NAMES if all(f"{m}_{a}" in header for a in "xyz")
        ]
        extra_columns = [f"{m}_{a}" for m in extra_names for a in "xyz"]
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            data = np.loadtxt(
                path,
                delimiter=",",
                skiprows=1,
                usecols=[header.index(c) for c in (*required, *extra_columns)],
                comments=None,
                encoding="utf-8-sig",
                ndmin=2,
                dtype=float,
            )
    except (OSError, ValueError, UnicodeError, csv.Error, Warning):
        return None
    if data.shape[0] == 0 or not np.all(np.isfinite(data[:, 0])):
        return None
    markers = {name: data[:, 1 + 3 * m : 4 + 3 * m] for m, name in enumerate(MARKER_NAMES)}
    k = len(required)
    extra = {m: data[:, k + 3 * i : k + 3 * i + 3] for i, m in enumerate(extra_names)}
    return Recording(data[:, 0], markers, str(path), extra)


def read_csv_rows(path: Path) -> list[list[str]]:
    """The rows of a UTF-8 CSV file (a BOM ignored); RecordingError naming the file when it is
    not UTF-8 text or cannot be read."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise RecordingError(
            f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
            "expected a UTF-8 CSV recording"
        ) from None
    except (OSError, csv.Error) as exc:
        raise RecordingError(f"{path}: cannot read recording ({exc})") from exc
    return rows


def read_csv(path: str | Path) -> Recording:
    """Read a marker recording CSV (layout in the module docstring).

    Raises:
        RecordingError: the file is missing or unreadable, the header lacks required columns
            (all of them are named), or there is no data row.
    """
    path = Path(path)
    check_file(path)
    fast = _read_regular(path)
    if fast is not None:
        return fast
    rows = read_csv_rows(path)
    if not rows:
        raise RecordingError(f"{path}: empty file, expected a header row")
    header = [h.strip() for h in rows[0]]
    required = (TIME_COLUMN, *MARKER_COLUMNS)
    missing = [c for c in required if c not in header]
    if missing:
        raise RecordingError(
            f"{path}: malformed header, missing columns {', '.join(missing)} "
            f"(expected {TIME_COLUMN} and {{left,right}}_{{shoulder,elbow,wrist}}_{{x,y,z}})"
        )
    dup = sorted({c for c in required if header.count(c) > 1})
    if dup:
        raise RecordingError(f"{path}: duplicate columns {', '.join(dup)}")
    index = {c: header.index(c) for c in required}
    body = [r for r in rows[1:] if any(cell.strip() for cell in r)]
    if not body:
        raise RecordingError(f"{path}: no data rows after the header")
    data = numeric_table(body, len(header))[:, [index[c] for c in required]]  # bad cells NaN
    time = data[:, 0]
    if np.any(~np.isfinite(time)):
        bad = int(np.flatnonzero(~np.isfinite(time))[0])
        raise RecordingError(f"{path}: non-numeric time_s on data row {bad + 1}")
    markers = {name: data[:, 1 + 3 * m : 4 + 3 * m] for m, name in enumerate(MARKER_NAMES)}
    return Recording(time, markers, str(path), _read_extra(header, body))


def _read_extra(header: list[str], body: list[list[str]]) -> dict[str, np.ndarray]:
    """The optional whole-body joints whose three columns are all in ``header``
    (bad cells NaN)."""
    wanted = [n for n in EXTRA_MARKER_NAMES if all(f"{n}_{a}" in header for a in "xyz")]
    if not wanted:
        return {}
    table = numeric_table(body, len(header))
    return {n: table[:, [header.index(f"{n}_{a}") for a in "xyz"]] for n in wanted}


def numeric_table(rows: list[list[str]], width: int) -> np.ndarray:
    """``rows`` of text cells as a (len(rows), width) float array: a cell that is empty,
    missing or not a number is NaN (cells beyond ``width`` are ignored)."""
    padded = [r if len(r) == width else (r + [""] * width)[:width] for r in rows]
    try:
        return np.array(padded, dtype=float).reshape(len(rows), width)
    except ValueError:  # an empty or non-numeric cell somewhere: cell by cell
        return np.array([[_number(c) for c in r] for r in padded], dtype=float).reshape(
            len(rows), width
        )


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return np.nan


def write_csv(recording: Recording, path: str | Path) -> Path:
    """Write ``recording`` in the CSV layout :func:`read_csv` reads."""
    path = Path(path)
    extra = [m for m in EXTRA_MARKER_NAMES if m in recording.extra]
    cols = [recording.time[:, None]] + [recording.markers[m] for m in MARKER_NAMES]
    table = np.hstack(cols + [recording.extra[m] for m in extra])
    header = ",".join((TIME_COLUMN, *MARKER_COLUMNS, *(f"{m}_{a}" for m in extra for a in "xyz")))
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.12g")
    return path


#: Length units a recording can be given in, and their size in metres.
UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
#: The recording file suffixes :func:`read_recording` reads.
RECORDING_SUFFIXES = (".csv", ".c3d", ".trc", ".bvh")


def read_recording(
    path: str | Path,
    units: str | None = None,
    *,
    markers: str | Path | Mapping[str, Any] | None = None,
    up: np.ndarray | None = None,
    on_message: Callable[[str], None] | None = None,
    fmt: str | None = None,
) -> Recording:
    """A recording in metres, z up, from any file :data:`RECORDING_SUFFIXES` names: the
    recording of :func:`ergotasks.io.markers.read_marked` (the one reader pipeline; see it
    for ``units``, ``markers``, ``up``, ``on_message`` and ``fmt``).

    Raises:
        RecordingError: unknown unit, missing labels, or the reader's errors.
    """
    from ergotasks.io.markers import read_marked

    return read_marked(path, units, markers, up, on_message, fmt).recording
