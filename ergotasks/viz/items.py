"""Scene items: the handles of robots, boxes, frames, skeletons and ellipsoids (each turns
its state into node poses), and the helpers that turn robot geometry into meshcat objects."""

from __future__ import annotations

import base64
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ergotasks.exceptions import InputError, ModelError
from ergotasks.human.torso import TorsoFrame
from ergotasks.posegen import validate_pose
from ergotasks.viz._meshcat import mg, mtf
from ergotasks.viz.geometry import (
    JOINTS,
    SKELETON_BODY_LINES,
    NodePose,
    SkeletonArm,
    WorldEllipsoid,
    _ellipsoid_parts,
    _to_skeleton,
    body_capsules,
    body_segment_names,
    check_body_points,
    segment_pose,
    skeleton_points,
    whole_body_capsules,
    whole_body_segments,
)

if TYPE_CHECKING:
    from ergotasks.human.model import HumanModel
    from ergotasks.viz.meshcat_scene import Scene


def _material(color: int, opacity: float) -> mg.MeshPhongMaterial:
    return mg.MeshPhongMaterial(color=color, opacity=opacity)


class _Item:
    """Base of the handles: a named item under ``<kind>/<name>`` of a scene."""

    kind = ""

    def __init__(self, scene: Scene, name: str) -> None:
        self._scene = scene
        self.name = name
        self.path = f"{self.kind}/{name}"

    def _send(self, poses: Sequence[NodePose]) -> None:
        for p in poses:
            self._scene._set_transform(p.path, p.matrix)


