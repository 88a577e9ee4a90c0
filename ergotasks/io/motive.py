"""Read an OptiTrack Motive CSV export into a :class:`PointSet`.

The layout (Motive's "Data Export: CSV" with its header on; an occluded sample is an empty
cell):

.. code-block:: text

    Format Version,1.23,Take Name,carry,...,Export Frame Rate,120,...,Length Units,Meters,...

    ,Type,Bone,Bone,Bone,...,Marker,Marker,Marker
    ,Name,Skeleton:LUArm,Skeleton:LUArm,Skeleton:LUArm,...,Skeleton:LShoulderTop,...
    ,ID,1,1,1,...
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,...
    0,0.000000,...

Every ``Position`` X/Y/Z triple becomes a point named by its ``Name`` cell: markers, skeleton
bones (a bone's position is its joint at the proximal end: ``LUArm`` the shoulder, ``LFArm``
the elbow, ``LHand`` the wrist) and rigid bodies. A marker constraint (``Rigid Body Marker``,
``Bone Marker``: where Motive expects the marker, filled in during occlusion) is used only
where no physical ``Marker`` column has its name, so an occluded marker stays missing.

``Length Units`` gives the unit (metres when the field is absent, Motive's default); times are
the ``Time (Seconds)`` column. Motive's axes are y up; an export with a custom axis convention
is recognised when its skeleton is in the file (the axis from ``Hip`` to ``Head`` is taken as
the vertical), otherwise y up is assumed.

Source: OptiTrack, Motive documentation, "Data Export: CSV" (header, marker constraints,
occlusion), https://docs.optitrack.com/motive/data-export/data-export-csv; "Data Export: C3D"
(Motive uses a y-up right-handed system).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ergotasks.exceptions import RecordingError
from ergotasks.io.points import PointSet
from ergotasks.io.recording import check_file, numeric_table, read_csv_rows

__all__ = ["is_motive_csv", "read_motive_csv", "vertical_axis"]

_UNITS = {"meters": "m", "metres": "m", "centimeters": "cm", "centimetres": "cm"}
_UNITS |= {"millimeters": "mm", "millimetres": "mm", "m": "m", "cm": "cm", "mm": "mm"}
#: Column types that are marker constraints (Motive's expected marker positions).
_CONSTRAINTS = ("rigid body marker", "bone marker", "trained markerset marker")
#: Rows searched for the ``Frame,Time`` row.
_HEADER_ROWS = 12


def is_motive_csv(path: Path) -> bool:
    """Whether the file's first line is a Motive header (``Format Version,...``)."""
    try:
        with path.open("rb") as fh:
            head = fh.read(64)
    except OSError:
        return False
    return head.removeprefix(b"\xef\xbb\xbf").lstrip().startswith(b"Format Version")


def read_motive_csv(path: str | Path) -> PointSet:
    """Every labelled position of a Motive CSV export, in its ``Length Units`` and axes.

    Raises:
        RecordingError: the file is missing or not UTF-8 text, the ``Name`` row or the
            ``Frame,Time (Seconds)`` row is missing (an export without its header names no
            marker), the unit is unknown, a time is not a number, or there is no data row.
    """
    path = Path(path)
    check_file(path)
    rows = read_csv_rows(path)
    info = _info(rows[0]) if rows else {}
    frame_row = next(
        (
            i
            for i, r in enumerate(rows[:_HEADER_ROWS])
            if len(r) > 1 and r[0].strip() == "Frame" and r[1].strip().startswith("Time")
        ),
        None,
    )
    if frame_row is None:
        raise RecordingError(
            f"{path}: no 'Frame,Time (Seconds),...' row in the first {_HEADER_ROWS} lines: "
            "expected a Motive CSV export with its header (Export: Header information on)"
        )
    labelled = {r[1].strip(): r for r in rows[:frame_row] if len(r) > 1 and r[1].strip()}
    if "Name" not in labelled:
        raise RecordingError(
            f"{path}: no ',Name,...' row above line {frame_row + 1}: the export names no "
            "marker (export it with Header information on)"
        )
    names, types = labelled["Name"], labelled.get("Type", [])
    kinds, axes = rows[frame_row - 1], rows[frame_row]
    columns = _position_columns(names, types, kinds, axes)
    body = [r for r in rows[frame_row + 1 :] if any(c.strip() for c in r)]
    if not body:
        raise RecordingError(f"{path}: no data rows after the header (line {frame_row + 1})")
    data = numeric_table(body, max(len(axes), max(len(r) for r in body)))
    time = data[:, 1]
    if not np.all(np.isfinite(time)):
        bad = int(np.flatnonzero(~np.isfinite(time))[0])
        raise RecordingError(
            f"{path}: line {frame_row + 2 + bad}: time {body[bad][1]!r} is not a number"
        )
    points = {name: data[:, cols] for name, cols in columns.items()}
    unit_text = info.get("Length Units")
    if unit_text is not None and unit_text.strip().lower() not in _UNITS:
        raise RecordingError(
            f"{path}: Length Units {unit_text!r} is not one of Meters, Centimeters, Millimeters"
        )
    units = _UNITS[unit_text.strip().lower()] if unit_text is not None else None
    return PointSet(
        time,
        points,
        str(path),
        units=units,
        units_origin="the Length Units field" if units else "",
        default_units="m",
        up=vertical_axis(points),
    )


def _info(row: list[str]) -> dict[str, str]:
    """The first line's ``key,value,key,value,...`` pairs."""
    cells = [c.strip() for c in row]
    return {cells[k]: cells[k + 1] for k in range(0, len(cells) - 1, 2) if cells[k]}


def _position_columns(names, types, kinds, axes) -> dict[str, list[int]]:
    """Name -> its (x, y, z) column indices, physical markers before constraints."""
    found: dict[str, tuple[bool, list[int]]] = {}
    for k in range(2, len(axes) - 2):
        if _cell(kinds, k).lower() != "position" or _cell(axes, k).upper() != "X":
            continue
        name = _cell(names, k)
        same = all(_cell(names, k + d) == name for d in (1, 2))
        if not name or not same or [_cell(axes, k + d).upper() for d in (1, 2)] != ["Y", "Z"]:
            continue
        constraint = _cell(types, k).lower() in _CONSTRAINTS
        if name not in found or (found[name][0] and not constraint):
            found[name] = (constraint, [k, k + 1, k + 2])
    return {name: cols for name, (_, cols) in found.items()}


def _cell(row: list[str], k: int) -> str:
    return row[k].strip() if k < len(row) else ""


def vertical_axis(points: dict[str, np.ndarray]) -> str:
    """``y`` (Motive's convention), or the axis from the skeleton's Hip to its Head."""
    by_key = {name.rsplit(":", 1)[-1].lower(): p for name, p in points.items()}
    if "hip" not in by_key or "head" not in by_key:
        return "y"
    d = np.nanmean(by_key["head"] - by_key["hip"], axis=0)
    if not np.all(np.isfinite(d)):
        return "y"
    k = int(np.argmax(np.abs(d)))
    return ("-" if d[k] < 0 else "") + "xyz"[k]
