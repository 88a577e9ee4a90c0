"""Marker sets and joint centres from skin markers (ergotasks.io.markers)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ergotasks.cli import main
from ergotasks.exceptions import RecordingError
from ergotasks.io.markers import (
    BUILTIN_SETS,
    DEFAULT_ELBOW_OFFSET,
    DEFAULT_SHOULDER_OFFSET,
    SEGMENT_SPREAD_TOLERANCE,
    apply_marker_set,
    detect,
    elbow_from_lateral,
    load_marker_set,
    read_marked,
    segment_lengths,
)
from ergotasks.io.points import PointSet
from ergotasks.io.recording import EXTRA_MARKER_NAMES, MARKER_NAMES, SIDES, read_csv
from ergotasks.io.synthetic import LIFT_SEGMENTS, skin_marker_lift

from .conftest import DEMO_CSV, SHARED, require_shared

UPPER_ARM, FOREARM = LIFT_SEGMENTS
SHOULDER_OFFSET, ELBOW_OFFSET = DEFAULT_SHOULDER_OFFSET[0], DEFAULT_ELBOW_OFFSET[0]
N = 600


def skin_recording(rng, **kw):
    return skin_marker_lift(rng, n=N, **kw)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _errors(recording, truth) -> dict[str, float]:
    return {j: float(np.linalg.norm(recording.markers[j] - truth[j], axis=1).max()) for j in truth}


# ------------------------------------------------------------------------------ estimates
def test_skin_markers_give_joint_centres_within_1_cm(rng):
    points, truth = skin_recording(rng)
    marked = apply_marker_set(points, BUILTIN_SETS["plug-in-gait"])
    errors = _errors(marked.recording, truth)
    assert max(errors.values()) < 0.01, errors
    assert marked.report.warnings == ()
    for j in MARKER_NAMES:  # the reported uncertainty covers the actual RMS error
        rms = np.sqrt(np.mean(np.sum((marked.recording.markers[j] - truth[j]) ** 2, axis=1)))
        assert rms <= marked.report.joints[j]["uncertainty_m"], (j, rms)
    assert any("T10" in n for n in marked.report.notes)  # the trunk from thorax markers


def test_without_noise_the_estimate_is_exact(rng):
    points, truth = skin_recording(rng, noise=0.0, skin=0.0)
    marked = apply_marker_set(points, BUILTIN_SETS["plug-in-gait"])
    assert max(_errors(marked.recording, truth).values()) < 1e-9


def test_uncorrected_skin_markers_trigger_the_length_warning(rng):
    """Skin markers read as joint centres (the issue's case): the upper arm is too long and
    its length changes with the arm's elevation; the warning names the segments."""
    points, truth = skin_recording(rng)
    naive = {
        f"{side}_{j}": [f"{side[0].upper()}{m}" for m in marks]
        for side in SIDES
        for j, marks in (("shoulder", ["SHO"]), ("elbow", ["ELB"]), ("wrist", ["WRA", "WRB"]))
    }
    marked = apply_marker_set(points, load_marker_set(naive))
    assert marked.report.segments["left_upper_arm"]["mean_m"] > UPPER_ARM + 0.01
    assert max(_errors(marked.recording, truth).values()) > 0.04
    joined = " ".join(marked.report.warnings)
    assert "left upper arm length varies" in joined and "right upper arm" in joined
    assert all(v["method"] != "acromion offset" for v in marked.report.joints.values())


def test_shoulder_uses_up_without_thorax_markers(rng):
    """No thorax markers and an upright trunk: the world vertical is the trunk's."""
    points, truth = skin_recording(rng, lean_deg=0.0)
    kept = {k: v for k, v in points.points.items() if k not in ("C7", "T10", "CLAV", "STRN")}
    marked = apply_marker_set(PointSet(points.time, kept, points.source), load_marker_set("pig"))
    assert max(_errors(marked.recording, truth).values()) < 0.01
    assert any("up" in n for n in marked.report.notes)


def test_leaning_trunk_without_thorax_markers_is_off(rng):
    """The trunk axis matters: a 20 deg lean read as upright moves the shoulder centre by
    about 2 sin(10 deg) * 5 cm (the check fails if the thorax markers are ignored)."""
    points, truth = skin_recording(rng, lean_deg=20.0, noise=0.0, skin=0.0)
    kept = {k: v for k, v in points.points.items() if k not in ("C7", "T10", "CLAV", "STRN")}
    marked = apply_marker_set(
        PointSet(points.time, kept, points.source), BUILTIN_SETS["plug-in-gait"]
    )
    err = np.linalg.norm(marked.recording.markers["left_shoulder"] - truth["left_shoulder"], axis=1)
    assert err.max() == pytest.approx(
        2 * np.sin(np.radians(10.0)) * SHOULDER_OFFSET, rel=1e-4
    )  # the grid misses the peak


@pytest.mark.parametrize("side", SIDES)
def test_elbow_from_lateral_is_perpendicular_to_both_segments(rng, side):
    e = rng.normal(size=(50, 3))
    s = e + _unit(rng.normal(size=(50, 3))) * 0.28
    w = e + _unit(rng.normal(size=(50, 3))) * 0.26
    sign = -1.0 if side == "left" else 1.0  # medial along -(u x f) on the left
    n = sign * _unit(np.cross(s - e, w - e))
    lateral = e - 0.04 * n
    got, straight = elbow_from_lateral(lateral, s, w, 0.04, side, np.zeros((50, 3)))
    ok = ~straight
    assert ok.sum() > 40
    np.testing.assert_allclose(got[ok], e[ok], atol=1e-9)


@pytest.mark.parametrize("side", SIDES)
def test_straight_arm_gives_the_centre(side):
    sign = 1.0 if side == "left" else -1.0  # lateral is +y on the left
    s = np.array([[0.0, sign * 0.2, 1.4]])
    e = s + [0.0, 0.0, -0.28]
    w = e + [0.0, 0.0, -0.26]
    got, fallback = elbow_from_lateral(e + [0.0, sign * 0.04, 0.0], s, w, 0.04, side, -s)
    assert not fallback.any()
    np.testing.assert_allclose(got, e, atol=1e-7)  # h = sqrt(rounding) at the straight arm


def test_marker_on_the_arm_line_uses_the_shoulders():
    s = np.array([[0.0, 0.2, 1.4]])
    w = s + [0.0, 0.0, -0.54]
    lateral = s + [0.0, 0.0, -0.28]  # on the line S-W: the chord condition is void
    hint = np.array([[0.1, -0.4, 0.0]])
    got, fallback = elbow_from_lateral(lateral, s, w, 0.04, "left", hint)
    assert fallback.all()
    np.testing.assert_allclose(got, lateral + 0.04 * _unit(hint * [1, 1, 0]), atol=1e-12)


def test_medial_epicondyle_gives_the_midpoint(rng):
    points, truth = skin_recording(rng, noise=0.0, skin=0.0)
    pts = dict(points.points)
    lat = pts["LELB"]
    pts["LMEL"] = 2 * truth["left_elbow"] - lat  # medial marker mirrored through the centre
    mapping = {"left_shoulder": {"acromion": "LSHO"}, "right_shoulder": {"acromion": "RSHO"},
               "left_elbow": {"lateral": "LELB", "medial": "LMEL"},
               "right_elbow": {"lateral": "RELB", "medial": "RMEL"},
               "left_wrist": ["LWRA", "LWRB"], "right_wrist": ["RWRA", "RWRB"]}  # fmt: skip
    marked = apply_marker_set(PointSet(points.time, pts, "x"), load_marker_set(mapping))
    assert marked.report.joints["left_elbow"]["method"] == "epicondyle midpoint"
    assert marked.report.joints["right_elbow"]["method"] == "lateral epicondyle offset"
    np.testing.assert_allclose(marked.recording.markers["left_elbow"], truth["left_elbow"])


# ------------------------------------------------------------------------------ sets
def _points(labels, n=3) -> PointSet:
    rng = np.random.default_rng(1)
    return PointSet(np.arange(n) / 100.0, {lb: rng.normal(size=(n, 3)) for lb in labels}, "f.c3d")


BVH_ARMS = ["LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand"]
BVH_BODY = ["Hips", "Spine", "Neck", "Head", "LeftUpLeg", "LeftLeg", "LeftFoot",
            "RightUpLeg", "RightLeg", "RightFoot", "LeftShoulder", "RightShoulder"]  # fmt: skip


@pytest.mark.parametrize("prefix", ["", "mixamorig:", "Character1|", "mixamorig1:"])
def test_bvh_names_are_detected_with_prefixes(prefix):
    pts = _points([prefix + lb for lb in BVH_ARMS + BVH_BODY])
    assert detect(pts).name == "bvh"
    marked = apply_marker_set(pts)
    rec = marked.recording
    np.testing.assert_array_equal(rec.markers["left_shoulder"], pts.points[prefix + "LeftArm"])
    np.testing.assert_array_equal(rec.markers["right_wrist"], pts.points[prefix + "RightHand"])
    assert sorted(rec.extra) == sorted(EXTRA_MARKER_NAMES)
    np.testing.assert_array_equal(rec.extra["head_top"], pts.points[prefix + "Head"])
    np.testing.assert_array_equal(rec.extra["left_ankle"], pts.points[prefix + "LeftFoot"])


def test_bvh_arms_only_has_no_extra():
    rec = apply_marker_set(_points(BVH_ARMS)).recording
    assert rec.extra == {}


def test_project_names_are_detected_first():
    pts = _points(list(MARKER_NAMES) + BVH_ARMS)
    assert detect(pts).name == "ergotasks"


def test_unknown_labels_name_what_the_sets_expect():
    with pytest.raises(RecordingError, match=r"f\.c3d: labels match no marker set.*LeftArm"):
        apply_marker_set(_points(["A", "B"]))


def test_plug_in_gait_labels_get_a_hint():
    labels = [f"{s}{m}" for s in "LR" for m in ("SHO", "ELB", "WRA", "WRB")]
    with pytest.raises(RecordingError, match="add --markers plug-in-gait"):
        apply_marker_set(_points(labels))


def test_missing_plug_in_gait_label_is_named():
    labels = [f"{s}{m}" for s in "LR" for m in ("SHO", "ELB", "WRA", "WRB")]
    labels.remove("RWRB")
    with pytest.raises(RecordingError, match=r"missing labels \(right_wrist needs RWRB\)"):
        apply_marker_set(_points(labels), BUILTIN_SETS["plug-in-gait"])


def test_ambiguous_labels_are_refused():
    labels = list(MARKER_NAMES) + ["Sub2:left_elbow"]
    with pytest.raises(RecordingError, match="left_elbow each match several"):
        apply_marker_set(_points(labels), BUILTIN_SETS["ergotasks"])


@pytest.mark.parametrize("name", ["plug-in-gait", "PIG", "bvh", "ergotasks", "default"])
def test_set_names(name):
    assert load_marker_set(name) is not None


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("joints: {left_knee_x: A}", "unknown joint centre 'left_knee_x'"),
        ("joints: {left_shoulder: {acromion: A, x: 1}}", r"left_shoulder: expected a label"),
        ("joints: {left_wrist: []}", "non-empty list"),
        ("joints: {left_wrist: A}\nfoo: 1", "unknown keys foo"),
        ("joints: {left_wrist: A}\nshoulder_offset_m: 5", r"shoulder_offset_m must be a length"),
        ("[1, 2]", "must be a mapping"),
        ("a: [", "cannot read marker mapping"),
    ],
)
def test_bad_mapping_files(tmp_path, text, match):
    path = tmp_path / "map.yaml"
    path.write_text(text)
    with pytest.raises(RecordingError, match=match):
        load_marker_set(path)


