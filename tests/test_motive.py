"""OptiTrack Motive CSV exports (ergotasks.io.motive): layout, units, axes, occlusion, errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from ergotasks.cli import main
from ergotasks.exceptions import RecordingError
from ergotasks.io.markers import read_marked
from ergotasks.io.motive import is_motive_csv, read_motive_csv
from ergotasks.io.recording import EXTRA_MARKER_NAMES, MARKER_NAMES, read_csv, write_csv
from ergotasks.io.synthetic import synthetic_cocarry

from .conftest import FULLBODY_CSV, require_shared

SCALE = {"Meters": 1.0, "Centimeters": 1e2, "Millimeters": 1e3}
#: Motive's y-up axes from ergotasks' z-up ones: (x, y, z) -> (x, z, -y).
TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
BONES = {"shoulder": "UArm", "elbow": "FArm", "wrist": "Hand"}


def motive_text(groups, time, units="Meters", header=True) -> str:
    """A Motive CSV: ``groups`` is a list of (type, name, kind, values (T, k)), k = 3 for a
    position (X, Y, Z), 4 for a rotation (X, Y, Z, W), 1 for a marker error or quality; a NaN
    value is written as an empty cell."""
    axes = {3: "XYZ", 4: "XYZW", 1: [""]}
    rows = [[] for _ in range(5)]
    for typ, name, kind, values in groups:
        for a in axes[values.shape[1]]:
            for row, cell in zip(rows, (typ, name, "1", kind, a), strict=True):
                row.append(cell)
    lines = []
    if header:
        lines += [
            "Format Version,1.23,Take Name,carry,Take Notes,,Capture Frame Rate,120.000000,"
            f"Export Frame Rate,120.000000,Rotation Type,Quaternion,Length Units,{units},"
            "Coordinate Space,Global",
            "",
        ]
    lines += [",Type," + ",".join(rows[0]), ",Name," + ",".join(rows[1])]
    lines += [",ID," + ",".join(rows[2]), ",," + ",".join(rows[3])]
    lines.append("Frame,Time (Seconds)," + ",".join(rows[4]))
    table = np.hstack([v for *_, v in groups])
    for f, t in enumerate(time):
        cells = ["" if not np.isfinite(x) else f"{x:.9f}" for x in table[f]]
        lines.append(f"{f},{t:.6f}," + ",".join(cells))
    return "\n".join(lines) + "\n"


def _skeleton(recording, units="Meters", up=TO_Y_UP, trunk=True, prefix="Skeleton 001:"):
    """The recording's arm joints as Motive bones (with Hip and Head below and above the
    shoulders when ``trunk``), in Motive's axes ``up`` and ``units``."""
    k = SCALE[units]
    world = {
        f"{s[0].upper()}{BONES[j]}": recording.markers[f"{s}_{j}"]
        for s in ("left", "right")
        for j in BONES
    }
    if trunk:
        mid = 0.5 * (recording.markers["left_shoulder"] + recording.markers["right_shoulder"])
        world["Hip"] = mid - [0.0, 0.0, 0.5]
        world["Head"] = mid + [0.0, 0.0, 0.25]
    groups = []
    for name, p in world.items():
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(p), 1))
        groups.append(("Bone", prefix + name, "Rotation", quat))
        groups.append(("Bone", prefix + name, "Position", k * p @ up.T))
        groups.append(("Bone", prefix + name, "Mean Marker Error", np.zeros((len(p), 1))))
    return groups


@pytest.fixture(scope="module")
def lift():
    rec, _, _ = synthetic_cocarry(duration=1.0)
    return rec