class RobotHandle(_Item):
    """A robot drawn from its pinocchio visual (or collision) model.

    Attributes:
        name: Item name; nodes live under ``robots/<name>/``.
        model: pinocchio model (its ``nq`` sizes ``q``).
        geometry: pinocchio GeometryModel that is drawn.
        node_paths: Scene path of each geometry, in ``geometry.geometryObjects`` order.
        q: Last configuration sent [rad] (pinocchio order).
    """

    kind = "robots"

    def __init__(
        self, scene: Scene, name: str, model: pin.Model, geometry: pin.GeometryModel
    ) -> None:
        super().__init__(scene, name)
        self.model = model
        self.data = model.createData()
        self.geometry = geometry
        self.geometry_data = pin.GeometryData(geometry)
        self.node_paths = tuple(f"{self.path}/{g.name}" for g in geometry.geometryObjects)
        self.q = pin.neutral(model)

    def check_q(self, q: object) -> np.ndarray:
        """``q`` as a finite (nq,) array, or :class:`InputError`."""
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.model.nq,) or not np.all(np.isfinite(arr)):
            raise InputError(
                f"robot {self.name!r} q must be {self.model.nq} finite values [rad], "
                f"got shape {arr.shape}"
            )
        return arr

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World pose oMg (4x4) of every geometry at ``q``, by scene path (pinocchio FK)."""
        q = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geometry, self.geometry_data)
        return {
            path: self.geometry_data.oMg[i].homogeneous.copy()
            for i, path in enumerate(self.node_paths)
        }

    def _poses(self, q: object) -> list[NodePose]:
        return [NodePose(p, m) for p, m in self.placements(self.check_q(q)).items()]

    def set_q(self, q: np.ndarray) -> None:
        """Move the robot to configuration ``q`` (nq,) [rad]."""
        q = self.check_q(q)
        self._send(self._poses(q))
        self.q = q.copy()


class BoxHandle(_Item):
    """A box (the carried object). Attributes: ``name``, ``size`` (3,) [m], ``pose`` 4x4."""

    kind = "objects"

    def __init__(self, scene: Scene, name: str, size: np.ndarray) -> None:
        super().__init__(scene, name)
        self.size = size
        self.pose = np.eye(4)

    def _poses(self, pose: object) -> list[NodePose]:
        return [NodePose(self.path, validate_pose(pose, f"object {self.name!r} pose"))]

    def set_pose(self, pose: np.ndarray) -> None:
        """Place the box: 4x4 pose (or (position, rotation)) of its centre in the world."""
        poses = self._poses(pose)
        self._send(poses)
        self.pose = poses[0].matrix.copy()


class FrameHandle(_Item):
    """A triad (target frame). Attributes: ``name``, ``length`` [m], ``pose`` 4x4."""

    kind = "frames"

    def __init__(self, scene: Scene, name: str, length: float) -> None:
        super().__init__(scene, name)
        self.length = length
        self.pose = np.eye(4)

    def _poses(self, pose: object) -> list[NodePose]:
        return [NodePose(self.path, validate_pose(pose, f"frame {self.name!r} pose"))]

    def set_pose(self, pose: np.ndarray) -> None:
        """Place the triad at a 4x4 pose (or (position, rotation))."""
        poses = self._poses(pose)
        self._send(poses)
        self.pose = poses[0].matrix.copy()


class SkeletonHandle(_Item):
    """A human upper-body skeleton: joint spheres and segment cylinders.

    Attributes:
        name: Item name; nodes live under ``skeletons/<name>/``.
        sides: The arms drawn (fixed when added).
        segments: Segment names, e.g. ``left_upper_arm``, ``shoulders``, ``trunk``.
        trunk_length: Length of the trunk line below the shoulder midpoint [m] (0: none).
        body: A whole body's points (world, fixed; :data:`~ergotasks.viz.geometry.BODY_POINTS`)
            drawn as the lines of :data:`~ergotasks.viz.geometry.SKELETON_BODY_LINES` (spine,
            head, pelvis, legs) instead of the trunk line, or None.
        points: Last joint centres sent, per side.
    """

    kind = "skeletons"

    def __init__(
        self,
        scene: Scene,
        name: str,
        sides: tuple[str, ...],
        trunk_length: float,
        body: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        super().__init__(scene, name)
        self.sides = sides
        self.trunk_length = trunk_length
        self.body = None if body is None else check_body_points(body, f"skeleton {name!r}")
        segs = [f"{s}_{seg}" for s in sides for seg in ("upper_arm", "forearm")]
        if len(sides) == 2:
            segs.append("shoulders")
            if trunk_length > 0.0 and self.body is None:
                segs.append("trunk")
        if self.body is not None:
            segs.extend(SKELETON_BODY_LINES)
        self.segments = tuple(segs)
        self.points: dict[str, SkeletonArm] = {}

    def _segment_ends(self, pts: dict[str, SkeletonArm]) -> dict[str, tuple[np.ndarray, ...]]:
        ends: dict[str, tuple[np.ndarray, ...]] = {}
        for s in self.sides:
            ends[f"{s}_upper_arm"] = (pts[s].shoulder, pts[s].elbow)
            ends[f"{s}_forearm"] = (pts[s].elbow, pts[s].wrist)
        if "shoulders" in self.segments:
            ends["shoulders"] = (pts["right"].shoulder, pts["left"].shoulder)
        if "trunk" in self.segments:
            mid = 0.5 * (pts["left"].shoulder + pts["right"].shoulder)
            ends["trunk"] = (mid, mid - np.array([0.0, 0.0, self.trunk_length]))
        if self.body is not None:
            for seg, (a, b) in SKELETON_BODY_LINES.items():
                ends[seg] = (self.body[a], self.body[b])
        return ends

    def _check(self, points: object) -> dict[str, SkeletonArm]:
        pts = _to_skeleton(points)
        if tuple(pts) != self.sides:
            raise InputError(
                f"skeleton {self.name!r} was added with sides {self.sides}, got {tuple(pts)}"
            )
        return pts

    def _poses(self, points: object) -> list[NodePose]:
        pts = self._check(points)
        out = []
        for s in self.sides:
            for j, p in zip(JOINTS, pts[s], strict=True):
                m = np.eye(4)
                m[:3, 3] = p
                out.append(NodePose(f"{self.path}/{s}_{j}", m))
        for seg, (a, b) in self._segment_ends(pts).items():
            sp = segment_pose(a, b)
            out.append(NodePose(f"{self.path}/{seg}", sp.pose))
            out.append(
                NodePose(f"{self.path}/{seg}/shape", np.diag([1.0, sp.length, 1.0, 1.0]), True)
            )
        return out

    def set_points(self, points: Mapping[str, Any]) -> None:
        """Move the joints: side -> {shoulder, elbow, wrist} world positions [m]."""
        pts = self._check(points)
        self._send(self._poses(pts))
        self.points = pts


class BodyHandle(_Item):
    """A human body of capsules (:func:`~ergotasks.viz.geometry.body_capsules`) whose arms
    follow the arm joint angles; the public API a live viewer updates (:meth:`set_q`).

    Nodes: ``bodies/<name>/<segment>`` (rigid pose, origin at the midpoint, y along the
    segment), ``.../shape`` (unit cylinder scaled to the length), ``.../start`` and ``.../end``
    (the end spheres, at y = -length/2 and +length/2).

    Attributes:
        name: Item name.
        model: Human model (arm geometry in the torso frame).
        torso: Torso frame in the world.
        height: Body height H [m] that places the trunk, head and legs.
        floor_z: Floor height [m] (world z), or None: no legs.
        body: A whole body's points (world, fixed), drawn by
            :func:`~ergotasks.viz.geometry.whole_body_capsules` (its trunk, head and legs
            instead of the standing ones placed from the height), or None.
        segments: Capsule names.
        q: Last arm angles sent, (2, 4) [rad] (left, right).
    """

    kind = "bodies"

    def __init__(
        self,
        scene: Scene,
        name: str,
        model: HumanModel,
        torso: TorsoFrame,
        height: float,
        floor_z: float | None,
        q: np.ndarray,
        body: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        super().__init__(scene, name)
        self.model = model
        self.torso = torso
        self.height = float(height)
        self.floor_z = floor_z
        self.body = None if body is None else check_body_points(body, f"body {name!r}")
        caps = self.capsules(q)
        if self.body is not None:
            self.segments = whole_body_segments()
        else:
            self.segments = body_segment_names(legs="left_thigh" in caps)
        self.q = np.zeros((2, 4))

    def check_q(self, q: object) -> np.ndarray:
        """Arm angles as a finite (2, 4) array [rad] (left, right), or :class:`InputError`."""
        arr = np.asarray(q, dtype=float)
        if arr.shape != (2, 4) or not np.all(np.isfinite(arr)):
            raise InputError(
                f"body {self.name!r} q must be (2, 4) finite angles [rad] (left, right arm), "
                f"got shape {arr.shape}"
            )
        return arr

    def capsules(self, q: object) -> dict[str, Any]:
        """The body's capsules at arm angles ``q`` (2, 4) [rad], by segment name."""
        arr = self.check_q(q)
        arms = skeleton_points(self.model, arr[0], arr[1], self.torso)
        if self.body is not None:
            return whole_body_capsules(arms, self.body, self.height)
        return body_capsules(arms, self.torso, self.height, self.floor_z)

    def _poses(self, q: object) -> list[NodePose]:
        out = []
        for seg, cap in self.capsules(q).items():
            sp = segment_pose(cap.start, cap.end)
            half = 0.5 * sp.length if sp.length > 1e-6 else 0.0
            out.append(NodePose(f"{self.path}/{seg}", sp.pose))
            out.append(
                NodePose(f"{self.path}/{seg}/shape", np.diag([1.0, sp.length, 1.0, 1.0]), True)
            )
            for end, y in (("start", -half), ("end", half)):
                m = np.eye(4)
                m[1, 3] = y
                out.append(NodePose(f"{self.path}/{seg}/{end}", m))
        return out

    def set_q(self, q_left: np.ndarray, q_right: np.ndarray) -> None:
        """Move the arms to (q_left, q_right), each (4,) [rad]; the rest of the body stays."""
        ql, qr = np.asarray(q_left, dtype=float), np.asarray(q_right, dtype=float)
        if ql.shape != (4,) or qr.shape != (4,):
            raise InputError(
                f"body {self.name!r} q must be (2, 4) finite angles [rad] (left, right arm), "
                f"got arms of shapes {ql.shape} and {qr.shape}"
            )
        q = self.check_q(np.stack([ql, qr]))
        self._send(self._poses(q))
        self.q = q.copy()


