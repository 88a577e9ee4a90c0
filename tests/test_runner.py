"""``ergotasks run``: every shipped scenario end to end (short simulations, headless)."""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from ergotasks.cli import main
from tests.conftest import DEMO_CSV, REPO, require_shared

SCENARIOS = sorted((REPO / "scenarios").glob("*.yaml"))
#: Scenarios whose generated robot targets are outside CURI's reach (said in the YAML); a
#: shipped scenario that needs it places CURI's base itself (robot: {base: auto}).
KNOWN_UNREACHABLE: set[str] = set()


@pytest.fixture(scope="module")
def folder_run(tmp_path_factory) -> Path:
    """Every shipped scenario, with simulation and muscles, run from an empty working
    directory ``<out>/../cwd`` (MuJoCo would write MUJOCO_LOG.TXT there)."""
    require_shared(DEMO_CSV)
    out = tmp_path_factory.mktemp("run")
    cwd = out.parent / f"{out.name}_cwd"
    cwd.mkdir()
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(cwd)
        code = main(
            ["run", str(REPO / "scenarios"), "--out", str(out), "--recording", str(DEMO_CSV)]
        )
    assert code == 0
    return out


def test_every_scenario_has_a_summary_row(folder_run: Path) -> None:
    with (folder_run / "summary.csv").open() as fh:
        rows = {r["scenario"]: r for r in csv.DictReader(fh)}
    assert set(rows) == {p.stem for p in SCENARIOS}
    assert (folder_run / "summary.md").read_text().count("\n") == len(SCENARIOS) + 2
    for name, row in rows.items():
        assert row["status"].startswith(("ok", "warnings")), (name, row["status"])


def test_a_full_run_writes_nothing_into_the_working_directory(folder_run: Path) -> None:
    # MuJoCo's default warning handler appends to ./MUJOCO_LOG.TXT; every model load of a run
    # (myo_sim's "Attaching a spec with an empty prefix" included) must go through a handler.
    assert list((folder_run.parent / f"{folder_run.name}_cwd").iterdir()) == []
    assert not (REPO / "MUJOCO_LOG.TXT").exists()


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_report_of_each_scenario(folder_run: Path, path: Path) -> None:
    report = json.loads((folder_run / path.stem / "report.json").read_text())
    for key in (
        "scenario",
        "ergonomics",
        "manipulability",
        "robot_targets",
        "simulation",
        "timing",
    ):
        assert key in report
    erg = report["ergonomics"]
    assert erg["optimized"] < erg["initial"]
    posture = report["posture"]
    band = abs(posture["after"]["wrist_distance_m"] - posture["before"]["wrist_distance_m"])
    assert band <= posture["parameters"]["eps"] + 1e-6
    assert posture["status"] in ("converged", "max_iterations")
    reach = report["robot_targets"]["reachability"]
    sim = report["simulation"]
    scenario = report["scenario"]
    if scenario["simulation"]["enabled"] and not reach["target_reachable"]:
        # Reported, never simulated blindly: the shortfall is in the report and the warnings.
        assert "UNREACHABLE" in reach["target"] and sim["status"].startswith("failed: CURI")
        assert any("UNREACHABLE" in w for w in report["warnings"])
        assert path.stem in KNOWN_UNREACHABLE
    elif scenario["simulation"]["enabled"]:
        assert sim["status"] == "ok"
        tube = scenario["controller"]["bounds"]["tube"] or np.inf
        assert sim["max_tracking_error_m"] < tube  # the MPIC's bound, with or without a push
        if scenario["simulation"]["disturbances"]:
            # Recovering at the end, not diverging (a bound on how far it has recovered by
            # then would sit just above one CPU's result: 4.1 mm for hrc_box_I_A).
            assert sim["final_position_error_m"] < sim["max_tracking_error_m"]
        else:
            assert sim["final_position_error_m"] < 5e-3  # about 1e-9 m
        if not scenario["simulation"]["disturbances"]:
            # Undisturbed: the hands hold the object's shape (a push or a QP time-out may
            # deform the grasp for a moment; then only the end state and torques are checked).
            assert sim["max_relative_pose_error_m"] < 1e-2
            assert sim["max_relative_angle_deg"] < 2.0
        assert sim["final_object_position_error_m"] < 1e-2
        assert sim["max_torque_ratio"] <= 1.0
        assert sim["torque_clipped_steps"] == 0
        assert not sim["mujoco_warnings"]
        assert not reach or reach["target_reachable"]
        for name in ("tracking.png", "wrist_distance.png", "torques.png", "human_score.png"):
            assert (folder_run / path.stem / name).stat().st_size > 10_000
    else:
        assert sim["status"].startswith("skipped")
    muscles = report["muscles"]
    drop = muscles["optimized"]["mean"] < muscles["initial"]["mean"]
    said = any(w.startswith("muscles:") for w in report["warnings"])
    assert drop or said  # a rise is reported, never hidden
    for name in ("report.json", "scores.png", "posture.png", "muscles.png", "scene.html"):
        assert (folder_run / path.stem / name).is_file()
    assert report["status"] == ("warnings" if report["warnings"] else "ok")


