"""Tests of ergotasks.live: message schemas, the per-frame processor against `assess
--optimize`, and stream -> live over loopback ZeroMQ (dropped sender, malformed messages,
missing frames, Ctrl-C)."""

from __future__ import annotations

import csv
import gc
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zmq

from ergotasks.assess import run_assess
from ergotasks.exceptions import InputError
from ergotasks.human.ik import model_from_markers, solve_ik
from ergotasks.io.recording import MARKER_NAMES, Recording, read_csv, write_csv
from ergotasks.live import (
    MARKERS_SCHEMA,
    TARGETS_SCHEMA,
    LiveOptions,
    LiveProcessor,
    MarkerFrame,
    MessageError,
    check_url,
    decode_markers,
    encode_end,
    encode_markers,
    run_live,
    scenario_grasps,
    stream_recording,
)
from ergotasks.live.live import _collect_garbage
from ergotasks.posegen import pose_inverse
from ergotasks.posture.online import optimize_recording
from tests.conftest import DEMO_CSV, REPO, require_shared

N = 120
OPT_Q = [f"opt_q_{s}{i}" for s in "lr" for i in range(1, 5)]


@pytest.fixture(scope="module")
def demo() -> Recording:
    return read_csv(require_shared(DEMO_CSV))


def _frame(rec: Recording, k: int, number: int | None = None) -> MarkerFrame:
    return MarkerFrame(
        k if number is None else number,
        float(rec.time[k]),
        {m: rec.markers[m][k].copy() for m in MARKER_NAMES},
        np.array([0.0, 0.0, 1.0]),
    )


def _message(rec: Recording, k: int, number: int | None = None, **markers) -> bytes:
    pos = {m: rec.markers[m][k] for m in MARKER_NAMES}
    pos.update(markers)
    return encode_markers(k if number is None else number, rec.time[k], pos, sent_unix_s=0.0)


def _free_url() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


class Sender(threading.Thread):
    """An XPUB sender on loopback: waits for the subscriber, sends ``messages`` every
    ``interval`` s, then closes (with or without the end message)."""

    def __init__(self, url: str, messages: list[bytes], interval: float = 0.01) -> None:
        super().__init__(daemon=True)
        self.url, self.messages, self.interval = url, messages, interval
        self.sock = zmq.Context.instance().socket(zmq.XPUB)
        self.sock.setsockopt(zmq.LINGER, 2000)
        self.sock.bind(url)
        self.error: Exception | None = None

    def run(self) -> None:
        try:
            if not self.sock.poll(60_000):
                raise TimeoutError("no subscriber")
            self.sock.recv()
            for m in self.messages:
                self.sock.send(m)
                time.sleep(self.interval)
        except Exception as exc:  # reported by the test
            self.error = exc
        finally:
            self.sock.close()


# --- schema ---------------------------------------------------------------------------------


def test_marker_message_round_trip(demo):
    data = _message(demo, 5)
    body = json.loads(data)
    assert body["schema"] == MARKERS_SCHEMA and body["units"] == "m" and body["up"] == [0, 0, 1]
    assert set(body["markers"]) == set(MARKER_NAMES)
    frame = decode_markers(data)
    assert frame.frame == 5 and frame.time_s == pytest.approx(demo.time[5])
    for m in MARKER_NAMES:
        np.testing.assert_array_equal(frame.markers[m], demo.markers[m][5])
    assert frame.invalid_markers == []


def test_marker_message_null_and_millimetres(demo):
    body = json.loads(_message(demo, 0, left_elbow=np.full(3, np.nan)))
    assert body["markers"]["left_elbow"] is None
    body["units"] = "mm"
    body["markers"]["right_wrist"] = [1000.0, 2000.0, 3000.0]
    frame = decode_markers(json.dumps(body).encode())
    assert frame.invalid_markers == ["left_elbow"]
    np.testing.assert_allclose(frame.markers["right_wrist"], [1.0, 2.0, 3.0])