def test_unknown_set_name():
    with pytest.raises(RecordingError, match="unknown marker set 'vicon'; valid: ergotasks, bvh"):
        load_marker_set("vicon")


def test_mapping_file_with_offsets(tmp_path, rng):
    points, truth = skin_recording(rng, noise=0.0, skin=0.0)
    path = tmp_path / "lab.yaml"
    path.write_text(
        "name: lab\njoints:\n"
        + "".join(
            f"  {side}_shoulder: {{acromion: {s}SHO}}\n  {side}_elbow: {{lateral: {s}ELB}}\n"
            f"  {side}_wrist: [{s}WRA, {s}WRB]\n"
            for side, s in (("left", "L"), ("right", "R"))
        )
        + "trunk: {lower: [T10, STRN], upper: [C7, CLAV]}\n"
        f"shoulder_offset_m: {SHOULDER_OFFSET}\nelbow_offset_m: {ELBOW_OFFSET}\n"
    )
    marked = apply_marker_set(points, load_marker_set(path))
    assert marked.report.marker_set == "lab"
    assert max(_errors(marked.recording, truth).values()) < 1e-9


# ------------------------------------------------------------------------------ lengths
def test_segment_lengths_of_joint_centres_are_constant(rng):
    _, truth = skin_recording(rng)
    from ergotasks.io.recording import Recording

    seg = segment_lengths(Recording(np.arange(N) / 100.0, truth))
    assert seg["left_upper_arm"]["mean_m"] == pytest.approx(UPPER_ARM)
    assert seg["right_forearm"]["spread_m"] < 1e-9


