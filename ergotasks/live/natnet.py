"""``ergotasks natnet``: an OptiTrack NatNet client that publishes ergotasks' marker stream.

It connects to Motive's NatNet server by unicast (Motive: Streaming pane, Transmission Type
Unicast; client: the ``natnet`` package), reads the data descriptions once (the names of the
skeletons' bones, the marker sets' markers and the rigid bodies), and for every frame of data
turns the named positions into the six joint centres with a marker set (the ``motive``
skeleton bones by default detection, or ``--markers``: :mod:`ergotasks.io.markers`) and
publishes one :mod:`ergotasks.live.schema` marker message on a ZeroMQ XPUB socket, the one
``ergotasks live --from`` subscribes to.

Per frame, a position is missing (``null`` in the message, so ``live`` holds the last good
posture) when its bone or rigid body is not tracked (its tracking-valid flag off) or a
marker-set marker is exactly at the origin (how an occluded marker is sent). Positions are in
metres, in Motive's streaming axes; the message's ``up`` is the skeleton's Hip-to-Head axis
when the skeleton is streamed, else y (Motive's default Up Axis), or ``--up``.

Source: OptiTrack, NatNet SDK documentation (unicast transmission, data descriptions, frame
of data, skeleton bone IDs ``(skeleton << 16) | bone``), https://docs.optitrack.com/developer-tools/natnet-sdk.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ergotasks.exceptions import ErgotasksError, InputError, import_dependency
from ergotasks.human.torso import up_vector
from ergotasks.io.markers import apply_marker_set, detect, load_marker_set
from ergotasks.io.motive import vertical_axis
from ergotasks.io.points import PointSet
from ergotasks.io.recording import MARKER_NAMES
from ergotasks.live.schema import encode_end, encode_markers
from ergotasks.live.stream import bind_publisher, check_url

__all__ = ["NatNetNames", "bridge_natnet", "frame_points"]


@dataclass
class NatNetNames:
    """Names from NatNet data descriptions.

    Attributes:
        bones: (skeleton ID, bone ID) -> ``"Skeleton:Bone"``.
        marker_sets: Marker set name -> ``"Set:Marker"`` per marker, in data order.
        rigid_bodies: Rigid body ID -> its name.
    """

    bones: dict[tuple[int, int], str] = field(default_factory=dict)
    marker_sets: dict[str, list[str]] = field(default_factory=dict)
    rigid_bodies: dict[int, str] = field(default_factory=dict)

    @classmethod
    def from_descriptions(cls, descriptions: Any) -> NatNetNames:
        """From a ``natnet.DataDescriptions`` (the ``all`` marker set, unnamed, is skipped)."""
        names = cls()
        for sk in descriptions.skeletons:
            for rb in sk.rigid_body_descriptions:
                names.bones[(sk.id_num, rb.id_num)] = f"{sk.name}:{rb.name}"
        for ms in descriptions.marker_sets:
            if ms.name.lower() != "all":
                names.marker_sets[ms.name] = [f"{ms.name}:{m}" for m in ms.marker_names]
        for rb in descriptions.rigid_bodies:
            if rb.name:
                names.rigid_bodies[rb.id_num] = rb.name
        return names


def _position(pos: Any, tracked: bool | None = True) -> np.ndarray:
    p = np.asarray(pos, dtype=float)
    return p if tracked is not False else np.full(3, np.nan)


def frame_points(frame: Any, names: NatNetNames) -> dict[str, np.ndarray]:
    """Named positions (3,) [m] of a ``natnet.DataFrame``; NaN where not tracked. A marker
    set whose marker count differs from its description (the model changed) is left out."""
    points: dict[str, np.ndarray] = {}
    for ms in frame.marker_sets or ():
        labels = names.marker_sets.get(ms.model_name, ())
        if len(labels) == len(ms.marker_pos_list):  # else the descriptions are stale
            for label, pos in zip(labels, ms.marker_pos_list, strict=True):
                points[label] = _position(pos, tracked=any(pos))
    for rb in frame.rigid_bodies or ():
        if rb.id_num in names.rigid_bodies:
            points[names.rigid_bodies[rb.id_num]] = _position(rb.pos, rb.tracking_valid)
    for sk in frame.skeletons or ():
        for rb in sk.rigid_bodies:
            label = names.bones.get((sk.id_num, rb.id_num & 0xFFFF))
            if label is not None:
                points[label] = _position(rb.pos, rb.tracking_valid)
    return points


def _one_frame(points: Mapping[str, np.ndarray], source: str) -> PointSet:
    """The named positions (3,) of one frame as a one-frame :class:`PointSet`."""
    return PointSet(np.zeros(1), {k: v[None] for k, v in points.items()}, source)


def bridge_natnet(
    server: str,
    url: str,
    *,
    local: str = "127.0.0.1",
    command_port: int = 1510,
    markers: str | None = None,
    up: np.ndarray | None = None,
    frames: int | None = None,
    wait_s: float = 30.0,
    timeout_s: float = 2.0,
    log: Callable[[str], None] | None = None,
) -> int:
    """Publish NatNet frames from ``server`` as marker messages on ``url``; return the number
    sent. Ends after ``frames`` frames, on a stall of ``timeout_s``, or on Ctrl-C (the end
    message is sent in every case).

    Raises:
        InputError: bad URL or frame count; the streamed names match no marker set.
        ErgotasksError: the address cannot be bound, nobody subscribed within ``wait_s``,
            the server did not answer or sent no descriptions, or the stream stalled.
    """
    natnet = import_dependency("natnet", "ergotasks natnet")
    check_url(url, "--to")
    if frames is not None and frames < 1:
        raise InputError(f"--frames must be >= 1, got {frames}")
    chosen = load_marker_set(markers)
    source = f"natnet {server}:{command_port}"
    sock = bind_publisher(url, wait_s, log, "natnet")
    client = None
    sent = 0
    try:
        inbox: queue.Queue = queue.Queue()
        client = natnet.NatNetClient(
            server_ip_address=server,
            local_ip_address=local,
            command_port=command_port,
            use_multicast=False,
        )
        client.on_data_description_received_event.handlers.append(lambda d: inbox.put(("d", d)))
        client.on_data_frame_received_event.handlers.append(lambda f: inbox.put(("f", f)))
        try:
            client.connect(timeout=wait_s)
        except TimeoutError:
            raise ErgotasksError(
                f"--server {server}:{command_port}: no NatNet server answered within "
                f"{wait_s:g} s (in Motive: Streaming pane, Transmission Type Unicast)"
            ) from None
        client.run_async()
        client.request_modeldef()
        names = _descriptions(inbox, wait_s, server)
        if log:
            log(
                f"natnet: {len(names.bones)} bones, {sum(map(len, names.marker_sets.values()))}"
                f" set markers, {len(names.rigid_bodies)} rigid bodies from {server}"
            )
        marker_set, vertical = chosen, up
        while frames is None or sent < frames:
            try:
                kind, item = inbox.get(timeout=timeout_s)
            except queue.Empty:
                raise ErgotasksError(
                    f"--server {server}: no frame for {timeout_s:g} s (stream stalled); "
                    f"{sent} frames sent"
                ) from None
            if kind != "f":
                continue
            one = _one_frame(frame_points(item, names), source)
            if marker_set is None:
                marker_set = detect(one)
            if vertical is None:
                vertical = up_vector(vertical_axis(one.points))
            rec = apply_marker_set(one, marker_set, vertical).recording
            centres = {m: rec.markers[m][0] for m in MARKER_NAMES}
            stamp = item.suffix.timestamp
            sock.send(
                encode_markers(
                    item.prefix.frame_number,
                    stamp,
                    centres,
                    sent_unix_s=time.time(),
                    up=tuple(vertical),
                )
            )
            sent += 1
    finally:
        if sent:
            sock.send(encode_end(sent))
        if client is not None:
            client.shutdown()
        sock.close()
    if log:
        log(f"natnet: sent {sent} frames")
    return sent


def _descriptions(inbox: queue.Queue, wait_s: float, server: str) -> NatNetNames:
    deadline = time.monotonic() + wait_s
    while True:
        try:
            kind, item = inbox.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            raise ErgotasksError(
                f"--server {server}: no data descriptions within {wait_s:g} s"
            ) from None
        if kind == "d":
            return NatNetNames.from_descriptions(item)