def test_end_message():
    assert decode_markers(encode_end(10)) is None


def _body(demo, **changes):
    body = json.loads(_message(demo, 0))
    for k, v in changes.items():
        if v is KeyError:
            del body[k]
        else:
            body[k] = v
    return json.dumps(body).encode()


@pytest.mark.parametrize(
    "make, kind",
    [
        (lambda d: b"\xff\x00not json", "not JSON"),
        (lambda d: b"[1, 2]", "not an object"),
        (lambda d: _body(d, schema="other/1"), "wrong schema"),
        (lambda d: _body(d, frame=-1), "bad frame"),
        (lambda d: _body(d, frame=True), "bad frame"),
        (lambda d: _body(d, time_s="now"), "bad time_s"),
        (lambda d: _body(d, units="inch"), "bad units"),
        (lambda d: _body(d, up=[0, 0, 0]), "bad up"),
        (lambda d: _body(d, markers=KeyError), "no markers"),
        (lambda d: _body(d, markers={"left_shoulder": [0, 0, 0]}), "missing markers"),
    ],
)
def test_malformed_message_kinds(demo, make, kind):
    with pytest.raises(MessageError) as info:
        decode_markers(make(demo))
    assert info.value.kind == kind


def test_bad_marker_vector(demo):
    body = json.loads(_message(demo, 0))
    body["markers"]["left_wrist"] = [1, 2]
    with pytest.raises(MessageError, match="left_wrist"):
        decode_markers(json.dumps(body).encode())


@pytest.mark.parametrize("url", ["127.0.0.1:5555", "tcp://127.0.0.1", "tcp://h:0", "udp://h:1"])
def test_check_url_rejects(url):
    with pytest.raises(InputError, match="--to"):
        check_url(url, "--to")


# --- the per-frame processor ----------------------------------------------------------------


def test_processor_equals_assess_optimize(tmp_path, demo):
    """With the model `assess` measures (--model-from the recording), the live processor's
    opt_q_* equal `assess --optimize` frame by frame to 1e-6 rad."""
    summary = run_assess(demo, tmp_path, optimize=True, progress=None)
    assert summary["bad_frames"] == 0
    ref = _read(tmp_path / "frames.csv")
    head = Recording(demo.time[:N], {m: v[:N] for m, v in demo.markers.items()})
    proc = LiveProcessor(LiveOptions(model=model_from_markers(demo)))
    for k in range(N):
        row, _ = proc.handle(_frame(head, k))
        assert row["status"] == "ok"
        want = np.array([float(ref[k][c]) for c in OPT_Q])
        np.testing.assert_allclose([row[c] for c in OPT_Q], want, atol=1e-6, err_msg=f"{k}")
        assert row["opt_worst_linear"] == pytest.approx(float(ref[k]["opt_worst_linear"]), abs=1e-7)
        assert row["worst_linear"] == pytest.approx(float(ref[k]["worst_linear"]), abs=1e-7)


def test_processor_default_model_is_the_first_frames(demo):
    """Without a model, live measures it from the first usable frame and then equals the
    online optimisation of the recording with that model."""
    head = Recording(demo.time[:40], {m: v[:40] for m, v in demo.markers.items()})
    proc = LiveProcessor(LiveOptions())
    rows = [proc.handle(_frame(head, k))[0] for k in range(40)]
    first = model_from_markers(head.frame(0))
    ref = optimize_recording(solve_ik(head, first))
    np.testing.assert_allclose([[r[c] for c in OPT_Q] for r in rows], ref.q_opt, atol=1e-6)
    for s in ("left", "right"):
        np.testing.assert_array_equal(proc.model.arm(s).shoulder, first.arm(s).shoulder)


