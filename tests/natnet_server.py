"""A loopback stand-in for Motive's NatNet server (unicast), for tests of ``ergotasks natnet``.

It answers a client's connect request with its server info and a model-definition request
with data descriptions, and sends frames of data to that client, encoded as the NatNet SDK
documents them for protocol 3.1 and 4.1 (4.1 adds a byte size after each section's count).
Only what the bridge reads is filled in: marker sets, skeletons (bones as rigid bodies,
IDs ``(skeleton << 16) | bone``), the frame suffix's time stamp.
"""

from __future__ import annotations

import socket
import struct
import threading

CONNECT, SERVERINFO, REQUEST_MODELDEF, MODELDEF, FRAMEOFDATA = 0, 1, 4, 5, 7


def _u32(v: int) -> bytes:
    return struct.pack("<I", v)


def _text(s: str) -> bytes:
    return s.encode() + b"\0"


def _floats(values) -> bytes:
    return struct.pack(f"<{len(values)}f", *values)


class FakeNatNet:
    """A NatNet server on 127.0.0.1 (an OS-chosen port: :attr:`port`).

    Args:
        skeletons: (name, ID, [bone names]); bone IDs are 1, 2, ... in order.
        marker_sets: (name, [marker names]).
        version: NatNet protocol version (major, minor).
    """

    def __init__(self, skeletons=(), marker_sets=(), version=(3, 1)):
        self.skeletons, self.marker_sets, self.version = list(skeletons), list(marker_sets), version
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.client = None
        self.described = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            (mid,) = struct.unpack_from("<H", data)
            if mid == CONNECT:
                self.client = addr
                self._send(SERVERINFO, b"FakeMotive".ljust(256, b"\0") + bytes((3, 0, 0, 0)) +
                           bytes((*self.version, 0, 0)))  # fmt: skip
            elif mid == REQUEST_MODELDEF:
                self._send(MODELDEF, self.descriptions())
                self.described.set()

    def _send(self, mid: int, payload: bytes) -> None:
        self.sock.sendto(struct.pack("<HH", mid, len(payload)) + payload, self.client)

    def _section(self, count: int, body: bytes) -> bytes:
        size = _u32(len(body)) if self.version >= (4, 1) else b""
        return _u32(count) + size + body

    def descriptions(self) -> bytes:
        sets = []
        for name, markers in self.marker_sets:
            sets.append((0, _text(name) + _u32(len(markers)) + b"".join(map(_text, markers))))
        for name, sk_id, bones in self.skeletons:
            body = _text(name) + _u32(sk_id) + _u32(len(bones))
            for k, bone in enumerate(bones):
                body += _text(bone) + _u32(k + 1) + _u32(k) + _floats((0.0, 0.0, 0.0))
                body += _floats((0.0, 0.0, 0.0, 1.0)) if self.version >= (4, 2) else b""
                body += _u32(0)  # no rigid-body markers
            sets.append((2, body))
        out = _u32(len(sets))
        for kind, body in sets:
            out += _u32(kind) + (_u32(len(body)) if self.version >= (4, 1) else b"") + body
        return out

    def send_frame(self, number: int, timestamp: float, bones=None, markers=None) -> None:
        """One frame: ``bones`` {skeleton ID: [(x, y, z) or None per bone]} (None: not
        tracked), ``markers`` {set name: [(x, y, z) per marker]}."""
        bones, markers = bones or {}, markers or {}
        sets = b"".join(
            _text(n) + _u32(len(p)) + b"".join(_floats(x) for x in p) for n, p in markers.items()
        )
        skeletons = b""
        for sk_id, positions in bones.items():
            skeletons += _u32(sk_id) + _u32(len(positions))
            for k, pos in enumerate(positions):
                skeletons += _u32((sk_id << 16) | (k + 1)) + _floats(pos or (0.0, 0.0, 0.0))
                skeletons += _floats((0.0, 0.0, 0.0, 1.0)) + _floats((0.0,))
                skeletons += struct.pack("<H", 0 if pos is None else 1)
        payload = _u32(number) + self._section(len(markers), sets) + self._section(0, b"")
        payload += self._section(0, b"") + self._section(len(bones), skeletons)
        if self.version >= (4, 1):
            payload += self._section(0, b"")  # assets
        payload += self._section(0, b"") * 3  # labelled markers, force plates, devices
        payload += _u32(0) + _u32(0) + struct.pack("<d", timestamp) + struct.pack("<3Q", 0, 0, 0)
        payload += struct.pack("<H", 0)
        self._send(FRAMEOFDATA, payload)
