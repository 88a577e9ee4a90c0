"""``ergotasks stream``: replay a recording as a live marker stream over ZeroMQ.

The sender binds an XPUB socket at the URL (``tcp://127.0.0.1:5555``), waits for the first
subscriber (so no frame is lost to ZeroMQ's slow-joiner window), then sends one
:mod:`ergotasks.live.schema` marker message per frame on the recording's own clock
(``time_s`` differences) or at ``rate`` Hz, and an end-of-stream message. Any number of
subscribers (``ergotasks live``, a logger) may listen.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ergotasks.exceptions import ErgotasksError, InputError, import_dependency
from ergotasks.io.recording import MARKER_NAMES, Recording
from ergotasks.live.schema import encode_end, encode_markers

_URL = re.compile(r"^tcp://(\*|[A-Za-z0-9.\-]+|\[[0-9a-fA-F:]+\]):(\d{1,5})$")


def check_url(url: str, option: str) -> str:
    """``url`` if it is ``tcp://HOST:PORT``; an :class:`InputError` naming ``option`` else."""
    m = _URL.match(str(url))
    if not m or not 0 < int(m.group(2)) < 65536:
        raise InputError(
            f"{option} must be tcp://HOST:PORT (e.g. tcp://127.0.0.1:5555), got {url!r}"
        )
    return str(url)


def _sleep_until(deadline: float) -> None:
    """Sleep until ``time.perf_counter() >= deadline``; the last 1 ms is spun for accuracy."""
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            return
        time.sleep(left - 1e-3 if left > 2e-3 else 0)


def bind_publisher(url: str, wait_s: float, log: Callable[[str], None] | None, name: str) -> Any:
    """An XPUB socket bound at ``url`` once its first subscriber has subscribed (so no
    message is lost to ZeroMQ's slow-joiner window); ``name`` prefixes the log line.

    Raises:
        ErgotasksError: the address cannot be bound, or nobody subscribed within ``wait_s``.
    """
    zmq = import_dependency("zmq", f"ergotasks {name}")
    sock = zmq.Context.instance().socket(zmq.XPUB)
    sock.setsockopt(zmq.LINGER, 2000)
    sock.setsockopt(zmq.SNDHWM, 100_000)
    try:
        try:
            sock.bind(url)
        except zmq.ZMQError as exc:
            raise ErgotasksError(f"--to {url}: cannot bind ({exc})") from exc
        if log:
            log(f"{name}: waiting up to {wait_s:g} s for a subscriber on {url}")
        if not sock.poll(int(wait_s * 1000)):
            raise ErgotasksError(f"--to {url}: no subscriber within {wait_s:g} s")
        sock.recv()  # the subscription
    except BaseException:
        sock.close()
        raise
    return sock


def stream_recording(
    recording: Recording,
    url: str,
    *,
    rate: float | None = None,
    frames: int | None = None,
    wait_s: float = 30.0,
    log: Callable[[str], None] | None = None,
) -> int:
    """Send ``recording`` (its first ``frames`` frames) to subscribers of ``url``; return the
    number of frames sent.

    Args:
        recording: The marker recording.
        url: ``tcp://HOST:PORT`` to bind (loopback in tests).
        rate: Frames per second; ``None``: the recording's own time stamps.
        frames: How many frames to send (default all).
        wait_s: How long to wait for a first subscriber [s].
        log: Called with progress messages.

    Raises:
        InputError: bad URL, rate or frame count.
        ErgotasksError: the address cannot be bound, or nobody subscribed within ``wait_s``.
    """
    import_dependency("zmq", "ergotasks stream")  # fail early when pyzmq is missing
    check_url(url, "--to")
    if rate is not None and not (np.isfinite(rate) and rate > 0):
        raise InputError(f"--rate must be > 0 Hz, got {rate!r}")
    n = recording.n_frames if frames is None else int(frames)
    if not 1 <= n <= recording.n_frames:
        raise InputError(f"--frames must be in [1, {recording.n_frames}] for {recording.source}")
    offsets = np.arange(n) / rate if rate is not None else recording.time[:n] - recording.time[0]
    if np.any(np.diff(offsets) < 0):
        raise InputError(f"{recording.source}: time_s decreases; give --rate")
    sock = bind_publisher(url, wait_s, log, "stream")
    try:
        markers = np.stack([recording.markers[m] for m in MARKER_NAMES], axis=1)  # (N, 6, 3)
        t0 = time.perf_counter() + 0.05
        for k in range(n):
            _sleep_until(t0 + offsets[k])
            sock.send(
                encode_markers(
                    k,
                    recording.time[k],
                    dict(zip(MARKER_NAMES, markers[k], strict=True)),
                    sent_unix_s=time.time(),
                )
            )
        sock.send(encode_end(n))
        if log:
            log(f"stream: sent {n} frames in {time.perf_counter() - t0:.2f} s")
    finally:
        sock.close()
    return n