def test_processor_robot_targets_keep_the_grasps(demo):
    """The robot hands keep their grasp on the moved object: inv(object) @ hand = grasp."""
    grasps = scenario_grasps(REPO / "scenarios" / "default.yaml")
    proc = LiveProcessor(LiveOptions(grasps=grasps))
    for k in (0, 1, 400):
        row, targets = proc.handle(_frame(demo, k))
        for pose, grasp in ((targets["ee_left"], grasps[0]), (targets["ee_right"], grasps[1])):
            np.testing.assert_allclose(
                pose_inverse(targets["object_pose"]) @ pose, grasp, atol=1e-12
            )
        np.testing.assert_allclose(
            [row["ee_l_x"], row["ee_l_y"], row["ee_l_z"]], targets["ee_left"][:3, 3], atol=1e-12
        )
        assert row["obj_qw"] ** 2 + row["obj_qx"] ** 2 + row["obj_qy"] ** 2 + row[
            "obj_qz"
        ] ** 2 == pytest.approx(1.0)


def test_invalid_markers_keep_the_last_good_posture(demo):
    proc = LiveProcessor(LiveOptions())
    good, _ = proc.handle(_frame(demo, 0))
    bad = _frame(demo, 1)
    bad.markers["right_elbow"][:] = np.nan
    held, targets = proc.handle(bad)
    assert held["status"] == "held" and "right_elbow" in held["reason"]
    assert held["frame"] == 1
    assert [held[c] for c in OPT_Q] == [good[c] for c in OPT_Q]
    np.testing.assert_array_equal(targets["q_opt"], [good[c] for c in OPT_Q])
    # the next good frame starts cold, like optimize_recording after an invalid frame
    assert proc.previous is None
    nxt, _ = proc.handle(_frame(demo, 2))
    assert nxt["status"] == "ok"


def test_held_before_any_good_frame_is_nan(demo):
    proc = LiveProcessor(LiveOptions())
    bad = _frame(demo, 0)
    bad.markers["left_wrist"][:] = np.nan
    row, targets = proc.handle(bad)
    assert row["status"] == "held" and all(math.isnan(row[c]) for c in OPT_Q)
    assert targets == {}


# --- over loopback ZeroMQ -------------------------------------------------------------------


def test_stream_to_live_loopback(tmp_path, demo):
    """`stream` -> `live --publish` on 127.0.0.1: every frame is handled or counted dropped,
    targets are published, and opt_q_* equal the online optimisation of the handled frames."""
    url, pub_url = _free_url(), _free_url()
    head = Recording(demo.time[:N], {m: v[:N] for m, v in demo.markers.items()})
    out = tmp_path / "live"
    targets: list[dict] = []
    sub = zmq.Context.instance().socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.setsockopt(zmq.LINGER, 0)

    def listen() -> None:
        sub.connect(pub_url)
        while sub.poll(5000):
            targets.append(json.loads(sub.recv()))

    sender = threading.Thread(
        target=stream_recording, args=(head, url), kwargs={"rate": 60.0}, daemon=True
    )
    sender.start()
    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    options = LiveOptions(publish=pub_url, grasps=scenario_grasps(REPO / "scenarios/default.yaml"))
    summary = run_live(url, out, options, log=lambda m: None)
    sender.join(10)
    listener.join(10)
    sub.close()
    assert summary["ended"] == "end_of_stream"
    assert summary["frames"] + summary["dropped_frames"] == N
    rows = _read(out / "live.csv")
    assert len(rows) == summary["frames"] >= 1
    assert json.loads((out / "summary.json").read_text())["frames"] == len(rows)
    assert summary["latency_p99_ms"] >= summary["latency_p50_ms"] > 0
    handled = [int(r["frame"]) for r in rows]
    assert handled == sorted(handled)
    # the publisher may lose the first messages to the slow joiner; the rest match the rows
    assert targets and all(t["schema"] == TARGETS_SCHEMA for t in targets)
    by_frame = {int(r["frame"]): r for r in rows}
    for t in targets:
        row = by_frame[t["frame"]]
        assert t["q_opt"]["left"] + t["q_opt"]["right"] == pytest.approx(
            [float(row[c]) for c in OPT_Q], abs=1e-9
        )
        assert len(t["ee_left"]) == 4
    model = model_from_markers(head.frame(handled[0]))  # live's: the first handled frame's
    ref = optimize_recording(solve_ik(head, model), frames=handled)
    np.testing.assert_allclose(
        np.array([[float(r[c]) for c in OPT_Q] for r in rows]), ref.q_opt, atol=1e-6
    )