class EllipsoidHandle(_Item):
    """A (force) ellipsoid: a unit sphere mapped by :func:`ellipsoid_matrix`.

    Attributes:
        name: Item name; nodes ``ellipsoids/<name>`` (rigid) and ``.../shape`` (radii).
        scale: Drawing scale [m per unit of the semi-axes].
        max_radius: Cap on the drawn radii [m], or None.
        matrix: Last full 4x4 sent, ``[[D diag(scale * a), c], [0, 1]]``.
    """

    kind = "ellipsoids"

    def __init__(self, scene: Scene, name: str, scale: float, max_radius: float | None) -> None:
        super().__init__(scene, name)
        self.scale = scale
        self.max_radius = max_radius
        self.matrix = np.eye(4)

    def _poses(self, value: object) -> list[NodePose]:
        center, semi_axes, directions = _ellipsoid_value(value, self.name)
        pose, radii = _ellipsoid_parts(
            center, semi_axes, directions, self.scale, self.max_radius, f"ellipsoid {self.name!r}"
        )
        return [
            NodePose(self.path, pose),
            NodePose(f"{self.path}/shape", np.diag([*radii, 1.0]), True),
        ]

    def set(self, center: np.ndarray, semi_axes: np.ndarray, directions: np.ndarray) -> None:
        """Move/reshape: centre [m], semi-axes (3,), directions (3, 3) columns (world)."""
        poses = self._poses((center, semi_axes, directions))
        self._send(poses)
        self.matrix = poses[0].matrix @ poses[1].matrix


