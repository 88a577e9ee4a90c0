"""BVH reading (ergotasks.io.bvh): forward kinematics, conventions, bad files, assess and run."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import yaml

from ergotasks.exceptions import RecordingError
from ergotasks.io.bvh import read_bvh
from ergotasks.io.markers import apply_marker_set, detect
from ergotasks.io.points import PointSet
from ergotasks.io.recording import MARKER_NAMES, read_csv, read_recording, write_csv
from tests.bvh_export import write_bvh
from tests.conftest import FULLBODY_CSV, WHOLEBODY_ANGLE_COLUMNS, require_shared

FULLBODY = FULLBODY_CSV
ANGLES = [f"q_{s}{i}" for s in "lr" for i in (1, 2, 3, 4)]
WHOLE_BODY = WHOLEBODY_ANGLE_COLUMNS


def _frames(path: Path, keys: list[str]) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in keys}


def _chain(channels: str, values: str, offset: str = "0 10 0") -> str:
    return f"""HIERARCHY
ROOT Root
{{
  OFFSET 1 2 3
  CHANNELS {len(channels.split())} {channels}
  JOINT Child
  {{
    OFFSET {offset}
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {{
      OFFSET 0 0 5
    }}
  }}
}}
MOTION
Frames: 1
Frame Time: 0.01
{values} 0 0 0
"""


@pytest.mark.parametrize(
    ("channels", "values", "child"),
    [
        # Rz(90) Rx(90) (0, 10, 0): Rx turns it to (0, 0, 10), Rz leaves that.
        ("Zrotation Xrotation", "90 90", (1, 2, 13)),
        # Rx(90) Rz(90) (0, 10, 0): Rz turns it to (-10, 0, 0), Rx leaves that.
        ("Xrotation Zrotation", "90 90", (-9, 2, 3)),
        # position channels add to the OFFSET
        ("Xposition Yposition Zposition Yrotation", "0.5 -1 2 0", (1.5, 11, 5)),
    ],
)
def test_forward_kinematics_in_the_file_channel_order(
    tmp_path: Path, channels: str, values: str, child: tuple
) -> None:
    path = tmp_path / "chain.bvh"
    path.write_text(_chain(channels, values))
    pts = read_bvh(path)
    assert pts.labels == ["Root", "Child", "Child_End"]
    np.testing.assert_allclose(pts.points["Child"][0], child, atol=1e-12)
    assert pts.up == "y" and pts.units is None and pts.default_units == "auto"
    np.testing.assert_allclose(pts.time, [0.0])


def test_end_site_follows_the_child_rotation(tmp_path: Path) -> None:
    path = tmp_path / "chain.bvh"
    path.write_text(_chain("Zrotation", "0", offset="0 10 0").replace("\n0 0 0 0", "\n0 0 90 0"))
    # child Zrotation 0, Xrotation 90: its End Site (0, 0, 5) turns to (0, -5, 0)
    np.testing.assert_allclose(read_bvh(path).points["Child_End"][0], (1, 7, 3), atol=1e-12)


def _bvh_of_shared(tmp_path: Path, step: int = 10) -> tuple[Path, Path, float]:
    full = read_csv(require_shared(FULLBODY))
    sub = type(full)(  # every `step`-th frame
        full.time[::step],
        {k: v[::step] for k, v in full.markers.items()},
        full.source,
        {k: v[::step] for k, v in full.extra.items()},
    )
    path, dev = write_bvh(sub, tmp_path / "shared.bvh", step / 120.0)
    return path, write_csv(sub, tmp_path / "shared.csv"), dev


def test_shared_recording_as_bvh_gives_the_csv_angles(tmp_path: Path, capsys) -> None:
    """Done-when: the shared motion exported as BVH (Y up, centimetres, ZXY channels, the
    common joint names) gives the CSV's joint angles to 1e-4 rad in ``assess``."""
    from ergotasks.cli import main

    bvh, csv_path, dev = _bvh_of_shared(tmp_path)
    assert dev < 1e-5  # the skeleton reproduces the recording (its 1e-6 m rounding)
    text = bvh.read_text()
    assert "CHANNELS 3 Zrotation Xrotation Yrotation" in text and "JOINT LeftForeArm" in text
    assert main(["assess", str(bvh), "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "units cm from segment lengths" in err
    assert "y up (the BVH convention) turned to z up" in err
    assert main(["assess", str(csv_path), "--out", str(tmp_path / "c")]) == 0
    a = _frames(tmp_path / "b" / "frames.csv", ANGLES + WHOLE_BODY)
    b = _frames(tmp_path / "c" / "frames.csv", ANGLES + WHOLE_BODY)
    for key in ANGLES:
        np.testing.assert_allclose(a[key], b[key], atol=1e-4, err_msg=key)
    for key in WHOLE_BODY:  # degrees: the same 1e-4 rad
        np.testing.assert_allclose(a[key], b[key], atol=np.degrees(1e-4), err_msg=key)


def test_up_y_keeps_the_file_axes(tmp_path: Path) -> None:
    from ergotasks.cli import main

    bvh, _, _ = _bvh_of_shared(tmp_path, step=60)
    turned = read_recording(bvh)
    own = read_recording(bvh, up=np.array([0.0, 1.0, 0.0]))
    # the file's y axis is the turned recording's z axis
    np.testing.assert_allclose(own.markers["left_wrist"][:, 1], turned.markers["left_wrist"][:, 2])
    assert main(["assess", str(bvh), "--out", str(tmp_path / "t")]) == 0
    assert main(["assess", str(bvh), "--out", str(tmp_path / "y"), "--up", "y"]) == 0
    a, b = (_frames(tmp_path / d / "frames.csv", ANGLES) for d in "ty")
    for key in ANGLES:
        np.testing.assert_allclose(a[key], b[key], atol=1e-9, err_msg=key)


def test_units_option_overrides_the_detection(tmp_path: Path) -> None:
    bvh, _, _ = _bvh_of_shared(tmp_path, step=60)
    cm = read_recording(bvh)
    as_mm = read_recording(bvh, units="mm")
    np.testing.assert_allclose(10.0 * as_mm.markers["left_elbow"], cm.markers["left_elbow"])


def test_run_scenario_reads_a_bvh_like_its_csv(tmp_path: Path) -> None:
    from ergotasks.scenario import load, resolve_subject

    bvh, csv_path, _ = _bvh_of_shared(tmp_path, step=60)
    subjects = {}
    for path in (bvh, csv_path):
        scen = tmp_path / f"{path.suffix[1:]}.yaml"
        scen.write_text(
            yaml.safe_dump(
                {
                    "subject": {"recording": {"file": path.name, "frame": 3}},
                    "object": {"shape": "box", "size": [0.4, 0.3, 0.2], "mass": 2.0},
                }
            )
        )
        subjects[path.suffix] = resolve_subject(load(scen))
    b, c = subjects[".bvh"], subjects[".csv"]
    np.testing.assert_allclose(b.q, c.q, atol=1e-4)
    assert any("units cm from segment lengths" in n for n in b.notes)
    assert c.notes == ()


def test_common_names_with_a_prefix_are_mapped() -> None:
    names = ["Hips", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm"]
    labels = [f"mixamorig:{n}" for n in names[:-1]] + ["mixamorig_RightForeArm", "RightHand", "x"]
    pts = PointSet(np.arange(2.0), {lb: np.zeros((2, 3)) for lb in labels}, "f.bvh")
    marked = apply_marker_set(pts)  # the bvh set, detected
    assert marked.report.marker_set == "bvh"
    assert marked.report.joints["left_shoulder"]["labels"] == ["LeftArm"]
    assert set(marked.recording.extra) == {"pelvis"}
    # a file labelled with the project's own names keeps them
    own = PointSet(pts.time, {**pts.points, **{j: np.ones((2, 3)) for j in MARKER_NAMES}}, "f")
    assert detect(own).name == "ergotasks"


GOOD = _chain("Zrotation Xrotation Yrotation", "0 0 0")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "line 1: expected HIERARCHY .* got an empty file"),
        (GOOD.replace("HIERARCHY", "HIERARCHIE"), "line 1: expected HIERARCHY"),
        (
            GOOD.replace(
                "CHANNELS 3 Zrotation Xrotation Yrotation\n    End",
                "CHANNELS 3 Zrotation Xrotation Wrotation\n    End",
            ),
            r"line 9: unknown channel 'Wrotation'; valid: Xposition",
        ),
        (
            GOOD.replace(
                "CHANNELS 3 Zrotation Xrotation Yrotation\n  JOINT",
                "CHANNELS 2 Zrotation Xrotation Yrotation\n  JOINT",
            ),
            "line 5: CHANNELS 2 lists 3 channel names",
        ),
        (GOOD.replace("    OFFSET 0 10 0\n", ""), r"line 1[0-9]: Child \(line 6\) has no OFFSET"),
        (GOOD.replace("  OFFSET 1 2 3", "  OFFSET 1 2"), "line 4: OFFSET takes 3 numbers, got 2"),
        (GOOD.replace("  OFFSET 1 2 3", "  OFFSET 1 2 x"), "line 4: OFFSET: expected numbers"),
        (GOOD.replace("}\nMOTION", "MOTION"), "MOTION before the block of Root is closed"),
        (GOOD.replace("Frames: 1", "Frames: 2"), "Frames: 2, but 1 frame lines follow"),
        (GOOD.replace("Frames: 1", "Frames: one"), "Frames must be a whole number"),
        (GOOD.replace("Frame Time: 0.01", "Frame Time: 0"), r"line 18: Frame Time must be > 0 s"),
        (GOOD.replace("Frame Time: 0.01", "FrameTime 0.01"), "expected 'Frame Time: <value>'"),
        (GOOD.replace("0 0 0 0 0 0", "0 0 0 0 0"), "line 19: frame 0 has 5 values, expected 6"),
        (GOOD.replace("0 0 0 0 0 0", "0 0 0 0 0 nan"), "line 19: frame 0 has a non-finite value"),
        (GOOD.replace("0 0 0 0 0 0", "0 0 0 0 0 a"), "line 19: frame 0: expected numbers"),
        (GOOD.replace("JOINT Child", "JOINT Root"), "line 6: joint name 'Root' repeated"),
        (GOOD.replace("  JOINT Child", "  FOO Child"), r"line 6: unexpected 'FOO'; valid here"),
        (GOOD.split("MOTION")[0], "no MOTION section"),
    ],
)
def test_bad_files_are_refused_with_the_line(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(RecordingError, match=match):
        read_bvh(path)


def test_bad_file_on_the_command_line(tmp_path: Path, capsys) -> None:
    from ergotasks.cli import main

    path = tmp_path / "bad.bvh"
    path.write_text(GOOD.replace("Frames: 1", "Frames: 2"))
    assert main(["assess", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and "line 17" in err
    assert not (tmp_path / "o" / "frames.csv").exists()


def test_a_skeleton_without_the_arm_joints_names_what_it_has(tmp_path: Path) -> None:
    path = tmp_path / "chain.bvh"
    path.write_text(GOOD)
    with pytest.raises(
        RecordingError, match="labels match no marker set.*Labels in the file: Root, Child"
    ):
        read_recording(path)
