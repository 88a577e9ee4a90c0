"""``ergotasks natnet`` (ergotasks.live.natnet) against a loopback NatNet server."""

from __future__ import annotations

import csv
import threading

import numpy as np
import pytest

from ergotasks.cli import main
from ergotasks.exceptions import ErgotasksError, InputError
from ergotasks.io.recording import MARKER_NAMES
from ergotasks.io.synthetic import synthetic_cocarry
from ergotasks.live.natnet import bridge_natnet
from ergotasks.live.schema import decode_markers

from .natnet_server import FakeNatNet
from .test_live import _free_url

zmq = pytest.importorskip("zmq")

#: Motive's y-up axes from ergotasks' z-up ones: (x, y, z) -> (x, z, -y).
TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
BONES = ["Hip", "Head", "LUArm", "LFArm", "LHand", "RUArm", "RFArm", "RHand"]
N = 20


@pytest.fixture(scope="module")
def lift():
    rec, _, _ = synthetic_cocarry(duration=N / 120.0)
    return rec


def _bone_positions(rec, k: int) -> list:
    m = {name: rec.markers[name][k] for name in MARKER_NAMES}
    mid = 0.5 * (m["left_shoulder"] + m["right_shoulder"])
    world = [mid - [0, 0, 0.5], mid + [0, 0, 0.25]]
    world += [m[f"{s}_{j}"] for s in ("left", "right") for j in ("shoulder", "elbow", "wrist")]
    return [tuple(TO_Y_UP @ p) for p in world]


class Run:
    """The bridge in a thread, a subscriber in the test."""

    def __init__(self, server: FakeNatNet | None, port: int | None = None, **kw):
        self.url = _free_url()
        self.sub = zmq.Context.instance().socket(zmq.SUB)
        self.sub.setsockopt(zmq.SUBSCRIBE, b"")
        self.sub.setsockopt(zmq.RCVTIMEO, 5000)
        self.sub.connect(self.url)
        self.result, self.error = None, None
        cmd_port = server.port if server else port
        kw.setdefault("wait_s", 5.0)

        def target():
            try:
                self.result = bridge_natnet("127.0.0.1", self.url, command_port=cmd_port, **kw)
            except Exception as exc:  # noqa: BLE001 - re-raised in the test
                self.error = exc

        self.thread = threading.Thread(target=target, daemon=True)
        self.thread.start()

    def messages(self, n: int) -> list:
        out = [decode_markers(self.sub.recv()) for _ in range(n)]
        self.thread.join(10)
        self.sub.close()
        return out


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_skeleton_bones_become_marker_messages(lift, version):
    server = FakeNatNet(skeletons=[("Skeleton 001", 7, BONES)], version=version)
    try:
        run = Run(server, frames=N)
        assert server.described.wait(10)
        for k in range(N):
            bones = _bone_positions(lift, k)
            if k == 5:
                bones[BONES.index("LHand")] = None  # not tracked
            server.send_frame(100 + k, lift.time[k], bones={7: bones})
        msgs = run.messages(N + 1)
    finally:
        server.close()
    assert run.error is None and run.result == N
    assert msgs[-1] is None  # end of stream
    for k, msg in enumerate(msgs[:-1]):
        assert (msg.frame, msg.time_s) == (100 + k, pytest.approx(lift.time[k]))
        np.testing.assert_allclose(msg.up, [0.0, 1.0, 0.0])
        for name in MARKER_NAMES:
            want = TO_Y_UP @ lift.markers[name][k]
            if k == 5 and name == "left_wrist":
                assert msg.invalid_markers == ["left_wrist"]
            else:
                np.testing.assert_allclose(msg.markers[name], want, atol=1e-6)


def test_marker_set_markers_under_ergotasks_names(lift):
    server = FakeNatNet(marker_sets=[("all", ["x"]), ("Subject", list(MARKER_NAMES))])
    try:
        run = Run(server, frames=3, up=np.array([0.0, 0.0, 1.0]))
        assert server.described.wait(10)
        for k in range(3):
            pts = [tuple(lift.markers[m][k]) for m in MARKER_NAMES]
            if k == 1:
                pts[0] = (0.0, 0.0, 0.0)  # occluded
            server.send_frame(k, lift.time[k], markers={"all": [(1, 2, 3)], "Subject": pts})
        msgs = run.messages(4)
    finally:
        server.close()
    assert run.error is None
    np.testing.assert_allclose(msgs[0].markers["right_wrist"], lift.markers["right_wrist"][0],
                               atol=1e-6)  # fmt: skip
    assert msgs[1].invalid_markers == ["left_shoulder"]
    np.testing.assert_allclose(msgs[0].up, [0.0, 0.0, 1.0])


def test_names_of_no_marker_set_are_refused(lift):
    server = FakeNatNet(marker_sets=[("Subject", ["WaistLFront"])])
    try:
        run = Run(server, frames=2)
        assert server.described.wait(10)
        server.send_frame(0, 0.0, markers={"Subject": [(1.0, 2.0, 3.0)]})
        run.thread.join(10)
    finally:
        server.close()
    assert isinstance(run.error, InputError)
    assert "Subject:WaistLFront" in str(run.error)


def test_no_server_and_a_stalled_server_end_with_a_message():
    silent = FakeNatNet()
    port = silent.port
    silent.close()  # nothing answers on that port now
    run = Run(None, port=port, wait_s=0.5)
    run.thread.join(10)
    assert isinstance(run.error, ErgotasksError)
    assert "no NatNet server answered within 0.5 s" in str(run.error)
    server = FakeNatNet(skeletons=[("S", 1, BONES)])
    try:
        run = Run(server, timeout_s=0.3)
        assert server.described.wait(10)
        run.thread.join(10)
    finally:
        server.close()
    assert "no frame for 0.3 s (stream stalled); 0 frames sent" in str(run.error)


def test_cli_bad_url_exit_2(capsys):
    assert main(["natnet", "--server", "127.0.0.1", "--to", "udp://x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--to must be tcp://HOST:PORT" in err[0]


def test_live_consumes_the_bridge(tmp_path, lift):
    from ergotasks.live import LiveOptions, run_live

    server = FakeNatNet(skeletons=[("Skeleton 001", 7, BONES)])
    url = _free_url()
    result = {}
    bridge = threading.Thread(
        target=lambda: result.update(
            sent=bridge_natnet("127.0.0.1", url, command_port=server.port, frames=N, wait_s=20)
        ),
        daemon=True,
    )
    bridge.start()

    def feed():
        assert server.described.wait(20)
        for k in range(N):
            bones = _bone_positions(lift, k)
            if k == 5:
                bones[BONES.index("LHand")] = None
            server.send_frame(k, lift.time[k], bones={7: bones})
            threading.Event().wait(1 / 120)

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        summary = run_live(url, tmp_path, LiveOptions(timeout_s=5.0), log=lambda m: None)
    finally:
        feeder.join(20)
        bridge.join(20)
        server.close()
    assert result["sent"] == N
    assert summary["ended"] == "end_of_stream"
    assert summary["frames"] + summary["dropped_frames"] == N
    with (tmp_path / "live.csv").open(newline="") as fh:
        status = {int(r["frame"]): r["status"] for r in csv.DictReader(fh)}
    assert status and all(s == ("held" if k == 5 else "ok") for k, s in status.items())
