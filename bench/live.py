"""Benchmark: ``ergotasks stream`` -> ``ergotasks live`` on loopback, 600 frames at 120 Hz.

The sender is a separate process (``ergotasks stream RECORDING --to URL --rate 120 --frames
600``), the receiver runs here (:func:`ergotasks.live.run_live`, robot targets of
``scenarios/default.yaml``, targets published on a second loopback socket), with the human
model ``assess`` measures on the recording (``--model-from``), so the optimised angles can
be compared with ``assess --optimize`` (run here first: the baseline, timed per frame).

Before the runs, the handler alone: the same frames decoded, computed
(:meth:`LiveProcessor.compute`) and encoded in this process without sockets, timed with
``time.thread_time`` (CPU of this thread: on a loaded machine the wall-clock latency is mostly
waiting for a core, this is not).

Printed per run, then:
  RESULT live_handled <frames handled of 600, median over runs> frames
  RESULT live_latency_p50_ms <median over runs> ms
  RESULT live_latency_p99_ms <median over runs> ms  (receipt of a frame -> its targets sent)
  RESULT live_handler_cpu_p50_ms <median CPU per frame, receipt to published message> ms
  RESULT live_handler_cpu_p99_ms <its 99th percentile> ms
  RESULT live_opt_q_max_diff <max |opt_q live - opt_q assess --optimize| over runs> rad
         (runs that dropped frames are compared with the online optimisation of the handled
         frames instead, since a skipped frame changes the warm start)

Run: .venv/bin/python bench/live.py [RECORDING] [--runs N] [--frames 600] [--rate 120]
"""

from __future__ import annotations

import argparse
import csv
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ergotasks.assess import add_online_optimisation, assess_recording
from ergotasks.human.ik import model_from_markers, solve_ik
from ergotasks.io.recording import MARKER_NAMES, read_csv
from ergotasks.live import LiveOptions, LiveProcessor, run_live, scenario_grasps
from ergotasks.live.live import _defaults
from ergotasks.live.schema import decode_markers, encode_markers, encode_targets
from ergotasks.posture.online import optimize_recording

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO.parent / "shared" / "data" / "cocarry_demo_subject1.csv"
OPT_Q = [f"opt_q_{s}{i}" for s in "lr" for i in range(1, 5)]


def free_url() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def handler_cpu_ms(recording, options: LiveOptions, frames: int) -> np.ndarray:
    """CPU time [ms] per frame of decode, :meth:`LiveProcessor.compute` and encode (what
    ``live`` does between a frame's receipt and its publication), frames 0..frames-1."""
    n = min(frames, recording.n_frames)
    messages = [
        encode_markers(
            k, recording.time[k], {m: recording.markers[m][k] for m in MARKER_NAMES},
            sent_unix_s=0.0,
        )
        for k in range(n)
    ]  # fmt: skip
    proc = LiveProcessor(options)
    proc.warm_up()
    out = np.empty(n)
    for k, data in enumerate(messages):
        t0 = time.thread_time()
        frame = decode_markers(data)
        handled = proc.compute(frame)
        encode_targets(
            frame, status=handled.status, reason=handled.reason, latency_ms=0.0,
            **_defaults(handled.targets, proc),
        )  # fmt: skip
        out[k] = 1e3 * (time.thread_time() - t0)
        proc.row(handled)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--frames", type=int, default=600)
    parser.add_argument("--rate", type=float, default=120.0)
    args = parser.parse_args()
    recording = read_csv(args.recording)
    t0 = time.perf_counter()
    assessment = assess_recording(recording)
    add_online_optimisation(assessment)
    base_ms = 1e3 * (time.perf_counter() - t0) / recording.n_frames
    ref = np.stack([assessment.columns[c] for c in OPT_Q], axis=1)
    print(f"baseline assess --optimize: {base_ms:.2f} ms per frame (whole recording, offline)")
    model = model_from_markers(recording)
    grasps = scenario_grasps(REPO / "scenarios" / "default.yaml")
    cpu = handler_cpu_ms(recording, LiveOptions(model=model, grasps=grasps), args.frames)
    print(f"handler CPU per frame: p50 {np.median(cpu):.2f}, p99 {np.percentile(cpu, 99):.2f} ms")
    exe = [sys.executable, "-m", "ergotasks.cli"]
    handled, p50, p99, diffs = [], [], [], []
    for run in range(args.runs):
        url, pub = free_url(), free_url()
        with tempfile.TemporaryDirectory() as tmp:
            sender = subprocess.Popen(
                [*exe, "stream", str(args.recording), "--to", url, "--rate", str(args.rate),
                 "--frames", str(args.frames)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
            options = LiveOptions(
                frames=args.frames, model=model, grasps=grasps, publish=pub, timeout_s=5.0
            )
            summary = run_live(url, tmp, options, log=lambda m: None)
            sender.wait(60)
            with (Path(tmp) / "live.csv").open(newline="") as fh:
                rows = list(csv.DictReader(fh))
        frames = [int(r["frame"]) for r in rows]
        q = np.array([[float(r[c]) for c in OPT_Q] for r in rows])
        if summary["dropped_frames"] == 0:
            diff = float(np.max(np.abs(q - ref[frames])))
            against = "assess --optimize"
        else:
            online = optimize_recording(solve_ik(recording), frames=frames)
            diff = float(np.max(np.abs(q - online.q_opt)))
            against = "online optimisation of the handled frames"
        handled.append(summary["frames"])
        p50.append(summary["latency_p50_ms"])
        p99.append(summary["latency_p99_ms"])
        diffs.append(diff)
        print(
            f"run {run}: {summary['frames']} handled, {summary['late_frames']} late, "
            f"{summary['missing_frames']} missing; latency p50 {summary['latency_p50_ms']:.2f} "
            f"p99 {summary['latency_p99_ms']:.2f} max {summary['latency_max_ms']:.2f} ms; "
            f"opt_q vs {against}: {diff:.1e} rad",
            flush=True,
        )
    print(f"RESULT live_handled {int(np.median(handled))} frames")
    print(f"RESULT live_latency_p50_ms {np.median(p50):.2f} ms")
    print(f"RESULT live_latency_p99_ms {np.median(p99):.2f} ms")
    print(f"RESULT live_handler_cpu_p50_ms {np.median(cpu):.2f} ms")
    print(f"RESULT live_handler_cpu_p99_ms {np.percentile(cpu, 99):.2f} ms")
    print(f"RESULT live_opt_q_max_diff {max(diffs):.1e} rad")
    return 0


if __name__ == "__main__":
    sys.exit(main())