def test_scene_html_renders_the_run(folder_run: Path, tmp_path: Path) -> None:
    from ergotasks.viz.meshcat_scene import Scene
    from ergotasks.viz.scene_export import CAMERA_POSITION
    from tests.browser import ARTIFACTS, changed_fraction, screenshot

    html = folder_run / "default" / "scene.html"
    text = html.read_text()
    assert "http://" not in text.replace("http://www.w3.org", "") or "ws://" in text
    img = screenshot(html, ARTIFACTS / "run_default_scene.png", tmp_path / "a")
    empty = Scene()
    empty.set_camera_position(CAMERA_POSITION)
    empty_html = empty.write_html(tmp_path / "empty.html")
    blank = screenshot(empty_html, tmp_path / "empty.png", tmp_path / "b")
    assert changed_fraction(img, blank) > 0.02


def test_single_scenario_with_options(tmp_path: Path, capsys) -> None:
    out = tmp_path / "one"
    code = main(
        [
            "run",
            str(REPO / "scenarios" / "default.yaml"),
            "--out",
            str(out),
            "--no-sim",
            "--no-muscles",
            "--set",
            "optimization.backend=reference",
        ]
    )
    assert code == 0
    report = json.loads((out / "report.json").read_text())
    assert report["simulation"]["status"] == "skipped: disabled by --no-sim"
    assert report["muscles"] == {"status": "skipped"}
    assert report["posture"]["backend"] == "reference"
    assert "default: worst-arm" in capsys.readouterr().out


def test_malformed_scenario_exits_2_with_the_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        (REPO / "scenarios" / "default.yaml").read_text().replace("mass: 3.0", "mass: -3")
    )
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "object.mass" in err and "bad.yaml" in err
    assert not (tmp_path / "o" / "report.json").exists()


def test_recording_scenario_needs_the_file(tmp_path: Path, capsys) -> None:
    code = main(["run", str(REPO / "scenarios" / "recording_frame.yaml"), "--out", str(tmp_path)])
    assert code == 2
    assert "subject.recording" in capsys.readouterr().err


def test_json_has_no_nan(folder_run: Path) -> None:
    for path in SCENARIOS:
        text = (folder_run / path.stem / "report.json").read_text()
        assert "NaN" not in text and "Infinity" not in text
        json.loads(text)
    assert np.isfinite(1.0)


def test_meshcat_flag_serves_on_localhost_and_cleans_up(tmp_path: Path, capsys) -> None:
    import psutil

    before = {p.pid for p in psutil.Process().children(recursive=True)}
    code = main(
        [
            "run",
            str(REPO / "scenarios" / "default.yaml"),
            "--out",
            str(tmp_path),
            "--no-sim",
            "--no-muscles",
            "--meshcat",
        ]
    )
    assert code == 0
    assert "meshcat viewer: http://127.0.0.1:" in capsys.readouterr().out
    left = [p for p in psutil.Process().children(recursive=True) if p.pid not in before]
    assert not [p for p in left if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]


# ------------------------------------------------------------------------------ bad input
#: Options of a quick run (no simulation, muscles, plots or scene) for the bad-input tests.
QUICK = [
    "--no-sim",
    "--no-muscles",
    "--set",
    "outputs.plots=false",
    "--set",
    "outputs.scene_html=false",
]
DEFAULT_YAML = REPO / "scenarios" / "default.yaml"


