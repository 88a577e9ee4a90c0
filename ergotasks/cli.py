"""The ``ergotasks`` command line.

Every error the user can cause ends in a one-line message on stderr and a non-zero exit code
(2 for bad input), never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from ergotasks.exceptions import ErgotasksError, InputError, one_line
from ergotasks.io.output import OutputDir, os_error
from ergotasks.posture.problem import DEFAULTS as POSTURE_DEFAULTS


def _vector(text: str) -> np.ndarray:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,z numbers, got {text!r}") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected 3 comma-separated numbers, got {text!r}")
    return np.array(values)


def _positive_length(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a length in metres, got {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a length > 0 m, got {text!r}")
    return value


def _up_axis(text: str) -> np.ndarray:
    from ergotasks.human.torso import up_vector

    try:
        return up_vector(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _add_recording_options(parser: argparse.ArgumentParser) -> None:
    from ergotasks.human.ik import MAX_IK_RESIDUAL
    from ergotasks.human.torso import UP_AXES

    parser.add_argument(
        "--up",
        type=_up_axis,
        default=None,
        metavar="AXIS",
        help=f"the recording's vertical axis: {', '.join(UP_AXES)} (default z; a BVH file, "
        "y up by convention, is turned to z up unless --up names another axis)",
    )
    parser.add_argument(
        "--max-residual",
        type=_positive_length,
        default=MAX_IK_RESIDUAL,
        metavar="M",
        help=f"frames whose IK residual exceeds it [m] are invalid (default {MAX_IK_RESIDUAL:g})",
    )
    _add_reader_options(parser)


def _add_reader_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--units",
        choices=("m", "cm", "mm", "auto"),
        default=None,
        help="length unit of the recording; auto: the file's (C3D POINT:UNITS, TRC Units), "
        "else from segment lengths (default: the file's; metres for CSV, auto for BVH)",
    )
    _add_markers(parser)


def _add_markers(parser: argparse.ArgumentParser) -> None:
    from ergotasks.io.markers import BUILTIN_SETS

    parser.add_argument(
        "--markers",
        default=None,
        metavar="NAME|MAP.yaml",
        help=f"marker set: {', '.join(BUILTIN_SETS)} or a mapping YAML (joint centre -> "
        "labels); default: ergotasks' or BVH joint names, recognised from the labels",
    )


def _note(message: str) -> None:
    print(f"note: {message}", file=sys.stderr)


def _read(args: argparse.Namespace, path: str | None = None):  # noqa: ANN202 (io.markers.Marked)
    """The recording of ``args`` (``path`` or ``args.recording``) in metres through its
    marker set (:func:`ergotasks.io.markers.read_marked`), with the reader's notes and the
    estimate's summary line on stderr; ``args.up`` becomes the vertical to use (z unless
    given)."""
    from ergotasks.io.markers import read_marked

    up = getattr(args, "up", None)
    marked = read_marked(
        path or args.recording,
        getattr(args, "units", None),
        getattr(args, "markers", None),
        up,
        on_message=_note,
    )
    if hasattr(args, "up") and up is None:
        args.up = np.array([0.0, 0.0, 1.0])
    line = marked.report.summary_line()
    if line:
        print(line, file=sys.stderr)
    return marked


def _cmd_assess(args: argparse.Namespace) -> int:
    from ergotasks.assess import run_assess

    marked = _read(args)
    recording = marked.recording
    with OutputDir(Path(args.out), "summary.json") as od:  # summary.json moved in last
        summary = run_assess(
            recording,
            od.path,
            _load_direction(args),
            optimize=args.optimize,
            backend=args.backend,
            up=args.up,
            max_residual=args.max_residual,
            marker_report=marked.report.to_dict(),
        )
        od.commit()
    for w in summary["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    _print_summary(summary, Path(args.out))
    return 0


def _cmd_optimize(args: argparse.Namespace) -> int:
    from ergotasks.human.ik import solve_ik, vertical_warning
    from ergotasks.human.torso import TorsoFrame
    from ergotasks.io.recording import time_warnings
    from ergotasks.posture.backends import optimize_posture
    from ergotasks.posture.problem import PostureProblem
    from ergotasks.viz.plots import plot_posture

    marked = _read(args)
    recording = marked.recording
    suspicious = vertical_warning(recording, args.up)
    warnings = [*time_warnings(recording), *([suspicious] if suspicious else [])]
    for w in [*warnings, *marked.report.warnings]:
        print(f"warning: {w}", file=sys.stderr)
    params = {
        k: getattr(args, k)
        for k in ("alpha", "beta", "gamma", "m0", "eps", "variant", "reading")
        if getattr(args, k) is not None
    }
    if args.trunk:  # the trunk joints as variables too (ergotasks.posture.trunk)
        return _optimize_trunk(args, recording, params)
    ik = solve_ik(recording, up=args.up, max_residual=args.max_residual)
    # the frame's own body (its shoulders): the band holds between the recorded wrists
    problem = PostureProblem.from_ik(ik, args.frame, _load_direction(args), recording, **params)
    result = optimize_posture(problem, args.backend)
    k = args.frame % ik.n_frames
    torso = TorsoFrame(ik.torso.origin[k], ik.torso.rotation[k])
    out = Path(args.out)
    data = result.to_dict(torso)
    data["recording"] = recording.source
    data["frame"] = k
    data["time_s"] = float(recording.time[k])
    with OutputDir(out, "posture.json") as od:
        plot_posture(data, od.path / "posture.png")
        od.commit(json.dumps(data, indent=1))
    print(
        f"frame {k}: {result.status} ({result.backend}, {result.iterations} iterations, "
        f"{1e3 * result.solve_time_s:.1f} ms): worst-arm {problem.variant} score "
        f"{data['score_init']:.3f} -> {data['score_opt']:.3f}, manipulability deviation "
        f"{data['manipulability_deviation_init']:.3f} -> "
        f"{data['manipulability_deviation_opt']:.3f} 1/m"
    )
    print(f"wrote {out / 'posture.json'}, {out / 'posture.png'}")
    return 0 if result.ok else 1


def _optimize_trunk(args: argparse.Namespace, recording, params: dict) -> int:
    """``optimize --trunk``: posture.json with q_opt.trunk and the full REBA, posture.png."""
    from ergotasks.posture.trunk import optimize_recording_frame
    from ergotasks.viz.plots import plot_posture

    if args.trunk_weight is not None:
        params["trunk_weight"] = args.trunk_weight
    result, data = optimize_recording_frame(
        recording, args.frame, _load_direction(args), args.backend, args.up,
        args.max_residual, **params,
    )  # fmt: skip
    k = args.frame % recording.n_frames
    data["recording"] = recording.source
    data["frame"] = k
    data["time_s"] = float(recording.time[k])
    out = Path(args.out)
    with OutputDir(out, "posture.json") as od:
        plot_posture(data, od.path / "posture.png")
        od.commit(json.dumps(data, indent=1))
    r0, r1 = data["reba_init"], data["reba_opt"]
    print(
        f"frame {k}: {result.status} ({result.backend}, {result.iterations} iterations, "
        f"{1e3 * result.solve_time_s:.1f} ms): trunk flexion {r0['trunk_flexion_deg']:.1f} -> "
        f"{r1['trunk_flexion_deg']:.1f} deg, side bending {r0['trunk_side_bending_deg']:.1f} -> "
        f"{r1['trunk_side_bending_deg']:.1f} deg; REBA trunk {r0['reba_trunk']} -> "
        f"{r1['reba_trunk']}, REBA score {data['reba_score_init']} -> {data['reba_score_opt']}; "
        f"worst-arm score {data['score_init']:.3f} -> {data['score_opt']:.3f}"
    )
    print(f"wrote {out / 'posture.json'}, {out / 'posture.png'}")
    return 0 if result.ok else 1


def _cmd_run(args: argparse.Namespace) -> int:
    from ergotasks.runner import RunOptions, run_folder, run_scenario
    from ergotasks.scenario import load, parse_override

    overrides = dict(parse_override(o) for o in args.set)
    if args.recording is not None:
        overrides["subject.recording.file"] = args.recording
    if args.duration is not None and not (args.duration > 0):
        raise InputError(f"--duration must be > 0 s, got {args.duration}")
    if args.duration is not None:
        overrides["simulation.duration"] = args.duration
    options = RunOptions(
        simulate=not args.no_sim,
        muscles=not args.no_muscles,
        meshcat=args.meshcat,
        duration=args.duration,
    )
    if not args.scenario or not args.out:
        raise InputError("the scenario path and --out must not be empty")
    target, out = Path(args.scenario), Path(args.out)
    if target.is_dir():
        rows = run_folder(target, out, options, overrides or None)
        status = [str(r.get("status", "")) for r in rows]
        invalid = [s.removeprefix("invalid: ") for s in status if s.startswith("invalid")]
        failed = [s.removeprefix("error: ") for s in status if s.startswith("error")]
        summary = out / "summary.md"
        print(
            f"ran {len(rows)} scenarios ({len(invalid)} refused as invalid, {len(failed)} "
            f"failed): {summary}"
        )
        if invalid:
            raise InputError(
                f"{len(invalid)} of {len(rows)} scenarios refused (the others ran); first: "
                f"{one_line(invalid[0], 300)}; all in {summary}"
            )
        if failed:
            raise ErgotasksError(
                f"{len(failed)} of {len(rows)} scenarios failed; first: "
                f"{one_line(failed[0], 300)}; all in {summary}"
            )
        return 0
    scenario = load(target, overrides=overrides or None)
    report = run_scenario(scenario, out, options)
    erg = report["ergonomics"]
    print(
        f"{scenario.name}: worst-arm {erg['variant']} score {erg['initial']:.3f} -> "
        f"{erg['optimized']:.3f}; simulation: {report['simulation'].get('status')}"
    )
    if "trunk" in report:  # optimization.trunk: the whole-body REBA
        t = report["trunk"]
        print(
            f"{scenario.name}: REBA {t['reba_score_init']} -> {t['reba_score_opt']} (trunk "
            f"{t['reba_init']['reba_trunk']} -> {t['reba_opt']['reba_trunk']}, neck "
            f"{t['reba_init']['reba_neck']} -> {t['reba_opt']['reba_neck']})"
        )
    for w in report["warnings"]:
        print(f"warning: {w}")
    print(f"wrote {out / 'report.json'} and plots in {out}")
    return 0


def _cmd_paper(args: argparse.Namespace) -> int:
    from ergotasks.paper import run_paper

    out = Path(args.out)
    rows = run_paper(Path(args.scenarios), out, simulate=args.simulate)
    missing = [r for r in rows if r["ergotasks"] is None]
    print(f"{len(rows)} paper figures, {len(missing)} without an ergotasks value")
    print(f"wrote {out / 'paper.md'} and {out / 'paper.json'}")
    return 1 if missing else 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from ergotasks.assess import run_assess
    from ergotasks.io.recording import write_csv
    from ergotasks.io.synthetic import synthetic_cocarry

    out = Path(args.out)
    recording, _, _ = synthetic_cocarry(height=args.height)
    with OutputDir(out, "summary.json") as od:  # summary.json moved in last
        write_csv(recording, od.path / "demo_recording.csv")
        print(
            f"demo: synthetic two-handed lift of a {args.height:.2f} m subject -> "
            f"{out / 'demo_recording.csv'}"
        )
        summary = run_assess(recording, od.path)
        od.commit()
    _print_summary(summary, out)
    return 0


def _cmd_batch(args: argparse.Namespace) -> int:
    from ergotasks.batch import ClusterOptions, run_batch

    options = ClusterOptions(args.workers, args.scheduler, args.memory_limit)
    out = Path(args.out)
    rows = run_batch(
        args.input,
        out,
        options,
        optimize=args.optimize,
        sweep_file=args.sweep,
        load_direction=args.load_direction,
        backend=args.backend,
        progress=not args.no_progress,
        units=args.units,
        markers=args.markers,
    )
    failed = [r for r in rows if r["status"].startswith("error")]
    for r in rows:
        if r["status"] != "ok":
            print(f"{r['recording']} (set {r['param_set']}): {r['status']}", file=sys.stderr)
    ok = sum(r["status"] == "ok" for r in rows)
    print(
        f"batch: {len(rows)} jobs, {ok} ok, {len(rows) - ok - len(failed)} skipped, "
        f"{len(failed)} failed; "
        f"wrote {out / 'recordings.csv'}, {out / 'summary.md'}"
    )
    return 1 if failed else 0


def _cmd_stream(args: argparse.Namespace) -> int:
    from ergotasks.live import stream_recording

    recording = _read(args).recording
    stream_recording(
        recording,
        args.to,
        rate=args.rate,
        frames=args.frames,
        wait_s=args.wait,
        log=lambda m: print(m, file=sys.stderr),
    )
    return 0


def _cmd_live(args: argparse.Namespace) -> int:
    from ergotasks.human.ik import model_from_markers
    from ergotasks.live import LiveOptions, run_live, scenario_grasps

    model = None
    if args.model_from:
        model = model_from_markers(_read(args, args.model_from).recording)
    options = LiveOptions(
        frames=args.frames,
        timeout_s=args.timeout,
        start_timeout_s=args.start_timeout,
        load_direction=None if args.load_direction is None else tuple(args.load_direction),
        grasps=scenario_grasps(args.scenario) if args.scenario else None,
        model=model,
        publish=args.publish,
    )
    out = Path(args.out)
    scene = view = None
    if args.meshcat:
        from ergotasks.live.live import scenario_object_size
        from ergotasks.live.view import LiveView
        from ergotasks.viz.meshcat_scene import Scene

        scene = Scene()
        scene.open_viewer()
        print(f"live: meshcat scene at {scene.visualizer.url()}", file=sys.stderr)
        size = scenario_object_size(args.scenario) if args.scenario else None
        view = LiveView(scene, size)
    try:
        s = run_live(args.source, out, options, log=lambda m: print(m, file=sys.stderr), view=view)
    finally:
        if scene is not None:
            scene.close()
    p50, p99 = s["latency_p50_ms"], s["latency_p99_ms"]
    print(
        f"live: {s['frames']} frames handled, {s['dropped_frames']} dropped, "
        f"{s['held_frames']} held, {sum(s['malformed_messages'].values())} malformed; latency "
        + (f"p50 {p50:.2f} ms, p99 {p99:.2f} ms" if p50 is not None else "n/a")
        + f"; wrote {out / 'live.csv'}, {out / 'summary.json'}"
    )
    if s["ended"] == "stalled":
        print(
            f"ergotasks live: error: no message from {args.source} for "
            f"{args.timeout if s['frames'] else args.start_timeout:g} s (stream stalled or "
            "sender gone); the files hold every frame handled",
            file=sys.stderr,
        )
        return 1
    if s["ended"] == "interrupted":
        print("ergotasks live: interrupted; the files hold every frame handled", file=sys.stderr)
        return 130
    return 0


def _cmd_natnet(args: argparse.Namespace) -> int:
    from ergotasks.live.natnet import bridge_natnet

    bridge_natnet(
        args.server,
        args.to,
        local=args.local,
        command_port=args.command_port,
        markers=args.markers,
        up=args.up,
        frames=args.frames,
        wait_s=args.wait,
        timeout_s=args.timeout,
        log=lambda m: print(m, file=sys.stderr),
    )
    return 0


def _print_summary(summary: dict, out: Path) -> None:
    s = summary["scores"]["linear"]
    print(
        f"{summary['frames']} frames, {summary['bad_frames']} bad; "
        f"IK residual max {summary['max_ik_residual_m']:.2e} m; "
        f"worst-arm linear score mean {s['mean_worst']:.3f}, max {s['max_worst']:.3f}"
    )
    if "optimized" in summary:
        for variant, s in summary["optimized"].items():
            print(
                f"optimised online: worst-arm {variant} score mean {s['mean_worst']:.3f}, "
                f"max {s['max_worst']:.3f}; median solve "
                f"{summary['optimize']['median_solve_time_ms']:.2f} ms per frame"
            )
    print(f"wrote {out / 'frames.csv'}, {out / 'summary.json'}, {out / 'scores.png'}")


def _load_direction(args: argparse.Namespace) -> np.ndarray:
    """``--load-direction``, by default the vertical (``--up``)."""
    return args.up if args.load_direction is None else args.load_direction


def _add_load_direction(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--load-direction",
        type=_vector,
        default=None,
        metavar="X,Y,Z",
        help="load direction in the world frame (default: the vertical, --up)",
    )


def _add_backend(parser: argparse.ArgumentParser, help_text: str) -> None:
    from ergotasks.posture.backends import BACKENDS

    parser.add_argument("--backend", choices=tuple(BACKENDS), default="placo", help=help_text)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``ergotasks`` command."""
    parser = argparse.ArgumentParser(
        prog="ergotasks", description="Ergonomic human-robot co-carrying."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("assess", help="IK, ergonomic scores and manipulability of a recording")
    p.add_argument(
        "recording",
        help="marker recording: CSV (time_s, {left,right}_{shoulder,elbow,wrist}_{x,y,z}), "
        ".c3d or .trc (points labelled with those joint names) or .bvh (common joint names)",
    )
    p.add_argument("--out", required=True, help="output directory")
    _add_load_direction(p)
    p.add_argument(
        "--optimize",
        action="store_true",
        help="also re-optimise every frame online (eq. 8, warm-started), adding opt_* columns",
    )
    _add_backend(p, "posture back end for --optimize (default placo)")
    _add_recording_options(p)
    p.set_defaults(func=_cmd_assess)
    p = sub.add_parser("optimize", help="optimise the posture of one frame of a recording (eq. 8)")
    p.add_argument("recording", help="marker recording (CSV, .c3d, .trc, .bvh, as for assess)")
    p.add_argument(
        "--frame", type=int, required=True, help="frame index (0-based; negative from the end)"
    )
    p.add_argument("--out", required=True, help="output directory")
    for name, unit in (
        ("alpha", ""),
        ("beta", " [m^2]"),
        ("gamma", " [1/rad^2]"),
        ("m0", " [1/m]"),
        ("eps", " [m]"),
    ):
        p.add_argument(
            f"--{name}",
            type=float,
            default=None,
            help=f"{name}{unit} (default {POSTURE_DEFAULTS[name]})",
        )
    p.add_argument(
        "--variant",
        choices=("paper", "linear", "banded"),
        default=None,
        help=f"continuous score (default {POSTURE_DEFAULTS['variant']})",
    )
    p.add_argument(
        "--reading",
        choices=("axis", "radius"),
        default=None,
        help=f"manipulability reading (default {POSTURE_DEFAULTS['reading']})",
    )
    _add_backend(p, "solver back end (default placo)")
    p.add_argument(
        "--trunk",
        action="store_true",
        help="also optimise the trunk joints (flexion, lateral bending, axial rotation) with the "
        "continuous REBA trunk score; needs a full-body recording",
    )
    p.add_argument(
        "--trunk-weight",
        type=float,
        default=None,
        help="weight of the trunk score with --trunk (default 1.0)",
    )
    _add_load_direction(p)
    _add_recording_options(p)
    p.set_defaults(func=_cmd_optimize)
    p = sub.add_parser("run", help="run a scenario (or every scenario of a folder) end to end")
    p.add_argument("scenario", help="scenario YAML file, or a folder of them")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-sim", action="store_true", help="skip the MuJoCo simulation")
    p.add_argument("--no-muscles", action="store_true", help="skip the muscle activation estimate")
    p.add_argument(
        "--meshcat", action="store_true", help="show the scene on a local Meshcat server"
    )
    p.add_argument("--duration", type=float, default=None, help="simulated duration [s]")
    p.add_argument(
        "--recording",
        default=None,
        help="recording file for scenarios with subject.recording.file: null",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario value, e.g. --set optimization.beta=0.5",
    )
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("paper", help="the paper's figures beside ergotasks' on its scenarios")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--scenarios",
        default=str(Path(__file__).resolve().parents[1] / "scenarios"),
        help="folder of the shipped scenarios (default: the repository's scenarios/)",
    )
    p.add_argument(
        "--simulate", action="store_true", help="also run the MuJoCo co-carry of each scenario"
    )
    p.set_defaults(func=_cmd_paper)
    p = sub.add_parser("batch", help="assess (and optimise) many recordings in parallel on Dask")
    p.add_argument("input", help="folder of recordings (recursive), a glob, or one file")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="use an existing Dask cluster, e.g. tcp://host:8786 (default: a local cluster)",
    )
    p.add_argument(
        "--memory-limit",
        default="4GiB",
        help="memory bound of each local worker (default 4GiB)",
    )
    p.add_argument(
        "--optimize", action="store_true", help="also re-optimise every frame online (eq. 8)"
    )
    p.add_argument(
        "--sweep",
        default=None,
        metavar="FILE",
        help="YAML grid of eq. 8 parameters, one row per recording and set (implies --optimize)",
    )
    _add_backend(p, "posture back end for --optimize (default placo)")
    _add_reader_options(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_load_direction(p)
    p.set_defaults(func=_cmd_batch)
    p = sub.add_parser("stream", help="replay a recording as a live marker stream (ZeroMQ)")
    p.add_argument("recording", help="marker recording (CSV, C3D, TRC or BVH)")
    p.add_argument("--to", required=True, metavar="URL", help="tcp://HOST:PORT to bind")
    _add_reader_options(p)
    p.add_argument(
        "--rate", type=float, default=None, help="frames per second (default: the time stamps)"
    )
    p.add_argument("--frames", type=int, default=None, help="send only the first N frames")
    p.add_argument(
        "--wait", type=float, default=30.0, help="wait for a subscriber up to S s (default 30)"
    )
    p.set_defaults(func=_cmd_stream)
    p = sub.add_parser(
        "live", help="optimise the posture and robot targets of a live marker stream"
    )
    p.add_argument("--from", dest="source", required=True, metavar="URL", help="stream address")
    p.add_argument("--out", required=True, help="output directory (live.csv, summary.json)")
    p.add_argument("--frames", type=int, default=None, help="stop after N frames")
    p.add_argument(
        "--scenario", default=None, metavar="FILE", help="scenario whose object's grasps give "
        "the robot targets (default: no robot targets)"
    )  # fmt: skip
    p.add_argument(
        "--publish", default=None, metavar="URL", help="tcp://HOST:PORT to publish targets on"
    )
    p.add_argument(
        "--model-from",
        default=None,
        metavar="RECORDING",
        help="measure the human model from this recording (default: the first usable frame)",
    )
    _add_reader_options(p)
    p.add_argument(
        "--timeout", type=float, default=2.0, help="stall timeout after the first frame [s]"
    )
    p.add_argument("--start-timeout", type=float, default=30.0, help="wait for the first frame [s]")
    p.add_argument(
        "--meshcat", action="store_true", help="show the live scene on a local Meshcat server"
    )
    _add_load_direction(p)
    p.set_defaults(func=_cmd_live)
    p = sub.add_parser(
        "natnet", help="publish an OptiTrack NatNet stream (Motive, unicast) as a marker stream"
    )
    p.add_argument("--server", required=True, metavar="HOST", help="Motive's address")
    p.add_argument("--to", required=True, metavar="URL", help="tcp://HOST:PORT to bind")
    p.add_argument(
        "--local", default="127.0.0.1", metavar="HOST", help="this machine's address (default "
        "127.0.0.1)"
    )  # fmt: skip
    p.add_argument("--command-port", type=int, default=1510, help="NatNet command port (1510)")
    _add_markers(p)
    p.add_argument(
        "--up",
        type=_up_axis,
        default=None,
        metavar="AXIS",
        help="the stream's vertical (default: the skeleton's Hip-to-Head axis, else y)",
    )
    p.add_argument("--frames", type=int, default=None, help="stop after N frames")
    p.add_argument(
        "--wait", type=float, default=30.0, help="wait for a subscriber and the server [s]"
    )
    p.add_argument("--timeout", type=float, default=2.0, help="stall timeout [s] (default 2)")
    p.set_defaults(func=_cmd_natnet)
    p = sub.add_parser("demo", help="assess a bundled synthetic recording (no input needed)")
    p.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    p.add_argument("--height", type=float, default=1.74, help="subject height [m]")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ergotasks`` console script.

    Exit codes: 0 done, 1 the run failed (solver, simulation, full disk; or a folder run with a
    failed scenario), 2 bad input (arguments, files, scenario keys, output paths), 130
    interrupted. Every error is one line on stderr naming the file, key or path; never a
    traceback (``ERGOTASKS_DEBUG=1`` re-raises an unexpected error to show one).
    """
    parser = build_parser()
    args = parser.parse_args(argv)

    def error(message: object, code: int) -> int:
        print(one_line(f"ergotasks {args.command}: error: {message}"), file=sys.stderr)
        return code

    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        return error(exc, 2)
    except ErgotasksError as exc:
        return error(exc, 1)
    except OSError as exc:  # a path the commands did not check themselves
        err = os_error(exc, "use this path")
        return error(err, 2 if isinstance(err, InputError) else 1)
    except KeyboardInterrupt:
        print(f"ergotasks {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("ERGOTASKS_DEBUG"):
            raise
        return error(
            f"internal error: {type(exc).__name__}: {exc} (a bug in ergotasks: please report "
            "it with the command line; ERGOTASKS_DEBUG=1 shows the traceback)",
            1,
        )


if __name__ == "__main__":
    sys.exit(main())