def _write(tmp_path: Path, text: str, name="take.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("units", ["Meters", "Millimeters"])
@pytest.mark.parametrize("trunk", [True, False])
def test_skeleton_bones_are_the_joint_centres(tmp_path, lift, units, trunk):
    path = _write(tmp_path, motive_text(_skeleton(lift, units, trunk=trunk), lift.time, units))
    assert is_motive_csv(path)
    messages = []
    marked = read_marked(path, on_message=messages.append)
    assert marked.report.marker_set == "motive"
    for j in MARKER_NAMES:
        np.testing.assert_allclose(marked.recording.markers[j], lift.markers[j], atol=1e-8)
    np.testing.assert_allclose(marked.recording.time, lift.time, atol=1e-6)
    assert any("y up (the Motive convention) turned to z up" in m for m in messages)


def test_a_z_up_export_is_recognised_from_the_skeleton(tmp_path, lift):
    path = _write(tmp_path, motive_text(_skeleton(lift, up=np.eye(3)), lift.time))
    assert read_motive_csv(path).up == "z"
    marked = read_marked(path)
    np.testing.assert_allclose(marked.recording.markers["left_wrist"], lift.markers["left_wrist"])


def test_physical_markers_before_constraints_and_occlusion_stays_missing(tmp_path):
    t = np.arange(4) / 120.0
    physical = np.arange(12.0).reshape(4, 3)
    physical[2] = np.nan  # occluded
    constraint = physical + 100.0
    constraint[2] = [7.0, 7.0, 7.0]  # Motive's expected position during the occlusion
    groups = [
        ("Rigid Body", "Box", "Rotation", np.zeros((4, 4))),
        ("Rigid Body", "Box", "Position", np.ones((4, 3))),
        ("Rigid Body Marker", "Box:Marker1", "Position", constraint),
        ("Rigid Body Marker", "Box:Marker1", "Marker Quality", np.ones((4, 1))),
        ("Marker", "Box:Marker1", "Position", physical),
        ("Bone Marker", "Skeleton:LShoulderTop", "Position", constraint),
    ]
    points = read_motive_csv(_write(tmp_path, motive_text(groups, t)))
    assert set(points.points) == {"Box", "Box:Marker1", "Skeleton:LShoulderTop"}
    np.testing.assert_array_equal(points.points["Box:Marker1"], physical)
    np.testing.assert_array_equal(points.points["Skeleton:LShoulderTop"], constraint)
    np.testing.assert_array_equal(points.points["Box"], np.ones((4, 3)))
    assert (points.units, points.up) == ("m", "y")


def test_unknown_labels_name_the_sets_not_the_csv_columns(tmp_path):
    t = np.arange(3) / 120.0
    groups = [("Marker", "Sub:WaistLFront", "Position", np.zeros((3, 3)))]
    with pytest.raises(RecordingError, match="Motive bones LUArm") as err:
        read_marked(_write(tmp_path, motive_text(groups, t)))
    assert "Sub:WaistLFront" in str(err.value)
    assert "time_s" not in str(err.value)


def _bad_header(text: str) -> str:
    return text.replace("Length Units,Meters", "Length Units,Furlongs")


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda s: s.replace("Frame,Time (Seconds)", "Frame,Seconds"), "no 'Frame,Time"),
        (lambda s: s.replace(",Name,", ",Label,"), r"no ',Name,\.\.\.' row"),
        (_bad_header, "Length Units 'Furlongs' is not one of"),
        (lambda s: s.replace("\n1,0.008333,", "\n1,soon,"), "line 9: time 'soon'"),
        (lambda s: s.split("\nFrame,")[0] + "\nFrame,Time (Seconds),X,Y,Z\n", "no data rows"),
    ],
)
def test_bad_files_name_the_problem(tmp_path, edit, match):
    t = np.arange(3) / 120.0
    text = motive_text([("Marker", "A", "Position", np.zeros((3, 3)))], t)
    with pytest.raises(RecordingError, match=match):
        read_motive_csv(_write(tmp_path, edit(text)))


def test_assess_reads_a_motive_take(tmp_path, lift, capsys):
    path = _write(tmp_path, motive_text(_skeleton(lift, "Millimeters"), lift.time, "Millimeters"))
    out = tmp_path / "out"
    assert main(["assess", str(path), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["markers"]["set"] == "motive"
    assert summary["frames"] == len(lift.time)
    notes = summary["markers"]["notes"]
    assert any("whole-body joints not used, the arms only: missing spine <- Ab" in n for n in notes)
    bad = _write(tmp_path, _bad_header(motive_text(_skeleton(lift), lift.time)), "bad.csv")
    capsys.readouterr()
    assert main(["assess", str(bad), "--out", str(tmp_path / "out2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.csv: Length Units 'Furlongs'" in err[0]


#: Motive's bone (or marker, for HeadTop) for each whole-body joint of the shared recording.
TRUNK_BONES = {"pelvis": "Hip", "spine": "Ab", "neck": "Head", "head_top": "HeadTop"}
LEG_BONES = {"hip": "Thigh", "knee": "Shin", "ankle": "Foot"}


def test_a_whole_skeleton_gives_the_whole_body(tmp_path):
    rec = read_csv(require_shared(FULLBODY_CSV))
    rec = type(rec)(
        rec.time[:60],
        {k: v[:60] for k, v in rec.markers.items()},
        rec.source,
        {k: v[:60] for k, v in rec.extra.items()},
    )
    groups = _skeleton(rec, trunk=False)
    world = {TRUNK_BONES[j]: rec.extra[j] for j in TRUNK_BONES}
    world |= {
        f"{s[0].upper()}{LEG_BONES[j]}": rec.extra[f"{s}_{j}"]
        for s in ("left", "right")
        for j in LEG_BONES
    }
    for name, p in world.items():
        typ = "Marker" if name == "HeadTop" else "Bone"
        groups.append((typ, f"Skeleton 001:{name}", "Position", p @ TO_Y_UP.T))
    take = _write(tmp_path, motive_text(groups, rec.time))
    marked = read_marked(take)
    assert set(marked.recording.extra) == set(EXTRA_MARKER_NAMES)
    for j in EXTRA_MARKER_NAMES:
        np.testing.assert_allclose(marked.recording.extra[j], rec.extra[j], atol=1e-8)
    assert not any("whole-body" in n for n in marked.report.notes)
    write_csv(rec, tmp_path / "same.csv")
    frames = {}
    for path in (take, tmp_path / "same.csv"):
        assert main(["assess", str(path), "--out", str(tmp_path / path.stem)]) == 0
        with (tmp_path / path.stem / "frames.csv").open() as fh:
            frames[path.stem] = list(csv.DictReader(fh))
    for col in ("trunk_flexion_deg", "neck_flexion_deg", "knee_flexion_deg", "reba_score"):
        a = [float(r[col]) for r in frames["take"]]
        b = [float(r[col]) for r in frames["same"]]
        np.testing.assert_allclose(a, b, atol=1e-6, err_msg=col)
