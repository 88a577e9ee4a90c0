"""``ergotasks live``: the online system of the paper on a live marker stream.

Per handled frame: IK with a fixed human model (:func:`ergotasks.human.ik.solve_frame_ik`),
the worst-arm score, eq. 8 warm-started from the previous frame's optimum (the rule of
:func:`ergotasks.posture.online.optimize_recording`: the previous optimum is the solver's
first iterate, reset after an unusable frame; one
:class:`~ergotasks.posture.backends.placo_backend.PlacoPostureSolver` for the whole stream),
the robot targets of the scenario's object (:func:`ergotasks.posegen.generate_robot_targets`),
one message on ``--publish`` and then (off the latency path) one row of ``live.csv``.

The human model is measured from the first usable frame (or from ``model_from``, a
recording). Its segment lengths are then fixed, as in ``assess`` (whose model is the median
over the whole recording), so a frame whose segments disagree by more than the IK tolerance
is invalid.

Frames (see :mod:`ergotasks.live.schema`):

* late: when several frames are waiting, only the newest is handled and the older ones are
  skipped and counted (``late_frames``), so the output never lags behind the stream;
* missing: a jump in frame numbers counts the frames never received (``missing_frames``);
  ``dropped_frames`` = late + missing;
* malformed messages are counted per kind and logged once per kind;
* invalid markers (``null``) or a failed IK: the row repeats the last good posture with
  ``status = "held"`` and the reason;
* a stream silent for ``timeout_s`` ends the run (``ended = "stalled"``); Ctrl-C ends it
  (``ended = "interrupted"``). Either way ``live.csv`` and ``summary.json`` are complete.
"""

from __future__ import annotations

import csv
import gc
import json
import math
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ergotasks.exceptions import ErgotasksError, InputError, import_dependency
from ergotasks.human.arm import SIDES
from ergotasks.human.ik import model_from_markers, solve_frame_ik
from ergotasks.human.model import HumanModel
from ergotasks.io.recording import MARKER_NAMES, Recording
from ergotasks.live.schema import MarkerFrame, MessageError, decode_markers, encode_targets
from ergotasks.live.stream import check_url
from ergotasks.metrics.manipulability import unit_direction
from ergotasks.posegen import generate_robot_targets, make_pose
from ergotasks.posture.problem import DEFAULTS, PostureProblem
from ergotasks.rotations import matrix_to_quat

#: Why a run ended (``summary.json`` ``ended``).
ENDINGS = ("frames", "end_of_stream", "stalled", "interrupted")


@dataclass(frozen=True)
class LiveOptions:
    """Settings of :func:`run_live`.

    Attributes:
        frames: Stop after this many frames (handled, late or missing); ``None``: at the end
            of the stream.
        timeout_s: Silence after the first frame that ends the run [s].
        start_timeout_s: Wait for the first frame [s].
        params: Eq. 8 parameters (:data:`ergotasks.posture.online.PARAMETERS`).
        load_direction: Load direction in the world [-]; ``None``: each frame's vertical (its
            ``up``).
        grasps: Robot hand poses in the object frame (left, right), 4x4 each; ``None``: no
            robot targets.
        model: Human model; ``None``: measured from the first usable frame.
        publish: ``tcp://HOST:PORT`` to bind the targets' PUB socket; ``None``: not published.
    """

    frames: int | None = None
    timeout_s: float = 2.0
    start_timeout_s: float = 30.0
    params: Mapping[str, Any] = field(default_factory=dict)
    load_direction: tuple[float, float, float] | None = None
    grasps: tuple[np.ndarray, np.ndarray] | None = None
    model: HumanModel | None = None
    publish: str | None = None

    def __post_init__(self) -> None:
        if self.frames is not None and not (isinstance(self.frames, int) and self.frames >= 1):
            raise InputError(f"--frames must be an integer >= 1, got {self.frames!r}")
        for name in ("timeout_s", "start_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be > 0 s, got {v!r}")
        if self.publish is not None:
            check_url(self.publish, "--publish")