def test_dropped_sender_stalls_with_complete_files(tmp_path, demo):
    url = _free_url()
    sender = Sender(url, [_message(demo, k) for k in range(15)])  # no end message
    sender.start()
    summary = run_live(url, tmp_path, LiveOptions(timeout_s=0.5), log=lambda m: None)
    sender.join(10)
    assert sender.error is None
    assert summary["ended"] == "stalled"
    assert summary["frames"] + summary["dropped_frames"] == 15
    assert len(_read(tmp_path / "live.csv")) == summary["frames"]
    assert json.loads((tmp_path / "summary.json").read_text())["ended"] == "stalled"
    assert gc.isenabled() and gc.get_freeze_count() == 0  # the collector as it was


def test_garbage_is_collected_between_frames(monkeypatch):
    """Between frames, the generation the automatic collector would take now is collected."""
    calls = []
    monkeypatch.setattr(gc, "collect", lambda generation=2: calls.append(generation))
    monkeypatch.setattr(gc, "get_threshold", lambda: (700, 10, 10))
    for counts, expected in (
        ((100, 0, 0), []),  # below the threshold: nothing
        ((701, 3, 0), [0]),
        ((701, 11, 4), [1]),
        ((701, 11, 11), [2]),
    ):
        calls.clear()
        monkeypatch.setattr(gc, "get_count", lambda c=counts: c)
        _collect_garbage()
        assert calls == expected


def test_malformed_messages_counted_and_logged_once_per_kind(tmp_path, demo):
    url = _free_url()
    messages = []
    for k in range(12):
        messages.append(_message(demo, k))
        if k % 4 == 1:
            messages += [b"garbage", _body(demo, schema="other/1")]
    messages.append(encode_end(12))
    logged: list[str] = []
    sender = Sender(url, messages)
    sender.start()
    summary = run_live(url, tmp_path, LiveOptions(timeout_s=5.0), log=logged.append)
    sender.join(10)
    assert summary["ended"] == "end_of_stream"
    assert summary["malformed_messages"] == {"not JSON": 3, "wrong schema": 3}
    assert len(logged) == 2
    assert any("not JSON" in m for m in logged) and any("wrong schema" in m for m in logged)
    assert summary["frames"] + summary["dropped_frames"] == 12


def test_missing_frames_and_invalid_markers_counted(tmp_path, demo):
    url = _free_url()
    numbers = [0, 1, 2, 6, 7, 8]  # 3, 4, 5 never sent
    messages = [_message(demo, k, number=n) for k, n in enumerate(numbers)]
    messages[4] = _message(demo, 4, number=7, left_wrist=np.full(3, np.nan))
    messages.append(encode_end(9))
    sender = Sender(url, messages, interval=0.05)
    sender.start()
    summary = run_live(url, tmp_path, LiveOptions(), log=lambda m: None)
    sender.join(10)
    assert summary["frames"] + summary["late_frames"] == 6
    assert summary["missing_frames"] == 3
    assert summary["dropped_frames"] == summary["late_frames"] + 3
    rows = {int(r["frame"]): r for r in _read(tmp_path / "live.csv")}
    if 7 in rows:  # handled (not late): held with the reason
        assert rows[7]["status"] == "held" and "left_wrist" in rows[7]["reason"]
        assert summary["held_reasons"] == {"invalid markers: left_wrist": 1}


