"""The ``assess`` command end to end: outputs, invariance, errors with one-line messages."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ergotasks.cli import main
from ergotasks.io.recording import MARKER_COLUMNS, read_csv, write_csv
from tests.conftest import WHOLEBODY_ANGLE_COLUMNS, WHOLEBODY_SCORE_COLUMNS

REQUIRED_COLUMNS = [
    "time_s",
    "valid",
    *[f"q_{s}{i}" for s in "lr" for i in range(1, 5)],
    "ik_residual_m",
    *[f"score_{v}_{s}" for v in ("paper", "linear", "banded") for s in "lr"],
    *[f"worst_{v}" for v in ("paper", "linear", "banded")],
    *[f"reba_{p}_{s}" for p in ("upper_arm", "lower_arm") for s in "lr"],
    *[f"manip_{r}_{s}" for r in ("axis", "radius") for s in "lr"],
]


def read_frames(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for key in rows[0]:
        try:
            out[key] = np.array([float(r[key]) if r[key] != "" else np.nan for r in rows])
        except ValueError:
            out[key] = np.array([r[key] for r in rows])
    return out


@pytest.fixture(scope="module")
def assessed(
    tmp_path_factory,
) -> Path:
    from tests.conftest import DEMO_CSV, require_shared

    require_shared(DEMO_CSV)
    out = tmp_path_factory.mktemp("assess")
    assert main(["assess", str(DEMO_CSV), "--out", str(out)]) == 0
    return out


def test_outputs_exist_and_have_required_content(assessed: Path) -> None:
    frames = read_frames(assessed / "frames.csv")
    for col in REQUIRED_COLUMNS:
        assert col in frames, col
    assert frames["time_s"].size == 1314
    assert np.all(frames["valid"] == 1)
    assert np.max(frames["ik_residual_m"]) < 1e-6
    worst = np.maximum(frames["score_linear_l"], frames["score_linear_r"])
    np.testing.assert_allclose(frames["worst_linear"], worst)
    summary = json.loads((assessed / "summary.json").read_text())
    for key in ("frames", "bad_frames", "max_ik_residual_m", "median_ik_residual_m"):
        assert key in summary
    assert summary["frames"] == 1314 and summary["bad_frames"] == 0
    assert summary["scores"]["linear"]["max_worst"] == pytest.approx(np.max(worst))
    assert summary["scores"]["linear"]["mean_worst"] == pytest.approx(np.mean(worst))
    png = (assessed / "scores.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_reference_values_of_the_shared_recording(assessed: Path) -> None:
    from tests.conftest import DEMO_EXPECTED

    frames = read_frames(assessed / "frames.csv")
    ref = json.loads(DEMO_EXPECTED.read_text())
    for f in ref["frames"]:
        k = f["frame"]
        assert frames["score_linear_l"][k] == pytest.approx(f["score_linear_l"], abs=2e-5)
        assert frames["score_linear_r"][k] == pytest.approx(f["score_linear_r"], abs=2e-5)
        assert frames["worst_linear"][k] == pytest.approx(f["worst_linear"], abs=2e-5)
        assert frames["manip_radius_l"][k] == pytest.approx(f["manip_radius_l"], abs=2e-5)
        assert frames["manip_radius_r"][k] == pytest.approx(f["manip_radius_r"], abs=2e-5)


def test_rotated_and_shifted_copy_gives_the_same_numbers(assessed: Path, tmp_path: Path) -> None:
    from tests.conftest import DEMO_CSV

    rec = read_csv(DEMO_CSV)
    moved = rec.transformed(Rotation.from_euler("z", -1.3).as_matrix(), np.array([3.0, -2.0, 0.5]))
    path = write_csv(moved, tmp_path / "moved.csv")
    out = tmp_path / "out"
    assert main(["assess", str(path), "--out", str(out)]) == 0
    a = read_frames(assessed / "frames.csv")
    b = read_frames(out / "frames.csv")
    assert np.max(b["ik_residual_m"]) < 1e-6
    for col in REQUIRED_COLUMNS[2:]:
        np.testing.assert_allclose(b[col], a[col], rtol=1e-6, atol=1e-6, err_msg=col)


def _one_line_error(capsys, argv: list[str], expected: str) -> None:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert expected in err


def test_missing_file(capsys, tmp_path: Path) -> None:
    _one_line_error(
        capsys, ["assess", str(tmp_path / "nope.csv"), "--out", str(tmp_path)], "not found"
    )


def test_malformed_header(capsys, tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("t,x\n0,1\n")
    _one_line_error(capsys, ["assess", str(path), "--out", str(tmp_path)], "malformed header")


def test_no_usable_frame(capsys, tmp_path: Path) -> None:
    path = tmp_path / "nan.csv"
    header = ",".join(("time_s", *MARKER_COLUMNS))
    path.write_text(header + "\n" + "0" + ",nan" * len(MARKER_COLUMNS) + "\n")
    _one_line_error(capsys, ["assess", str(path), "--out", str(tmp_path / "o")], "no usable frame")


def test_bad_frames_are_kept_and_flagged(tmp_path: Path) -> None:
    from ergotasks.io.synthetic import synthetic_cocarry

    rec, _, _ = synthetic_cocarry(duration=0.5)
    rec.markers["left_wrist"][10] = np.nan
    path = write_csv(rec, tmp_path / "holes.csv")
    out = tmp_path / "out"
    assert main(["assess", str(path), "--out", str(out)]) == 0
    frames = read_frames(out / "frames.csv")
    assert frames["valid"][10] == 0 and np.isnan(frames["worst_linear"][10])
    assert "left_wrist" in frames["invalid_reason"][10]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["bad_frames"] == 1 and summary["first_bad_frames"] == [10]


def test_load_direction_option(tmp_path: Path) -> None:
    from ergotasks.io.synthetic import synthetic_cocarry

    rec, _, _ = synthetic_cocarry(duration=0.2)
    path = write_csv(rec, tmp_path / "r.csv")
    assert main(["assess", str(path), "--out", str(tmp_path / "z")]) == 0
    assert (
        main(["assess", str(path), "--out", str(tmp_path / "x"), "--load-direction", "1,0,0"]) == 0
    )
    z = read_frames(tmp_path / "z" / "frames.csv")["manip_radius_l"]
    x = read_frames(tmp_path / "x" / "frames.csv")["manip_radius_l"]
    assert not np.allclose(z, x)


def test_demo_runs_without_input(tmp_path: Path) -> None:
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 0
    assert (tmp_path / "demo" / "summary.json").is_file()
    assert (tmp_path / "demo" / "demo_recording.csv").is_file()


def test_optimize_adds_online_columns(tmp_path: Path) -> None:
    from ergotasks.io.synthetic import synthetic_cocarry

    rec, _, _ = synthetic_cocarry(duration=3.0, rate=60.0)  # ends with the arms raised
    rec.markers["right_elbow"][5] = np.nan
    path = write_csv(rec, tmp_path / "r.csv")
    out = tmp_path / "o"
    assert main(["assess", str(path), "--out", str(out), "--optimize"]) == 0
    frames = read_frames(out / "frames.csv")
    ok = frames["valid"] == 1
    assert frames["opt_status"][5] == "invalid_ik" and np.isnan(frames["opt_worst_linear"][5])
    # Eq. 8 trades the score against manipulability, so a low score may rise a little; where
    # the posture is poor (raised arms, worst-arm score above 3) the score must drop.
    poor = ok & (frames["worst_linear"] > 3.0)
    assert poor.sum() > 20
    assert np.all(frames["opt_worst_linear"][poor] < frames["worst_linear"][poor] - 0.5)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["optimized"]["linear"]["max_worst"] < summary["scores"]["linear"]["max_worst"]
    assert summary["optimize"]["status_counts"]["invalid_ik"] == 1


# ------------------------------------------------------------------ whole-body recording

WHOLEBODY_COLUMNS = WHOLEBODY_ANGLE_COLUMNS + WHOLEBODY_SCORE_COLUMNS


def test_fullbody_recording_adds_wholebody_columns_and_plot(assessed: Path, tmp_path: Path) -> None:
    from ergotasks.human import wholebody as wb
    from ergotasks.human.ik import solve_ik
    from tests.conftest import SHARED, require_shared

    path = require_shared(SHARED / "data" / "cocarry_demo_subject1_fullbody.csv")
    out = tmp_path / "full"
    assert main(["assess", str(path), "--out", str(out)]) == 0
    with (assessed / "frames.csv").open() as fh:
        arms_header = next(csv.reader(fh))
    with (out / "frames.csv").open() as fh:
        full_header = next(csv.reader(fh))
    assert [c for c in full_header if c not in WHOLEBODY_COLUMNS] == arms_header
    assert set(WHOLEBODY_COLUMNS) <= set(full_header)
    a, b = read_frames(assessed / "frames.csv"), read_frames(out / "frames.csv")
    for col in arms_header:  # the arm part is that of the arms-only recording
        np.testing.assert_array_equal(b[col], a[col], err_msg=col)
    rec = read_csv(path)
    ik = solve_ik(rec)
    ref = wb.wholebody_columns(rec, ik.q("left"), ik.q("right"))
    for col in WHOLEBODY_COLUMNS:
        np.testing.assert_allclose(b[col], ref[col], rtol=1e-8, atol=1e-8, err_msg=col)
    assert b["reba_trunk"][960] == 4 and b["reba_legs"][960] == 3
    png = (out / "wholebody.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_arms_only_recording_has_no_wholebody_output(assessed: Path) -> None:
    with (assessed / "frames.csv").open() as fh:
        header = next(csv.reader(fh))
    assert not set(WHOLEBODY_COLUMNS) & set(header)
    assert not (assessed / "wholebody.png").exists()
    assert sorted(p.name for p in assessed.iterdir() if not p.name.startswith(".")) == [
        "frames.csv",
        "scores.png",
        "summary.json",
    ]


def test_incomplete_wholebody_joints_one_line_error(capsys, tmp_path: Path) -> None:
    from tests.conftest import DEMO_CSV, require_shared

    lines = require_shared(DEMO_CSV).read_text().splitlines()[:20]
    lines = [lines[0] + ",pelvis_x,pelvis_y,pelvis_z"] + [r + ",0,0,1" for r in lines[1:]]
    path = tmp_path / "part.csv"
    path.write_text("\n".join(lines) + "\n")
    _one_line_error(
        capsys, ["assess", str(path), "--out", str(tmp_path / "o")], "whole-body joints incomplete"
    )


# ------------------------------------------------------------------ reliability (issue 11)
def _every(rec, step: int):
    from ergotasks.io.recording import Recording

    return Recording(rec.time[::step], {k: v[::step] for k, v in rec.markers.items()}, rec.source)


def _folded_forearm(rec, frame: int) -> None:
    """Reflect the left wrist through the elbow on ``frame``: segment lengths unchanged, the
    elbow folded beyond its flexion limit (IK residual about 0.1 m)."""
    e = rec.markers["left_elbow"][frame]
    rec.markers["left_wrist"][frame] = e - (rec.markers["left_wrist"][frame] - e)


def test_y_up_recording_needs_up(capsys, tmp_path: Path) -> None:
    from tests.conftest import DEMO_CSV, require_shared

    rec = _every(read_csv(require_shared(DEMO_CSV)), 4)
    y_up = rec.transformed(Rotation.from_euler("x", -90, degrees=True).as_matrix(), np.zeros(3))
    path = write_csv(y_up, tmp_path / "y_up.csv")
    _one_line_error(capsys, ["assess", str(path), "--out", str(tmp_path / "z")], "vertical used: z")
    assert main(["assess", str(path), "--out", str(tmp_path / "y"), "--up", "y"]) == 0
    assert "warning" not in capsys.readouterr().err
    base = write_csv(rec, tmp_path / "z_up.csv")
    assert main(["assess", str(base), "--out", str(tmp_path / "base")]) == 0
    a = read_frames(tmp_path / "base" / "frames.csv")
    b = read_frames(tmp_path / "y" / "frames.csv")
    assert np.all(b["valid"] == 1)
    for col in REQUIRED_COLUMNS[2:]:  # the load direction follows --up by default
        np.testing.assert_allclose(b[col], a[col], rtol=1e-6, atol=1e-6, err_msg=col)
    summary = json.loads((tmp_path / "y" / "summary.json").read_text())
    assert summary["up"] == [0.0, 1.0, 0.0] and summary["max_ik_residual_tolerance_m"] == 0.02


@pytest.mark.parametrize(
    "rotation",
    [("x", 90), ("x", -90), ("y", 90), ("y", -90), ("x", 180)],
    ids=["-y", "y", "x", "-x", "-z"],
)
def test_wrong_vertical_is_never_silent(capsys, tmp_path: Path, rotation) -> None:
    from tests.conftest import DEMO_CSV, require_shared

    rec = _every(read_csv(require_shared(DEMO_CSV)), 10)
    turned = rec.transformed(Rotation.from_euler(*rotation, degrees=True).as_matrix(), np.zeros(3))
    path = write_csv(turned, tmp_path / "turned.csv")
    code = main(["assess", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 or (code == 0 and "warning: " in err and "vertical" in err)


def test_unreachable_frames_are_flagged_in_assess_and_refused_by_optimize(
    capsys, tmp_path: Path
) -> None:
    from ergotasks.io.synthetic import synthetic_cocarry

    rec, _, _ = synthetic_cocarry(duration=0.5)
    _folded_forearm(rec, 3)
    path = write_csv(rec, tmp_path / "folded.csv")
    assert main(["assess", str(path), "--out", str(tmp_path / "a")]) == 0
    frames = read_frames(tmp_path / "a" / "frames.csv")
    assert frames["valid"][3] == 0 and frames["ik_residual_m"][3] > 0.02
    assert "IK residual above 0.02 m" in frames["invalid_reason"][3]
    assert np.all(frames["valid"][[0, 1, 2, 4]] == 1)
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["bad_frames"] == 1 and summary["first_bad_frames"] == [3]
    assert summary["max_ik_residual_m"] < 1e-6  # over valid frames
    # A looser tolerance accepts it.
    assert main(["assess", str(path), "--out", str(tmp_path / "b"), "--max-residual", "0.5"]) == 0
    assert read_frames(tmp_path / "b" / "frames.csv")["valid"][3] == 1
    capsys.readouterr()
    _one_line_error(
        capsys,
        ["optimize", str(path), "--frame", "3", "--out", str(tmp_path / "o")],
        "frame 3 cannot be optimised: IK residual above 0.02 m",
    )
    assert not (tmp_path / "o" / "posture.json").exists()


@pytest.mark.parametrize("bad", ["0", "-1", "nan", "inf", "abc"])
def test_max_residual_option_is_checked(capsys, tmp_path: Path, bad: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["assess", "r.csv", "--out", str(tmp_path), "--max-residual", bad])
    assert exc.value.code == 2
    assert "--max-residual" in capsys.readouterr().err


def test_up_option_is_checked(capsys, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["optimize", "r.csv", "--frame", "0", "--out", str(tmp_path), "--up", "w"])
    assert exc.value.code == 2
    assert "vertical axis must be one of x, y, z, -x, -y, -z" in capsys.readouterr().err


@pytest.mark.parametrize(("scale", "unit"), [(1000.0, "millimetres"), (100.0, "centimetres")])
def test_other_units_are_named(capsys, tmp_path: Path, scale: float, unit: str) -> None:
    from ergotasks.io.recording import Recording
    from ergotasks.io.synthetic import synthetic_cocarry

    rec, _, _ = synthetic_cocarry(duration=0.2)
    big = Recording(rec.time, {k: scale * v for k, v in rec.markers.items()})
    path = write_csv(big, tmp_path / "big.csv")
    _one_line_error(capsys, ["assess", str(path), "--out", str(tmp_path / "o")], unit)
    _one_line_error(capsys, ["assess", str(path), "--out", str(tmp_path / "o")], str(path))


def test_directory_is_not_called_missing(capsys, tmp_path: Path) -> None:
    _one_line_error(
        capsys, ["assess", str(tmp_path), "--out", str(tmp_path / "o")], "is a directory"
    )


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda t: t.__setitem__(7, t[6]), "duplicate time_s"),
        (lambda t: t.__setitem__(7, t[5]), "time_s goes back"),
    ],
    ids=["duplicate", "backwards"],
)
def test_time_stamps_are_checked(capsys, tmp_path: Path, edit, expected: str) -> None:
    from ergotasks.io.synthetic import synthetic_cocarry

    rec, _, _ = synthetic_cocarry(duration=0.2)
    edit(rec.time)
    path = write_csv(rec, tmp_path / "t.csv")
    assert main(["assess", str(path), "--out", str(tmp_path / "o")]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning")]
    assert len(err) == 1 and expected in err[0] and "data row 8" in err[0] and str(path) in err[0]
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["warnings"] == [err[0][len("warning: ") :]]


def test_progress_counts_every_frame() -> None:
    from ergotasks.assess import assess_recording
    from ergotasks.io.synthetic import synthetic_cocarry

    rec, _, _ = synthetic_cocarry(duration=0.5)
    rec.markers["left_wrist"][[2, 30]] = np.nan
    calls: list[tuple[int, int]] = []
    assess_recording(rec, progress=lambda _s, d, t: calls.append((d, t)), chunk=7)
    assert calls[-1] == (rec.n_frames, rec.n_frames)
    assert [d for d, _ in calls] == sorted({min(k + 7, rec.n_frames) for k in range(0, 60, 7)})


# ------------------------------------------------------------------ throughput (issue 21)
def _old_frames_csv(assessment, path: Path) -> None:
    """The frames.csv writer before issue 21 (a csv.writer loop), the reference format."""
    cols = assessment.columns
    names = list(cols)
    limits = assessment.ik.active_limit_labels()
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow([*names, "active_limits", "invalid_reason"])
        for f in range(assessment.ik.n_frames):
            row = []
            for name in names:
                value = cols[name][f]
                if isinstance(value, str):
                    row.append(value)
                elif name in ("valid",) or name.startswith("manip_near_singular"):
                    row.append(str(int(value)))
                elif np.isnan(value):
                    row.append("")
                else:
                    row.append(f"{value:.9g}")
            writer.writerow([*row, limits[f], assessment.ik.reasons[f]])


@pytest.mark.parametrize(("chunk", "nan_text"), [(7, False), (50_000, False), (64, True)])
def test_frames_csv_is_byte_for_byte_the_old_format(
    tmp_path: Path, chunk: int, nan_text: bool
) -> None:
    from ergotasks.assess import assess_recording, frames_csv_lines
    from tests.conftest import DEMO_CSV, require_shared

    full = read_csv(require_shared(DEMO_CSV))
    rec = type(full)(full.time[:200], {k: v[:200].copy() for k, v in full.markers.items()})
    rec.markers["left_wrist"][10] = np.nan  # missing marker
    _folded_forearm(rec, 20)  # unreachable: limits and a reason
    rec.markers["right_elbow"][30, 2] += 0.2  # segment length
    a = assess_recording(rec, up=(0.0, 0.0, 1.0))
    a.columns["opt_status"] = np.array(["ok", 'a,"b"', ""] * 66 + ["ok", ""], dtype=object)
    if nan_text:  # a text cell starting with "nan": the cell-by-cell path
        a.columns["opt_status"][150] = "nan"
    a.columns["big"] = np.array(
        [1e300, -1e-300, np.inf, -np.inf, 0.0, -0.0, 1 / 3] * 28 + [5.0] * 4
    )
    _old_frames_csv(a, tmp_path / "old.csv")
    new = "".join(frames_csv_lines(a, chunk=chunk)).encode()
    assert new == (tmp_path / "old.csv").read_bytes()


@pytest.mark.parametrize("n", [10, 2400, 2401, 100_003])
def test_envelope_keeps_each_pixel_columns_range(n: int) -> None:
    from ergotasks.viz.plots import envelope

    rng = np.random.default_rng(n)
    t = np.arange(n) / 120.0
    y = np.cumsum(rng.normal(size=n))
    y[n // 3 : n // 3 + n // 10] = np.nan  # a gap
    te, ye = envelope(t, y, bins=1200)
    if n <= 2400:
        assert te is t or np.array_equal(te, t)
        np.testing.assert_array_equal(ye, y)
        return
    assert ye.size <= 2 * 1200
    assert np.all(np.diff(te) >= 0)  # time order
    g = -(-n // 1200)
    for k in range(0, n, g):  # every group's min and max are drawn, inside its time span
        part = y[k : k + g]
        inside = (te >= t[k]) & (te <= t[min(k + g, n) - 1])
        if np.all(np.isnan(part)):
            assert np.all(np.isnan(ye[inside]))
            continue
        assert np.nanmin(ye[inside]) == np.nanmin(part)
        assert np.nanmax(ye[inside]) == np.nanmax(part)
    assert np.nanmin(ye) == np.nanmin(y) and np.nanmax(ye) == np.nanmax(y)


def test_load_direction_defaults_to_the_vertical() -> None:
    from ergotasks.assess import assess_recording
    from ergotasks.io.synthetic import synthetic_cocarry

    rec, _, _ = synthetic_cocarry(duration=0.2)
    y_up = rec.transformed(Rotation.from_euler("x", -90, degrees=True).as_matrix(), np.zeros(3))
    a = assess_recording(rec)
    b = assess_recording(y_up, up=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(b.load_direction, [0.0, 1.0, 0.0])
    np.testing.assert_allclose(b.columns["manip_radius_l"], a.columns["manip_radius_l"], rtol=1e-9)


def test_wholebody_columns_follow_the_recording_vertical(tmp_path: Path) -> None:
    """A y-up copy of the full-body recording read with ``--up y`` gives the z-up whole-body
    angles and scores (they are defined with z up)."""
    from tests.conftest import SHARED, require_shared

    path = require_shared(SHARED / "data" / "cocarry_demo_subject1_fullbody.csv")
    z_up = read_csv(path)
    to_y_up = Rotation.from_euler("x", -90, degrees=True).as_matrix()  # world z -> y
    np.testing.assert_allclose(to_y_up @ [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], atol=1e-15)
    y_up = write_csv(z_up.transformed(to_y_up, np.array([0.3, -1.0, 2.0])), tmp_path / "y.csv")
    assert main(["assess", str(path), "--out", str(tmp_path / "z")]) == 0
    assert main(["assess", str(y_up), "--out", str(tmp_path / "y"), "--up", "y"]) == 0
    a, b = read_frames(tmp_path / "z" / "frames.csv"), read_frames(tmp_path / "y" / "frames.csv")
    for col in WHOLEBODY_COLUMNS:
        np.testing.assert_allclose(b[col], a[col], atol=1e-6, err_msg=col)