def _named(text: str, name: str) -> str:
    return text.replace("name: default", f"name: {name!r}", 1)


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize("name", ["../../x", "{tmp}/abs", "..", "a/b"])
def test_folder_run_never_writes_outside_out(tmp_path: Path, name: str, capsys) -> None:
    folder, out = tmp_path / "scenarios", tmp_path / "a" / "out"
    folder.mkdir()
    name = name.format(tmp=tmp_path)  # an absolute path, inside tmp_path even if it escaped
    (folder / "evil.yaml").write_text(_named(DEFAULT_YAML.read_text(), name))
    before = _tree(tmp_path)
    assert main(["run", str(folder), "--out", str(out), *QUICK]) == 2
    assert "ran 1 scenarios (1 refused as invalid" in capsys.readouterr().out
    assert {p for p in _tree(tmp_path) - before if not p.startswith("a/out")} == {"a"}
    with (out / "summary.csv").open() as fh:
        (row,) = csv.DictReader(fh)
    assert (
        row["status"].startswith("invalid: ") and "name: must be a plain file name" in row["status"]
    )


def test_folder_run_with_two_equal_names_is_refused_before_any_work(tmp_path: Path, capsys) -> None:
    folder, out = tmp_path / "scenarios", tmp_path / "out"
    folder.mkdir()
    text = DEFAULT_YAML.read_text()
    (folder / "a.yaml").write_text(_named(text, "same"))
    (folder / "b.yaml").write_text(_named(text, "Same"))
    assert main(["run", str(folder), "--out", str(out), *QUICK]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{folder / 'b.yaml'}: name: 'Same' is also the name of {folder / 'a.yaml'}" in err
    assert not out.exists() or not _tree(out) - {".ergotasks.lock"}


@pytest.mark.parametrize("name", ["summary.csv", "summary.md"])
def test_scenario_named_like_a_folder_file_is_refused(tmp_path: Path, name: str) -> None:
    folder, out = tmp_path / "scenarios", tmp_path / "out"
    folder.mkdir()
    (folder / "a.yaml").write_text(_named(DEFAULT_YAML.read_text(), name))
    assert main(["run", str(folder), "--out", str(out), *QUICK]) == 2
    assert (out / "summary.md").is_file() and "name of a file of the folder run" in (
        out / "summary.md"
    ).read_text()


def test_scenario_folder_that_is_a_symlink_out_of_out_is_refused(tmp_path: Path) -> None:
    folder, out, elsewhere = tmp_path / "scenarios", tmp_path / "out", tmp_path / "elsewhere"
    for d in (folder, out, elsewhere):
        d.mkdir()
    (out / "default").symlink_to(elsewhere, target_is_directory=True)
    shutil.copy(DEFAULT_YAML, folder / "default.yaml")
    assert main(["run", str(folder), "--out", str(out), *QUICK]) == 2
    assert not list(elsewhere.iterdir())


#: ``ergotasks run default.yaml --out OUT <args>``: the arguments and a fragment of the one
#: error line (exit code 2, nothing written).
BAD_RUN_ARGUMENTS = [
    ("huge_horizon", ["--set", "controller.horizon=100000"], "controller.horizon: must be an"),
    ("tiny_dt", ["--set", "simulation.dt=1.0e-9"], "simulation.dt: must be a number in [1e-05"),
    (
        "huge_duration",
        ["--duration", "1.0e+9"],
        "simulation.duration: must be a number in (0, 600]",
    ),
    ("zero_duration", ["--duration", "0"], "--duration must be > 0 s, got 0.0"),
    ("nan_duration", ["--duration", "nan"], "--duration must be > 0 s, got nan"),
    ("bad_override", ["--set", "controller.horizon"], "expected key.path=value"),
    ("unknown_override", ["--set", "x.y=1"], "x: unknown key 'x'"),
    ("bomb_override", ["--set", "name=[&a [1,1,1,1,1,1,1,1,1,1], *a]"], "name: must be text"),
]


@pytest.mark.parametrize(
    ("args", "fragment"),
    [c[1:] for c in BAD_RUN_ARGUMENTS],
    ids=[c[0] for c in BAD_RUN_ARGUMENTS],
)
def test_bad_run_arguments_exit_2_with_one_line(
    tmp_path: Path, args: list[str], fragment: str, capsys
) -> None:
    out = tmp_path / "out"
    assert main(["run", str(DEFAULT_YAML), "--out", str(out), *QUICK, *args]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and fragment in err, err
    assert not (out / "report.json").exists()


def _one_error_line(capsys) -> str:
    """The one error line on stderr (the others are progress lines ending in '...')."""
    err = capsys.readouterr().err
    lines = [t for t in err.splitlines() if not t.endswith("...")]
    assert len(lines) == 1 and lines[0].startswith("ergotasks ") and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("kind", ["existing_file", "dev_null", "under_a_file"])
def test_out_that_is_not_a_directory_exits_2(tmp_path: Path, kind: str, capsys) -> None:
    f = tmp_path / "f"
    f.write_text("x")
    out = {"existing_file": f, "dev_null": Path("/dev/null"), "under_a_file": f / "o"}[kind]
    assert main(["run", str(DEFAULT_YAML), "--out", str(out), *QUICK]) == 2
    err = _one_error_line(capsys)
    assert f"ergotasks run: error: {out}: " in err and "--out must be a directory" in err


def test_read_only_out_exits_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    from ergotasks.io import output

    def read_only(self: Path, *args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(output.Path, "mkdir", read_only)  # root ignores chmod 555
    assert main(["run", str(DEFAULT_YAML), "--out", str(tmp_path / "ro"), *QUICK]) == 2
    err = _one_error_line(capsys)
    assert f"{tmp_path / 'ro'}: cannot create the output directory: Permission denied" in err


@pytest.mark.parametrize(
    ("name", "setup", "fragment"),
    [
        ("missing", lambda p: None, "scenario file not found; expected a scenario YAML file"),
        ("dir", lambda p: None, "is a directory"),
        ("empty_folder", lambda p: p.mkdir(), "no *.yaml scenario files in this folder"),
        ("fifo", lambda p: os.mkfifo(p), "not a regular file; expected a scenario YAML file"),
        ("latin1", lambda p: p.write_bytes(b"name: caf\xe9\n"), "latin1.yaml:1: not UTF-8 text"),
    ],
)
def test_bad_scenario_paths_exit_2(tmp_path: Path, name, setup, fragment, capsys) -> None:
    path = tmp_path / ("latin1.yaml" if name == "latin1" else name)
    if name == "dir":
        from ergotasks.exceptions import ScenarioError
        from ergotasks.scenario import load

        path.mkdir()
        with pytest.raises(ScenarioError, match=fragment):
            load(path)  # the command line runs a directory as a folder of scenarios
        return
    setup(path)
    assert main(["run", str(path), "--out", str(tmp_path / "o"), *QUICK]) == 2
    assert fragment in _one_error_line(capsys)


def test_folder_run_with_a_non_utf8_scenario_runs_the_others(tmp_path: Path, capsys) -> None:
    folder, out = tmp_path / "s", tmp_path / "o"
    folder.mkdir()
    (folder / "bad.yaml").write_bytes(b"name: caf\xe9\n")
    shutil.copy(DEFAULT_YAML, folder / "default.yaml")
    assert main(["run", str(folder), "--out", str(out), *QUICK]) == 2
    rows = {r["scenario"]: r["status"] for r in csv.DictReader((out / "summary.csv").open())}
    assert rows["bad"].startswith("invalid: ") and "not UTF-8 text (byte 0xe9" in rows["bad"]
    assert rows["default"] == "ok" and (out / "default" / "report.json").is_file()


def test_folder_run_where_every_scenario_is_invalid_writes_the_summary(
    tmp_path: Path, capsys
) -> None:
    folder, out = tmp_path / "s", tmp_path / "o"
    folder.mkdir()
    (folder / "a.yaml").write_text("subject: 1\n")
    (folder / "b.yaml").write_text("object: 2\n")
    assert main(["run", str(folder), "--out", str(out), *QUICK]) == 2
    cap = capsys.readouterr()
    assert "ran 2 scenarios (2 refused as invalid, 0 failed)" in cap.out
    assert cap.err.strip().splitlines()[-1] == (
        f"ergotasks run: error: 2 of 2 scenarios refused (the others ran); first: "
        f"{folder / 'a.yaml'}:1: subject: must be a mapping, got 1 (a number); all in "
        f"{out / 'summary.md'}"
    )
    assert (out / "summary.md").read_text().count("invalid: ") == 2


def _fail_posture(monkeypatch: pytest.MonkeyPatch, exc: BaseException) -> None:
    import ergotasks.runner as runner

    def boom(*args: object, **kwargs: object) -> None:
        raise exc

    monkeypatch.setattr(runner, "optimize_posture", boom)


def test_folder_run_where_every_scenario_fails_exits_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    from ergotasks.exceptions import SolverError

    folder, out = tmp_path / "s", tmp_path / "o"
    folder.mkdir()
    for name in ("a", "b"):
        (folder / f"{name}.yaml").write_text(_named(DEFAULT_YAML.read_text(), name))
    _fail_posture(monkeypatch, SolverError("posture QP infeasible"))
    assert main(["run", str(folder), "--out", str(out), *QUICK]) == 1
    cap = capsys.readouterr()
    assert "ran 2 scenarios (0 refused as invalid, 2 failed)" in cap.out
    assert "ergotasks run: error: 2 of 2 scenarios failed; first: posture QP infeasible" in cap.err
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["status"] for r in rows] == ["error: posture QP infeasible"] * 2
    report = json.loads((out / "a" / "report.json").read_text())
    assert report["status"] == "failed: posture QP infeasible"


def test_a_failed_run_replaces_the_previous_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    from ergotasks.exceptions import SolverError

    out = tmp_path / "o"
    fast = ["--no-sim", "--no-muscles", "--set", "outputs.scene_html=false"]
    assert main(["run", str(DEFAULT_YAML), "--out", str(out), *fast]) == 0
    assert {"posture.png", "scores.png", "report.json"} <= set(os.listdir(out))
    _fail_posture(monkeypatch, SolverError("posture QP infeasible"))
    assert main(["run", str(DEFAULT_YAML), "--out", str(out), *fast]) == 1
    assert "posture QP infeasible" in _one_error_line(capsys)
    visible = {n for n in os.listdir(out) if not n.startswith(".")}
    assert visible == {"report.json"}
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "failed: posture QP infeasible" and "ergonomics" not in report


def test_an_interrupted_run_leaves_no_report(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    out = tmp_path / "o"
    assert main(["run", str(DEFAULT_YAML), "--out", str(out), *QUICK]) == 0
    _fail_posture(monkeypatch, KeyboardInterrupt())
    assert main(["run", str(DEFAULT_YAML), "--out", str(out), *QUICK]) == 130
    assert not [n for n in os.listdir(out) if not n.startswith(".")]
    assert ".ergotasks-partial" not in os.listdir(out)


def test_a_second_run_into_the_same_out_is_refused(tmp_path: Path, capsys) -> None:
    from ergotasks.io.output import OutputDir

    out = tmp_path / "o"
    with OutputDir(out, "report.json"):  # a first run, still writing
        assert main(["run", str(DEFAULT_YAML), "--out", str(out), *QUICK]) == 2
    err = _one_error_line(capsys)
    assert f"{out}: another ergotasks run (pid {os.getpid()}) is writing into this" in err
    assert main(["run", str(DEFAULT_YAML), "--out", str(out), *QUICK]) == 0


@pytest.mark.parametrize(
    ("exc", "code", "fragment"),
    [
        (IsADirectoryError(21, "Is a directory", "/x/y"), 2, "/x/y: cannot use this path: Is a"),
        (OSError(28, "No space left on device", "/x/r"), 1, "/x/r: cannot use this path: No space"),
        (ZeroDivisionError("division by zero"), 1, "internal error: ZeroDivisionError: division"),
    ],
)
def test_unexpected_errors_are_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exc, code: int, fragment: str, capsys
) -> None:
    monkeypatch.delenv("ERGOTASKS_DEBUG", raising=False)
    _fail_posture(monkeypatch, exc)
    assert main(["run", str(DEFAULT_YAML), "--out", str(tmp_path / "o"), *QUICK]) == code
    assert fragment in _one_error_line(capsys)


def test_optimize_out_that_is_a_file_exits_2(tmp_path: Path, capsys) -> None:
    from ergotasks.io.recording import write_csv
    from ergotasks.io.synthetic import synthetic_cocarry

    rec = write_csv(synthetic_cocarry(height=1.74)[0], tmp_path / "rec.csv")
    (tmp_path / "f").write_text("x")
    assert main(["optimize", str(rec), "--frame", "0", "--out", str(tmp_path / "f")]) == 2
    assert f"{tmp_path / 'f'}: exists and is not a directory" in _one_error_line(capsys)
    out = tmp_path / "o"
    assert main(["optimize", str(rec), "--frame", "0", "--out", str(out)]) == 0
    assert {n for n in os.listdir(out) if not n.startswith(".")} == {"posture.json", "posture.png"}


# ------------------------------------------------------------------------------ whole body
TRUNK_SCENARIO = REPO / "scenarios" / "hrc_box_flexed_trunk.yaml"


@pytest.fixture(scope="module")
def trunk_run(tmp_path_factory) -> tuple[Path, dict]:
    """The shipped whole-body scenario, a short simulation, no muscles (needs no ../shared)."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("trunk")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(
            ["run", str(TRUNK_SCENARIO), "--out", str(out), "--no-muscles", "--duration", "1.5"]
        )
    assert code == 0
    report = json.loads((out / "report.json").read_text())
    t = report["trunk"]
    line = f"hrc_box_flexed_trunk: REBA {t['reba_score_init']} -> {t['reba_score_opt']} (trunk "
    assert line in printed.getvalue()
    return out, report


def test_trunk_run_reports_the_whole_body(trunk_run) -> None:
    from ergotasks.human.arm import JOINT_LIMITS
    from ergotasks.posture.trunk import TRUNK_LOWER, TRUNK_UPPER

    out, report = trunk_run
    trunk, posture = report["trunk"], report["posture"]
    assert report["status"] == "ok" and report["simulation"]["status"] == "ok"
    assert posture["trunk"] is True and posture["status"] in ("converged", "max_iterations")
    for key in ("reba_score_init", "reba_score_opt", "reba_init", "reba_opt"):
        assert trunk[key] == posture[key]
    assert trunk["reba_init"]["reba_score"] == trunk["reba_score_init"]
    for part in ("trunk_flexion_deg", "reba_trunk", "reba_neck", "reba_legs", "reba_table_a"):
        assert part in trunk["reba_opt"]
    assert trunk["trunk_deg"]["initial"] == pytest.approx(
        {"flexion": 50.0, "lateral_bending": 8.0, "axial_rotation": 0.0}
    )
    # the optimum is feasible and no worse than the start
    theta = np.array(list(posture["q_opt"]["trunk"].values()))
    assert np.all(theta >= TRUNK_LOWER - 1e-9) and np.all(theta <= TRUNK_UPPER + 1e-9)
    for side in ("left", "right"):
        q = np.array(posture["q_opt"][side])
        assert np.all(q >= JOINT_LIMITS[:, 0] - 1e-9) and np.all(q <= JOINT_LIMITS[:, 1] + 1e-9)
    band = abs(posture["after"]["wrist_distance_m"] - posture["before"]["wrist_distance_m"])
    assert band <= posture["parameters"]["eps"] + 1e-6
    assert posture["cost_opt"] <= posture["cost_init"]
    assert "body" in posture["points_opt"]
    assert (out / "posture.png").stat().st_size > 10_000 and (out / "scene.html").is_file()


def test_trunk_run_robot_targets_follow_the_new_shoulders(trunk_run) -> None:
    from ergotasks.scenario import load, resolve

    _, report = trunk_run
    posture = report["posture"]
    obj = np.array(report["robot_targets"]["object_pose"])
    grasps = report["scene"]["human_grasps_m"]
    carried = np.array([obj[:3, :3] @ grasps[s] + obj[:3, 3] for s in ("left", "right")])
    wrists = np.array([posture["wrist_opt"][s] for s in ("left", "right")])
    # the wrists at q_opt with the torso left where it was (not what the targets follow)
    subject = resolve(load(TRUNK_SCENARIO)).subject
    q = {s: np.array(posture["q_opt"][s]) for s in ("left", "right")}
    fk = subject.model.fk(q["left"], q["right"])
    fixed = subject.torso.to_world(np.stack([fk[s].wrist for s in ("left", "right")]))
    assert np.linalg.norm(fixed - wrists, axis=1).min() > 0.1  # the shoulders moved
    tol = max(report["scene"]["grasp_offsets_m"]) + posture["parameters"]["eps"] + 1e-6
    assert np.linalg.norm(carried - wrists, axis=1).max() <= tol


def test_trunk_on_an_arms_only_subject_exits_2_naming_the_key(tmp_path: Path, capsys) -> None:
    code = main(
        ["run", str(REPO / "scenarios" / "default.yaml"), "--out", str(tmp_path / "o"),
         "--set", "optimization.trunk=true"]
    )  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "optimization.trunk: needs a whole-body subject" in err
    assert not (tmp_path / "o").exists()


def test_trunk_on_an_arms_only_recording_exits_2_naming_the_file(tmp_path: Path, capsys) -> None:
    from ergotasks.io.recording import write_csv
    from ergotasks.io.synthetic import synthetic_cocarry

    csv = write_csv(synthetic_cocarry(height=1.74)[0], tmp_path / "arms.csv")
    code = main(
        ["run", str(REPO / "scenarios" / "recording_frame.yaml"), "--out", str(tmp_path / "o"),
         "--recording", str(csv), "--set", "optimization.trunk=true", "--no-sim"]
    )  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress lines
    assert err.startswith("ergotasks run: error: ") and "subject.recording: " in err
    assert str(csv) in err and "full-body recording" in err