def test_shared_recording_has_no_length_warning():
    path = require_shared(DEMO_CSV)
    marked = read_marked(path)
    assert marked.report.warnings == ()
    assert marked.report.marker_set == "ergotasks"
    assert marked.report.segments["left_upper_arm"]["spread_m"] < SEGMENT_SPREAD_TOLERANCE
    full = require_shared(SHARED / "data" / "cocarry_demo_subject1_fullbody.csv")
    assert {"left_thigh", "right_shank"} <= set(read_marked(full).report.segments)


# ------------------------------------------------------------------------------ files, CLI
def _write_points_csv(path: Path, points: PointSet) -> Path:
    labels = list(points.points)
    header = ["time_s"] + [f"{lb}_{a}" for lb in labels for a in "xyz"]
    table = np.hstack([points.time[:, None]] + [points.points[lb] for lb in labels])
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.9g")
    return path


def test_plug_in_gait_csv_reads_with_the_option_alone(tmp_path, rng):
    points, truth = skin_recording(rng)
    path = _write_points_csv(tmp_path / "pig.csv", points)
    with pytest.raises(RecordingError, match="add --markers plug-in-gait"):
        read_marked(path)
    marked = read_marked(path, markers="plug-in-gait")
    assert max(_errors(marked.recording, truth).values()) < 0.01