def _ellipsoid_value(value: object, name: str) -> tuple[Any, Any, Any]:
    if isinstance(value, WorldEllipsoid):
        return value.center, value.semi_axes, value.directions
    if isinstance(value, Sequence) and len(value) == 3:
        return value[0], value[1], value[2]
    raise InputError(
        f"ellipsoid {name!r} state must be a WorldEllipsoid or (center, semi_axes, directions), "
        f"got {value!r}"
    )


_IMAGE_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}


def _dae_resources(dae_path: Path, text: str) -> dict[str, str]:
    """Texture images referenced by a Collada file, as data URIs keyed as written."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"cannot parse the Collada mesh {dae_path}: {exc}") from exc
    out = {}
    for elem in root.iter():
        if not elem.tag.endswith("library_images"):
            continue
        for sub in elem.iter():
            if not sub.tag.endswith("init_from") or not (sub.text or "").strip():
                continue
            ref = sub.text.strip()
            img = Path(ref.removeprefix("file://"))
            img = img if img.is_absolute() else dae_path.parent / img
            mime = _IMAGE_MIME.get(img.suffix.lower())
            if mime is None or not img.is_file():
                raise ModelError(
                    f"{dae_path}: texture {ref!r} is not a readable .png/.jpg file ({img})"
                )
            out[ref] = f"data:{mime};base64," + base64.b64encode(img.read_bytes()).decode()
    return out


def _key_frame(frame: Any, pose: NodePose) -> None:
    """Position, quaternion (and scale) keys of one node; the matrix is R diag(s), s > 0."""
    m = pose.matrix
    s = np.linalg.norm(m[:3, :3], axis=0)
    rot = np.eye(4)
    rot[:3, :3] = m[:3, :3] / s
    w, x, y, z = mtf.quaternion_from_matrix(rot)
    frame.set_property("position", "vector3", [float(v) for v in m[:3, 3]])
    frame.set_property("quaternion", "quaternion", [float(x), float(y), float(z), float(w)])
    if pose.scaled:
        frame.set_property("scale", "vector3", [float(v) for v in s])