def test_live_frames_limit(tmp_path, demo):
    url = _free_url()
    sender = Sender(url, [_message(demo, k) for k in range(40)], interval=0.02)
    sender.start()
    summary = run_live(url, tmp_path, LiveOptions(frames=10), log=lambda m: None)
    sender.join(10)
    assert summary["ended"] == "frames"
    assert summary["frames"] + summary["dropped_frames"] == 10


def test_ctrl_c_ends_cleanly(tmp_path, demo):
    """SIGINT to `ergotasks live`: exit 130, live.csv complete, summary.json says so."""
    url = _free_url()
    rec = tmp_path / "rec.csv"
    write_csv(demo, rec)
    out = tmp_path / "out"
    exe = [sys.executable, "-m", "ergotasks.cli"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    live = subprocess.Popen(
        [*exe, "live", "--from", url, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    stream = subprocess.Popen(
        [*exe, "stream", str(rec), "--to", url, "--rate", "20"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    try:
        deadline = time.monotonic() + 120
        csv_path = out / "live.csv"
        while time.monotonic() < deadline:
            if csv_path.is_file() and len(csv_path.read_text().splitlines()) > 5:
                break
            time.sleep(0.2)
        else:
            pytest.fail("live handled no frame within 120 s")
        live.send_signal(signal.SIGINT)
        _, err = live.communicate(timeout=60)
    finally:
        stream.kill()
        stream.wait(10)
        if live.poll() is None:
            live.kill()
    assert live.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ended"] == "interrupted"
    lines = csv_path.read_text().splitlines()
    rows = _read(csv_path)
    assert len(rows) == summary["frames"] == len(lines) - 1
    assert all(len(line.split(",")) == len(lines[0].split(",")) for line in lines)


def test_cli_live_stalled_exit_1(tmp_path, capsys):
    from ergotasks.cli import main

    url = _free_url()
    code = main(["live", "--from", url, "--out", str(tmp_path), "--start-timeout", "0.3"])
    assert code == 1
    err = capsys.readouterr().err
    assert "no message from" in err and url in err
    assert json.loads((tmp_path / "summary.json").read_text())["frames"] == 0


@pytest.mark.parametrize(
    "args, match",
    [
        (["live", "--from", "localhost:1", "--out", "o"], "--from"),
        (["live", "--from", "tcp://127.0.0.1:1", "--out", "o", "--frames", "0"], "--frames"),
        (["live", "--from", "tcp://127.0.0.1:1", "--out", "o", "--publish", "x"], "--publish"),
        (["stream", "MISSING.csv", "--to", "tcp://127.0.0.1:1"], "not found"),
    ],
)
def test_cli_bad_input_exit_2(tmp_path, capsys, monkeypatch, args, match):
    from ergotasks.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err


def test_live_view_follows_the_optimised_posture(demo):
    """--meshcat's view (a record-only scene here): the green skeleton's wrists are the
    published optimised wrists, the box is at the object pose, redraws are rate-limited."""
    from ergotasks.live.live import scenario_object_size
    from ergotasks.live.view import LiveView
    from ergotasks.viz.meshcat_scene import Scene

    path = REPO / "scenarios" / "default.yaml"
    proc = LiveProcessor(LiveOptions(grasps=scenario_grasps(path)))
    with Scene() as scene:
        view = LiveView(scene, scenario_object_size(path), max_rate=30.0)
        drawn = []
        for k, now in ((0, 0.0), (1, 0.01), (2, 0.04)):
            _, targets = proc.handle(_frame(demo, k))
            drawn.append(view.update(proc.last_view, now=now))
        assert drawn == [True, False, True] and view.redraws == 2
        skeleton = scene.item("skeletons", "optimised")
        for i, side in enumerate(("left", "right")):
            np.testing.assert_allclose(
                skeleton.points[side].wrist, targets["wrists_opt"][i], atol=1e-12
            )
        np.testing.assert_allclose(
            scene.world_transform(scene.item("objects", "object").path),
            targets["object_pose"],
            atol=1e-12,
        )