def test_labelled_csv_in_millimetres(tmp_path, rng):
    points, truth = skin_recording(rng, noise=0.0, skin=0.0)
    mm = PointSet(points.time, {k: 1e3 * v for k, v in points.points.items()}, "x")
    path = _write_points_csv(tmp_path / "pig_mm.csv", mm)
    marked = read_marked(path, units="mm", markers="pig")
    assert max(_errors(marked.recording, truth).values()) < 1e-6


def test_project_csv_is_unchanged_by_the_marker_layer():
    path = require_shared(DEMO_CSV)
    a, b = read_csv(path), read_marked(path).recording
    for j in MARKER_NAMES:
        np.testing.assert_array_equal(a.markers[j], b.markers[j])
    c = read_marked(path, markers="ergotasks").recording
    np.testing.assert_array_equal(a.markers["left_wrist"], c.markers["left_wrist"])


def test_assess_reports_the_estimate(tmp_path, rng, capsys):
    points, _ = skin_recording(rng)
    path = _write_points_csv(tmp_path / "pig.csv", points)
    out = tmp_path / "out"
    assert main(["assess", str(path), "--out", str(out), "--markers", "plug-in-gait"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    m = summary["markers"]
    assert m["set"] == "plug-in-gait"
    assert m["joints"]["left_shoulder"]["method"] == "acromion offset"
    assert 0 < m["joints"]["left_elbow"]["uncertainty_m"] < 0.02
    assert not any("length varies" in w for w in summary["warnings"])
    err = capsys.readouterr().err
    assert "joint centres estimated from skin markers (plug-in-gait" in err


def test_assess_warns_on_skin_markers_read_as_centres(tmp_path, rng, capsys):
    points, _ = skin_recording(rng)
    mapping = tmp_path / "naive.yaml"
    mapping.write_text(
        "".join(
            f"{side}_shoulder: {s}SHO\n{side}_elbow: {s}ELB\n{side}_wrist: [{s}WRA, {s}WRB]\n"
            for side, s in (("left", "L"), ("right", "R"))
        )
    )
    path = _write_points_csv(tmp_path / "pig.csv", points)
    out = tmp_path / "out"
    assert main(["assess", str(path), "--out", str(out), "--markers", str(mapping)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert any("upper arm length varies" in w for w in summary["warnings"])
    assert "upper arm length varies" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["assess", "optimize"])
def test_cli_missing_labels_exit_2(tmp_path, rng, capsys, command):
    points, _ = skin_recording(rng)
    kept = {k: v for k, v in points.points.items() if k != "LELB"}
    path = _write_points_csv(tmp_path / "pig.csv", PointSet(points.time, kept, ""))
    argv = [command, str(path), "--out", str(tmp_path / "o"), "--markers", "plug-in-gait"]
    if command == "optimize":
        argv += ["--frame", "0"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "left_elbow needs LELB" in err and "the set expects" in err


def test_cli_unknown_set_exit_2(tmp_path, capsys):
    path = require_shared(DEMO_CSV)
    assert main(["assess", str(path), "--out", str(tmp_path / "o"), "--markers", "nope"]) == 2
    assert "unknown marker set 'nope'" in capsys.readouterr().err


# ------------------------------------------------------------------------------ examples, scenarios
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "data"


def test_example_files_are_the_synthetic_lift():
    """examples/data/lift_*.csv are skin_marker_lift(default_rng(15), n=240) (5 decimals)."""
    points, truth = skin_marker_lift(np.random.default_rng(15), n=240)
    pig = read_marked(EXAMPLES / "lift_plug_in_gait.csv", markers="plug-in-gait")
    np.testing.assert_allclose(pig.recording.time, points.time, atol=1e-5)
    assert max(_errors(pig.recording, truth).values()) < 0.01
    bvh = read_marked(EXAMPLES / "lift_bvh_names.csv")
    assert bvh.report.marker_set == "bvh"
    for j in MARKER_NAMES:
        np.testing.assert_allclose(bvh.recording.markers[j], truth[j], atol=6e-6)
    lab = read_marked(EXAMPLES / "lift_plug_in_gait.csv", markers=EXAMPLES / "lab_markers.yaml")
    np.testing.assert_allclose(
        lab.recording.markers["left_elbow"], pig.recording.markers["left_elbow"]
    )


def _scenario(tmp_path: Path, recording: Path, markers: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(
        f"subject:\n  recording:\n    file: {recording}\n    frame: 10\n    markers: {markers}\n"
        "object: {shape: box, size: [0.4, 0.8, 0.6], mass: 3.0}\n"
    )
    return path


@pytest.mark.parametrize("markers", ["plug-in-gait", "pig", "lab_markers.yaml"])
def test_scenario_marker_set(tmp_path, markers):
    import shutil

    from ergotasks.scenario import load, read_subject_recording

    shutil.copy(EXAMPLES / "lab_markers.yaml", tmp_path / "lab_markers.yaml")
    scenario = load(_scenario(tmp_path, EXAMPLES / "lift_plug_in_gait.csv", markers))
    assert isinstance(scenario.subject.markers, str)
    messages = []
    rec = read_subject_recording(scenario.subject, messages.append)
    assert any(m.startswith("joint centres estimated from skin markers") for m in messages)
    ref = read_marked(EXAMPLES / "lift_plug_in_gait.csv", markers="plug-in-gait").recording
    np.testing.assert_allclose(rec.markers["right_elbow"], ref.markers["right_elbow"])
    again = load(_scenario(tmp_path, EXAMPLES / "lift_plug_in_gait.csv", markers))
    assert again.to_dict()["subject"]["recording"]["markers"] == scenario.subject.markers


def test_scenario_report_carries_the_marker_estimate(tmp_path):
    from ergotasks.scenario import load, resolve

    scene = resolve(load(_scenario(tmp_path, EXAMPLES / "lift_plug_in_gait.csv", "pig")))
    notes = scene.to_dict()["subject"]["notes"]
    assert any(
        n.startswith("joint centres estimated from skin markers (plug-in-gait") for n in notes
    )


@pytest.mark.parametrize(
    ("markers", "match"),
    [
        ("vicon", "unknown marker set 'vicon'"),
        ("nothere.yaml", "nothere.yaml: recording file not found"),
    ],
)
def test_scenario_bad_marker_set(tmp_path, markers, match):
    from ergotasks.exceptions import ScenarioError
    from ergotasks.scenario import load

    with pytest.raises(ScenarioError, match=rf"subject\.recording\.markers.*{match}"):
        load(_scenario(tmp_path, EXAMPLES / "lift_plug_in_gait.csv", markers))


def test_batch_with_markers(tmp_path):
    from ergotasks.batch import read_recording

    rec = read_recording(EXAMPLES / "lift_plug_in_gait.csv", markers="plug-in-gait")
    ref = read_marked(EXAMPLES / "lift_plug_in_gait.csv", markers="plug-in-gait").recording
    np.testing.assert_array_equal(rec.markers["left_shoulder"], ref.markers["left_shoulder"])
    with pytest.raises(RecordingError, match="add --markers plug-in-gait"):
        read_recording(EXAMPLES / "lift_plug_in_gait.csv")


@pytest.mark.parametrize("prefix", ["", "Sub01:"])
def test_plug_in_gait_c3d_in_millimetres(tmp_path, rng, prefix):
    pytest.importorskip("ezc3d")
    from .test_c3d import RATE, write_c3d

    points, truth = skin_recording(rng, noise=0.0, skin=0.0)
    labels = list(points.points)
    xyz = np.stack([points.points[lb] for lb in labels], axis=1)  # (n, labels, 3)
    path = write_c3d(tmp_path / "pig.c3d", [prefix + lb for lb in labels], xyz, "mm")
    with pytest.raises(RecordingError, match="add --markers plug-in-gait"):
        read_marked(path)
    marked = read_marked(path, markers="plug-in-gait")
    assert marked.recording.time[1] == pytest.approx(1.0 / RATE)
    assert max(_errors(marked.recording, truth).values()) < 1e-5  # float32 millimetres