def scenario_grasps(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Robot grasps (left, right; 4x4 in the object frame) of a scenario's object: its
    ``object.robot_grasps`` or the object's default grasps."""
    obj = _scenario_object(path)
    grasps = obj.robot_grasps or obj.default_robot_grasps()
    return grasps.side("left").matrix, grasps.side("right").matrix


def scenario_object_size(path: str | Path) -> tuple[float, float, float]:
    """Edge lengths [m] of a scenario's object."""
    return tuple(float(x) for x in _scenario_object(path).size)  # type: ignore[return-value]


def _scenario_object(path: str | Path) -> Any:
    from ergotasks.scenario import load

    return load(Path(path)).object


def _columns(variant: str, targets: bool) -> list[str]:
    cols = ["frame", "time_s", "status", "reason"]
    cols += [f"q_{s}{i}" for s in "lr" for i in range(1, 5)]
    cols += [f"worst_{variant}", f"opt_worst_{variant}"]
    cols += [f"opt_q_{s}{i}" for s in "lr" for i in range(1, 5)]
    cols += ["opt_status", "opt_solve_time_ms"]
    if targets:
        for name in ("obj", "ee_l", "ee_r"):
            cols += [f"{name}_{a}" for a in "xyz"] + [f"{name}_q{a}" for a in "wxyz"]
    return [*cols, "latency_ms"]


class LiveProcessor:
    """The per-frame computation of ``live`` (no sockets): :meth:`compute` a decoded frame
    (what its targets message needs), then :meth:`row` its ``live.csv`` row (after the
    publication); :meth:`handle` does both."""

    def __init__(self, options: LiveOptions) -> None:
        self.options = options
        self.template = dict(options.params)
        self.variant = self.template.get("variant", DEFAULTS["variant"])
        self.fixed_load = options.load_direction is not None  # None: each frame's vertical
        self.u_world = unit_direction(
            np.asarray(
                (0.0, 0.0, 1.0) if options.load_direction is None else options.load_direction,
                dtype=float,
            )
        )
        self.model = options.model
        self.solver = None
        self.previous: np.ndarray | None = None
        self.last_good: Handled | None = None
        self.last_good_targets: dict[str, Any] = {}
        #: What the viewer needs of the last good frame (model, torso frame, q, q_opt, object).
        self.last_view: dict[str, Any] | None = None
        self.columns = _columns(self.variant, options.grasps is not None)
        if self.model is not None:
            self._check_template(self.model)

    def warm_up(self) -> None:
        """Import and exercise the solver before the stream starts (the first build and solve
        take about a second), so the first frames are not late."""
        from ergotasks.posture.backends.placo_backend import PlacoPostureSolver

        model = self.model if self.model is not None else HumanModel.from_height(1.74)
        solver = PlacoPostureSolver(model)
        solver.solve(PostureProblem(model, np.array([0.3, 0.2, 0.0, -0.8] * 2), **self.template))
        if self.model is not None:
            self.solver = solver

    def _check_template(self, model: HumanModel) -> None:
        PostureProblem(model, np.array([0.0, 0.0, 0.0, -np.pi / 6] * 2), **self.template)

    def _ensure_model(self, recording: Recording, up: np.ndarray) -> None:
        if self.model is None:
            self.model = model_from_markers(recording, up=up)
            self._check_template(self.model)
        if self.solver is None:
            from ergotasks.posture.backends.placo_backend import PlacoPostureSolver

            self.solver = PlacoPostureSolver(self.model)

    def _hold(self, frame: MarkerFrame, reason: str) -> Handled:
        self.previous = None  # as optimize_recording after an unusable frame: next starts cold
        return Handled(frame, "held", reason, dict(self.last_good_targets), last=self.last_good)

    def compute(self, frame: MarkerFrame) -> Handled:
        """Everything the published targets need of one decoded frame (its ``live.csv`` row
        is built afterwards, by :meth:`row`, off the latency path)."""
        t0 = time.perf_counter()
        bad = frame.invalid_markers
        if bad:
            return self._hold(frame, f"invalid markers: {', '.join(bad)}")
        try:
            if self.model is None or self.solver is None:
                recording = Recording(
                    np.array([frame.time_s]),
                    {m: frame.markers[m][None] for m in MARKER_NAMES},
                    f"frame {frame.frame}",
                )
                self._ensure_model(recording, frame.up)
            ik = solve_frame_ik(frame.markers, self.model, up=frame.up)
        except InputError as exc:
            return self._hold(frame, str(exc))
        if not ik.valid:
            return self._hold(frame, ik.reason or "IK failed")
        if not self.fixed_load:
            self.u_world = unit_direction(np.asarray(frame.up, dtype=float))
        q, torso = ik.q, ik.torso
        try:
            problem = PostureProblem(
                self.model, q, load_direction=torso.rotation.T @ self.u_world, **self.template
            )
        except InputError as exc:
            return self._hold(frame, str(exc))
        result = self.solver.solve(problem, None, q_start=self.previous)
        self.previous = result.q_opt if result.ok else None
        q_opt = np.asarray(result.q_opt, dtype=float)
        score_init, score_opt = problem.worst_score(q), problem.worst_score(q_opt)
        # The problem's cached states (both were evaluated by the solve), in the world.
        wrists_init = problem.state(q).wrists @ torso.rotation.T + torso.origin
        wrists_opt = problem.state(q_opt).wrists @ torso.rotation.T + torso.origin
        targets: dict[str, Any] = {
            "q_opt": q_opt,
            "score_init": score_init,
            "score_opt": score_opt,
            "variant": self.variant,
            "wrists_opt": wrists_opt,
            "object_pose": None,
            "ee_left": None,
            "ee_right": None,
        }
        if self.options.grasps is not None:
            # The object as held now: at the wrists' midpoint, axes of the torso frame.
            obj = make_pose(torso.rotation, 0.5 * (wrists_init[0] + wrists_init[1]))
            ee = [obj @ g for g in self.options.grasps]
            t = generate_robot_targets(wrists_init, wrists_opt, obj, ee, validate=False)
            targets.update(object_pose=t.object_pose, ee_left=t.ee_left, ee_right=t.ee_right)
        handled = Handled(
            frame, "ok", "", targets, q=q, opt_status=result.status,
            solve_ms=1e3 * (time.perf_counter() - t0),
        )  # fmt: skip
        self.last_good = handled
        self.last_good_targets = targets
        self.last_view = {
            "model": self.model,
            "torso": torso,
            "q": q,
            "q_opt": q_opt,
            "object_pose": targets["object_pose"],
        }
        return handled

    def row(self, handled: Handled) -> dict[str, Any]:
        """The ``live.csv`` row of a computed frame (without ``latency_ms``)."""
        frame = handled.frame
        if handled.status == "held":
            row: dict[str, Any] = {c: math.nan for c in self.columns}
            if handled.last is not None:
                row.update(self._good_row(handled.last))
            row.update(frame=frame.frame, time_s=frame.time_s, status="held")
            row.update(reason=handled.reason, opt_status="held", opt_solve_time_ms=math.nan)
            return row
        row = {"frame": frame.frame, "time_s": frame.time_s, "status": "ok", "reason": ""}
        row.update(self._good_row(handled))
        return row

    def _good_row(self, handled: Handled) -> dict[str, Any]:
        """The posture, score and target columns of a good frame (built once, kept for the
        frames held after it)."""
        if handled.columns is not None:
            return handled.columns
        t = handled.targets
        q, q_opt = handled.q, t["q_opt"]
        row: dict[str, Any] = {}
        for a, s in enumerate("lr"):
            for i in range(4):
                row[f"q_{s}{i + 1}"] = q[4 * a + i]
        row[f"worst_{self.variant}"] = t["score_init"]
        row[f"opt_worst_{self.variant}"] = t["score_opt"]
        for a, s in enumerate("lr"):
            for i in range(4):
                row[f"opt_q_{s}{i + 1}"] = q_opt[4 * a + i]
        row["opt_status"] = handled.opt_status
        row["opt_solve_time_ms"] = handled.solve_ms
        if self.options.grasps is not None:
            for name, key in (("obj", "object_pose"), ("ee_l", "ee_left"), ("ee_r", "ee_right")):
                pose = t[key]
                row.update({f"{name}_{a}": pose[i, 3] for i, a in enumerate("xyz")})
                quat = matrix_to_quat(pose[:3, :3])
                row.update({f"{name}_q{a}": quat[i] for i, a in enumerate("wxyz")})
        handled.columns = row
        return row

    def handle(self, frame: MarkerFrame) -> tuple[dict[str, Any], dict[str, Any]]:
        """Row of ``live.csv`` (without ``latency_ms``) and the targets (keyword arguments of
        :func:`ergotasks.live.schema.encode_targets` but ``frame`` and ``latency_ms``):
        :meth:`compute`, then :meth:`row`."""
        handled = self.compute(frame)
        return self.row(handled), handled.targets


@dataclass
class Handled:
    """One computed frame (:meth:`LiveProcessor.compute`).

    Attributes:
        frame: The decoded frame.
        status, reason: ``"ok"`` and ``""``, or ``"held"`` and why.
        targets: The published targets (keyword arguments of
            :func:`~ergotasks.live.schema.encode_targets` but ``frame``, ``status``, ``reason``
            and ``latency_ms``); ``{}`` when held before any good frame.
        q: IK angles (8,) [rad] (ok frames).
        opt_status: The solver's status (ok frames).
        solve_ms: Computation time from the frame to its targets [ms] (ok frames).
        last: Held frames: the last good frame (None before the first).
        columns: The row's posture and target columns, once built (:meth:`LiveProcessor.row`).
    """

    frame: MarkerFrame
    status: str
    reason: str
    targets: dict[str, Any]
    q: np.ndarray | None = None
    opt_status: str = ""
    solve_ms: float = math.nan
    last: Handled | None = None
    columns: dict[str, Any] | None = None


def _fmt(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return "" if not math.isfinite(value) else f"{value:.12g}"


def run_live(
    url: str,
    out_dir: str | Path,
    options: LiveOptions = LiveOptions(),
    log: Callable[[str], None] = print,
    view: Any = None,
) -> dict[str, Any]:
    """Consume the marker stream at ``url`` until its end, ``options.frames``, a stall or
    Ctrl-C; write ``live.csv`` and ``summary.json`` in ``out_dir``; return the summary.
    ``view`` (a :class:`ergotasks.live.view.LiveView`) is redrawn after each handled frame.
    While it runs, the objects that exist at its start are frozen (:func:`gc.freeze`) and the
    cyclic garbage collector runs between frames (after each publication), not inside one;
    its state is restored on return.

    Raises:
        InputError: bad URL.
        ErgotasksError: the publish address cannot be bound.
    """
    zmq = import_dependency("zmq", "ergotasks live")
    check_url(url, "--from")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    proc = LiveProcessor(options)
    proc.warm_up()
    ctx = zmq.Context.instance()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.RCVHWM, 100_000)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    pub = None
    if options.publish is not None:
        pub = ctx.socket(zmq.PUB)
        pub.setsockopt(zmq.LINGER, 1000)
        try:
            pub.bind(options.publish)
        except zmq.ZMQError as exc:
            sub.close()
            pub.close()
            raise ErgotasksError(f"--publish {options.publish}: cannot bind ({exc})") from exc
    sub.connect(url)
    counts = Counter()
    malformed: Counter = Counter()
    held: Counter = Counter()
    latencies: list[float] = []
    last_frame = -1
    ended = "end_of_stream"
    stall_s = options.start_timeout_s
    t_start = time.perf_counter()
    fh = (out / "live.csv").open("w", newline="")
    writer = csv.writer(fh)
    writer.writerow(proc.columns)
    gc_was_enabled = gc.isenabled()
    gc.freeze()  # what the imports and the warm-up made: never scanned again
    gc.disable()  # collections run after each publication (_collect_garbage), not during one
    try:
        while True:
            if options.frames is not None and (
                counts["handled"] + counts["late"] + counts["missing"] >= options.frames
            ):
                ended = "frames"
                break
            if not sub.poll(int(stall_s * 1000)):
                ended = "stalled"
                break
            raw = [sub.recv()]
            t_recv = time.perf_counter()
            while sub.poll(0):  # everything already waiting: only the newest frame is handled
                raw.append(sub.recv())
            frames: list[MarkerFrame] = []
            end = False
            for data in raw:
                try:
                    decoded = decode_markers(data)
                except MessageError as exc:
                    if not malformed[exc.kind]:
                        log(f"live: malformed message ({exc}); further ones of this kind counted")
                    malformed[exc.kind] += 1
                    continue
                if decoded is None:
                    end = True
                elif decoded.frame <= last_frame:
                    counts["late"] += 1  # out of order or repeated
                else:
                    frames.append(decoded)
            if frames:
                stall_s = options.timeout_s
                remaining = math.inf
                if options.frames is not None:  # never account for more than --frames
                    remaining = options.frames - counts["handled"] - counts["late"]
                    remaining -= counts["missing"]
                    frames = frames[: int(remaining)]
                counts["late"] += len(frames) - 1
                frame = frames[-1]
                if last_frame >= 0:  # numbers skipped between the last handled frame and this
                    gap = frame.frame - last_frame - 1 - (len(frames) - 1)
                    counts["missing"] += int(min(gap, remaining - len(frames)))
                last_frame = frame.frame
                handled = proc.compute(frame)
                if pub is not None:
                    latency = 1e3 * (time.perf_counter() - t_recv)
                    message = encode_targets(
                        frame,
                        status=handled.status,
                        reason=handled.reason,
                        latency_ms=latency,
                        **_defaults(handled.targets, proc),
                    )
                    pub.send(message)
                latency = 1e3 * (time.perf_counter() - t_recv)  # receipt -> publication
                if handled.status == "held":
                    held[handled.reason] += 1
                row = proc.row(handled)  # after publication: off the latency path
                row["latency_ms"] = latency
                latencies.append(latency)
                writer.writerow([_fmt(row.get(c, math.nan)) for c in proc.columns])
                counts["handled"] += 1
                if view is not None and handled.status == "ok":
                    view.update(proc.last_view)
                if gc_was_enabled:
                    _collect_garbage()
            if end:
                ended = "end_of_stream"
                break
    except KeyboardInterrupt:
        ended = "interrupted"
    finally:
        if gc_was_enabled:
            gc.enable()
        gc.unfreeze()
        fh.close()
        sub.close()
        if pub is not None:
            pub.close()
    lat = np.array(latencies)
    summary = {
        "source": url,
        "frames": counts["handled"],
        "dropped_frames": counts["late"] + counts["missing"],
        "late_frames": counts["late"],
        "missing_frames": counts["missing"],
        "held_frames": sum(held.values()),
        "held_reasons": dict(held.most_common()),
        "malformed_messages": dict(malformed),
        "latency_p50_ms": float(np.percentile(lat, 50)) if lat.size else None,
        "latency_p99_ms": float(np.percentile(lat, 99)) if lat.size else None,
        "latency_max_ms": float(lat.max()) if lat.size else None,
        "ended": ended,
        "wall_time_s": time.perf_counter() - t_start,
        "variant": proc.variant,
        "parameters": {**DEFAULTS, **proc.template},
        "load_direction_world": proc.u_world.tolist(),
        "model": None
        if proc.model is None
        else {
            s: {
                "upper_arm_m": proc.model.arm(s).upper_arm,
                "forearm_m": proc.model.arm(s).forearm,
                "shoulder_torso_m": proc.model.arm(s).shoulder.tolist(),
            }
            for s in SIDES
        },
        "stall_timeout_s": options.timeout_s,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _collect_garbage() -> None:
    """What the automatic collector would do now (the youngest generation over its
    threshold and the older ones due), run between frames instead of inside one."""
    counts, thresholds = gc.get_count(), gc.get_threshold()
    if counts[0] <= thresholds[0]:
        return
    generation = 0
    while generation < 2 and counts[generation + 1] > thresholds[generation + 1]:
        generation += 1
    gc.collect(generation)


def _defaults(targets: dict[str, Any], proc: LiveProcessor) -> dict[str, Any]:
    """Targets of a frame held before any good one: NaN posture, no robot targets."""
    if targets:
        return targets
    return {
        "q_opt": np.full(8, np.nan),
        "score_init": math.nan,
        "score_opt": math.nan,
        "variant": proc.variant,
        "wrists_opt": np.full((2, 3), np.nan),
        "object_pose": None,
        "ee_left": None,
        "ee_right": None,
    }
