"""Meshcat scenes of a co-carrying task: robot, carried object, human skeletons, force
ellipsoids and target frames, with an optional animation, exported as one self-contained HTML
file or shown live.

The module is split by concern: :mod:`~ergotasks.viz.geometry` (pure poses and value types),
:mod:`~ergotasks.viz.scene_tree` (the recorded tree), :mod:`~ergotasks.viz.items` (the
handles), :mod:`~ergotasks.viz.html_export` (the offline page) and
:mod:`~ergotasks.viz.server` (the live viewer process); :class:`Scene` ties them together and
this module re-exports their public names.

A :class:`Scene` owns no global state. Every drawing command goes through a recording window
(meshcat's ``Visualizer(window=...)``) that keeps the scene tree the way meshcat's own server
does (per node: object, properties, transform; the animation at the root). Hence

* no server process is started unless asked for (:meth:`Scene.open_viewer`, :func:`serve`):
  building a scene and writing ``scene.html`` is headless and spawns nothing;
* :meth:`Scene.static_html` builds the HTML offline from the recorded tree: the viewer's
  ``main.min.js`` inlined and every command embedded as base64-encoded msgpack, the same
  payload bytes the meshcat server would embed. Opening it needs no server and no network;
* a live viewer attached later (or passed in) receives the whole recorded scene, then every
  further command.

World frame: the robot frame R of the paper (z up, metres). Paths (relative to the scene root,
``/meshcat/<root>``; :data:`KINDS` are the folders)::

    robots/<name>/<geometry>          rigid pose oMg of each pinocchio visual geometry
    robots/<name>/<geometry>/shape    fixed: mesh scale (and z-axis cylinders turned to y)
    objects/<name>                    box pose
    skeletons/<name>/<side>_<joint>   sphere at the joint (shoulder, elbow, wrist)
    skeletons/<name>/<segment>        rigid pose of a segment: origin at its midpoint, y along
    skeletons/<name>/<segment>/shape  it; the child scales a unit-height cylinder to its length
    ellipsoids/<name>                 rigid pose [R, c] (R = the semi-axis directions)
    ellipsoids/<name>/shape           diag(scale * semi_axes) applied to a unit sphere
    frames/<name>                     triad (x red, y green, z blue)

Segments: ``<side>_upper_arm`` (shoulder to elbow), ``<side>_forearm`` (elbow to wrist),
``shoulders`` (right to left shoulder, the torso line) and ``trunk`` (from the shoulder
midpoint straight down by ``trunk_length``) when both arms are given.

Meshes: ``.dae`` visuals keep their own Collada materials (meshcat's ``_meshfile_object``, as
pinocchio's MeshcatVisualizer does) unless a ``color`` is given, in which case they are loaded
with :class:`meshcat.geometry.DaeMeshGeometry` and that colour. ``.stl`` and ``.obj`` go through
:class:`~meshcat.geometry.StlMeshGeometry` / :class:`~meshcat.geometry.ObjMeshGeometry`.
Geometric primitives (box, sphere, cylinder, capsule as a cylinder, ellipsoid) map to meshcat
primitives. meshcat's Collada path ignores the file's ``up_axis`` and ``unit`` (it merges the
geometry under the untransformed root), as pinocchio's own viewer does; the Panda meshes are
drawn correctly that way.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ergotasks.exceptions import InputError, ModelError
from ergotasks.human.torso import TorsoFrame
from ergotasks.posegen import validate_position
from ergotasks.viz._meshcat import Delete, MeshcatPath, mc_animation, meshcat, mg
from ergotasks.viz.geometry import (
    _Y_TO_Z,
    ELLIPSOID_COLORS,
    FLOOR_COLOR,
    FLOOR_THICKNESS,
    HUMAN_COLOR,
    INITIAL_COLOR,
    JOINTS,
    KINDS,
    OBJECT_COLOR,
    OPTIMISED_COLOR,
    AnimationInfo,
    CameraFraming,
    SegmentPose,
    SkeletonArm,
    WorldEllipsoid,
    _color,
    _name,
    _positive,
    _to_skeleton,
    ellipsoid_matrix,
    framing_camera,
    scene_bounds,
    segment_pose,
    skeleton_points,
    wrist_force_ellipsoids,
)
from ergotasks.viz.html_export import _version, static_page
from ergotasks.viz.items import (
    BodyHandle,
    BoxHandle,
    EllipsoidHandle,
    FrameHandle,
    RobotHandle,
    SkeletonHandle,
    _dae_resources,
    _Item,
    _key_frame,
    _material,
)
from ergotasks.viz.scene_tree import _RecordingWindow, _send_to, _SetMeshFileObject
from ergotasks.viz.server import (
    SERVER_START_TIMEOUT,
    _start_local_visualizer,
    close_visualizer,
    serve,
)

if TYPE_CHECKING:
    from ergotasks.human.model import HumanModel

STILL_TOLERANCE = 1e-12  # [m] and rotation entries: a node this close to still gets no track
_PRIMITIVES = ("Box", "Sphere", "Cylinder", "Capsule", "Ellipsoid")

__all__ = [
    "FLOOR_COLOR",
    "HUMAN_COLOR",
    "BodyHandle",
    "CameraFraming",
    "ELLIPSOID_COLORS",
    "INITIAL_COLOR",
    "JOINTS",
    "KINDS",
    "OBJECT_COLOR",
    "OPTIMISED_COLOR",
    "AnimationInfo",
    "BoxHandle",
    "EllipsoidHandle",
    "FrameHandle",
    "RobotHandle",
    "Scene",
    "SegmentPose",
    "SkeletonArm",
    "SkeletonHandle",
    "WorldEllipsoid",
    "close_visualizer",
    "ellipsoid_matrix",
    "segment_pose",
    "serve",
    "skeleton_points",
    "wrist_force_ellipsoids",
]


# ----------------------------------------------------------------------------------------
# Scene
# ----------------------------------------------------------------------------------------


class Scene:
    """A meshcat scene of a co-carrying task, recorded so that it can be exported or replayed.

    Args:
        vis: A meshcat Visualizer to draw into live (its path is the scene's base, normally
            ``/meshcat``). The scene does not own it: :meth:`close` leaves its server alone.
            None (default): record only; :meth:`open_viewer` starts a server on demand.
        root: Folder under the base that holds everything this scene draws.

    Use as a context manager (or call :meth:`close`) so that a viewer started by the scene is
    shut down.
    """

    def __init__(self, vis: meshcat.Visualizer | None = None, root: str = "ergotasks") -> None:
        self.root = _name(root, "scene root")
        self._window = _RecordingWindow()
        base_path = vis.path if vis is not None else MeshcatPath(("meshcat",))
        self._base = meshcat.Visualizer.view_into(self._window, base_path)
        self._vis = self._base[self.root]
        self._items: dict[str, dict[str, _Item]] = {k: {} for k in KINDS}
        self._mesh_text: dict[str, str] = {}
        self._live: meshcat.Visualizer | None = None
        self._owned = False
        self.legend: list[tuple[str, str]] = []
        self.view_center = np.zeros(3)
        if vis is not None:
            self.attach(vis)

    # ------------------------------------------------------------------ live viewer

    @property
    def visualizer(self) -> meshcat.Visualizer | None:
        """The attached live Visualizer, or None."""
        return self._live

    @property
    def base_path(self) -> str:
        """Absolute meshcat path of the scene root, e.g. ``/meshcat/ergotasks``."""
        return self._vis.path.lower()

    def attach(self, vis: meshcat.Visualizer, owned: bool = False) -> None:
        """Draw into ``vis`` from now on; the recorded scene is sent to it first.

        ``owned=True`` makes :meth:`close` shut its server down.
        """
        if self._live is not None:
            self.detach()
        for command in self._window.commands():
            _send_to(vis.window, command)
        self._window.target = vis.window
        self._live = vis
        self._owned = owned

    def detach(self) -> None:
        """Stop forwarding to the live viewer; shut it down if the scene started it."""
        live, owned = self._live, self._owned
        self._window.target = None
        self._live = None
        self._owned = False
        if live is not None and owned:
            close_visualizer(live)

    def open_viewer(self, timeout: float = SERVER_START_TIMEOUT) -> meshcat.Visualizer:
        """The live viewer, starting a local meshcat server if none is attached.

        The server (meshcat's ZMQ/websocket bridge) runs in a child process, listens on
        127.0.0.1 only and is owned by the scene: :meth:`close` terminates it. Its URL is
        ``scene.visualizer.url()``.
        """
        if self._live is not None:
            return self._live
        vis = _start_local_visualizer(timeout)
        try:
            self.attach(vis, owned=True)
        except BaseException:
            close_visualizer(vis)
            raise
        return vis

    def close(self) -> None:
        """Detach the live viewer, terminating its server if the scene started it."""
        self.detach()

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ low level

    def _node(self, path: str) -> meshcat.Visualizer:
        return self._vis[path]

    def _set_transform(self, path: str, matrix: np.ndarray) -> None:
        self._node(path).set_transform(np.array(matrix, dtype=float))

    def _register(self, item: _Item) -> None:
        if item.name in self._items[item.kind]:
            raise InputError(
                f"the scene already has {item.kind[:-1]} {item.name!r}; "
                f"remove it first (scene.remove({item.kind!r}, {item.name!r}))"
            )
        self._items[item.kind][item.name] = item

    def _get(self, kind: str, name: str) -> Any:
        if kind not in KINDS:
            raise InputError(f"kind must be one of {KINDS}, got {kind!r}")
        try:
            return self._items[kind][name]
        except KeyError:
            have = sorted(self._items[kind])
            raise InputError(f"the scene has no {kind[:-1]} {name!r}; it has {have}") from None

    def item(self, kind: str, name: str) -> Any:
        """The handle of item ``name`` of ``kind`` (one of :data:`KINDS`)."""
        return self._get(kind, name)

    def items(self, kind: str) -> dict[str, Any]:
        """Handles of one kind, by name (a copy)."""
        if kind not in KINDS:
            raise InputError(f"kind must be one of {KINDS}, got {kind!r}")
        return dict(self._items[kind])

    def remove(self, kind: str, name: str) -> None:
        """Delete an item and its nodes."""
        item = self._get(kind, name)
        self._window.send(Delete(self._node(item.path).path))
        del self._items[kind][name]

    def transform(self, path: str) -> np.ndarray | None:
        """Last 4x4 transform sent to ``path`` (relative to the root), or None."""
        entries = self._vis.path.entries + tuple(e for e in path.split("/") if e)
        node = self._window.node(entries)
        if node is None or node.transform is None:
            return None
        return np.array(node.transform.matrix, dtype=float)

    def world_transform(self, path: str) -> np.ndarray:
        """Product of the transforms from the scene root down to ``path`` (4x4)."""
        out = np.eye(4)
        parts = [e for e in path.split("/") if e]
        for k in range(1, len(parts) + 1):
            m = self.transform("/".join(parts[:k]))
            if m is not None:
                out = out @ m
        return out

    def commands(self) -> list[dict[str, Any]]:
        """The lowered meshcat commands that rebuild the scene (dicts, tree order)."""
        return [c.lower() for c in self._window.commands()]

    # ------------------------------------------------------------------ items

    def add_robot(
        self,
        urdf_path: str | os.PathLike[str],
        package_dirs: str | os.PathLike[str] | Sequence[str | os.PathLike[str]] = (),
        *,
        name: str = "robot",
        model: pin.Model | None = None,
        geometry: str = "visual",
        color: object = None,
        opacity: float | None = None,
        q: np.ndarray | None = None,
        primitive_color: object = None,
    ) -> RobotHandle:
        """Draw a robot from its URDF (pinocchio geometry model, meshes embedded).

        Args:
            urdf_path: The URDF file.
            package_dirs: Folders that resolve ``package://`` mesh URIs.
            name: Item name.
            model: pinocchio model of the same URDF (built from it when None).
            geometry: ``"visual"`` or ``"collision"`` geometries, or ``"compact"``: the
                collision meshes plus the visual geometric primitives (boxes, cylinders,
                spheres: CURI's torso, which has no collision geometry), a file near the
                collision one's size.
            color: Override colour for every geometry (0xRRGGBB, '#rrggbb' or RGB(A));
                None keeps the Collada materials and the URDF colours.
            opacity: Override opacity in [0, 1].
            q: Initial configuration [rad] (default ``pinocchio.neutral``).
            primitive_color: With ``"compact"``, colour of the added visual primitives
                (None: their URDF colour).
        """
        name = _name(name, "robot")
        if name in self._items["robots"]:
            raise InputError(f"the scene already has robot {name!r}")
        if geometry not in ("visual", "collision", "compact"):
            raise InputError(
                f"robot geometry must be 'visual', 'collision' or 'compact', got {geometry!r}"
            )
        urdf = Path(urdf_path)
        if not urdf.is_file():
            raise InputError(f"robot URDF {urdf} does not exist")
        if isinstance(package_dirs, str | os.PathLike):
            package_dirs = [package_dirs]
        dirs = [str(Path(d)) for d in package_dirs]
        override = None if color is None else _color(color, opacity, f"robot {name!r}")
        try:
            if model is None:
                model = pin.buildModelFromUrdf(str(urdf))
            gtype = pin.GeometryType.VISUAL if geometry == "visual" else pin.GeometryType.COLLISION
            gmodel = pin.buildGeomFromUrdf(model, str(urdf), gtype, package_dirs=dirs)
            extra = []
            if geometry == "compact":
                vis = pin.buildGeomFromUrdf(
                    model, str(urdf), pin.GeometryType.VISUAL, package_dirs=dirs
                )
                extra = [g for g in vis.geometryObjects if type(g.geometry).__name__ in _PRIMITIVES]
                for g in extra:
                    g.name = f"visual_{g.name}"
                    gmodel.addGeometryObject(g)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(
                f"pinocchio cannot load the {geometry} model of {urdf}: {exc}"
            ) from exc
        handle = RobotHandle(self, name, model, gmodel)
        prim = None if primitive_color is None else _color(primitive_color, opacity, name)
        extra_names = {g.name for g in extra}
        for gobj, path in zip(gmodel.geometryObjects, handle.node_paths, strict=True):
            use = prim if (prim is not None and gobj.name in extra_names) else override
            self._add_geometry(gobj, path, use, opacity, urdf)
        self._register(handle)
        handle.set_q(handle.q if q is None else q)
        return handle

    def _add_geometry(
        self,
        gobj: pin.GeometryObject,
        path: str,
        override: tuple[int, float] | None,
        opacity: float | None,
        urdf: Path,
    ) -> None:
        geom = gobj.geometry
        kind = type(geom).__name__
        rgba = np.clip(np.asarray(gobj.meshColor, dtype=float), 0.0, 1.0)
        color, alpha = override if override is not None else _color(rgba, opacity, gobj.name)
        material = _material(color, alpha)
        shape = self._node(f"{path}/shape")
        fixed = np.eye(4)
        if kind == "Box":
            shape.set_object(mg.Box((2.0 * np.asarray(geom.halfSide)).tolist()), material)
        elif kind == "Sphere":
            shape.set_object(mg.Sphere(float(geom.radius)), material)
        elif kind in ("Cylinder", "Capsule"):
            shape.set_object(
                mg.Cylinder(2.0 * float(geom.halfLength), float(geom.radius)), material
            )
            fixed = _Y_TO_Z.copy()
        elif kind == "Ellipsoid":
            shape.set_object(mg.Ellipsoid(np.asarray(geom.radii, dtype=float)), material)
        elif gobj.meshPath:
            mesh = Path(gobj.meshPath)
            ext = mesh.suffix.lower()
            if not mesh.is_file():
                raise ModelError(f"{urdf}: mesh {mesh} of geometry {gobj.name!r} does not exist")
            if ext == ".dae":
                text = self._mesh_text.get(str(mesh))
                if text is None:
                    text = mesh.read_text(encoding="utf-8", errors="replace")
                    self._mesh_text[str(mesh)] = text
                if override is None:
                    self._window.send(
                        _SetMeshFileObject(shape.path, "dae", text, _dae_resources(mesh, text))
                    )
                else:
                    shape.set_object(mg.MeshGeometry(text, "dae"), material)
            elif ext == ".stl":
                shape.set_object(mg.StlMeshGeometry.from_file(str(mesh)), material)
            elif ext == ".obj":
                shape.set_object(mg.ObjMeshGeometry.from_file(str(mesh)), material)
            else:
                raise ModelError(
                    f"{urdf}: geometry {gobj.name!r} uses mesh {mesh}; meshcat draws only "
                    ".dae, .stl and .obj files"
                )
        else:
            raise ModelError(
                f"{urdf}: geometry {gobj.name!r} is a {kind}; the scene draws boxes, spheres, "
                "cylinders, capsules, ellipsoids and .dae/.stl/.obj meshes"
            )
        scale = np.asarray(gobj.meshScale, dtype=float)
        if scale.shape != (3,) or not np.all(np.isfinite(scale)) or np.any(scale == 0.0):
            raise ModelError(f"{urdf}: geometry {gobj.name!r} has mesh scale {scale}")
        fixed[:3, :3] = np.diag(scale) @ fixed[:3, :3]
        if not np.allclose(fixed, np.eye(4)):
            shape.set_transform(fixed)

    def add_object(
        self,
        name: str,
        size: np.ndarray,
        pose: np.ndarray,
        color: object = OBJECT_COLOR,
        opacity: float | None = None,
    ) -> BoxHandle:
        """Draw the carried object as a box of edge lengths ``size`` (3,) [m] at ``pose``."""
        name = _name(name, "object")
        sz = np.asarray(size, dtype=float)
        if sz.shape != (3,) or not np.all(np.isfinite(sz)) or np.any(sz <= 0.0):
            raise InputError(f"object {name!r} size must be 3 positive lengths [m], got {size!r}")
        rgb, alpha = _color(color, opacity, f"object {name!r}")
        handle = BoxHandle(self, name, sz.copy())
        poses = handle._poses(pose)
        self._register(handle)
        self._node(handle.path).set_object(mg.Box(sz.tolist()), _material(rgb, alpha))
        handle.set_pose(poses[0].matrix)
        return handle

    def add_skeleton(
        self,
        name: str,
        points: Mapping[str, Any],
        color: object = INITIAL_COLOR,
        opacity: float | None = None,
        joint_radius: float = 0.03,
        segment_radius: float = 0.015,
        trunk_length: float = 0.5,
        body_points: Mapping[str, Any] | None = None,
    ) -> SkeletonHandle:
        """Draw a skeleton from side -> {shoulder, elbow, wrist} world positions [m].

        Spheres of ``joint_radius`` [m] at the joints, cylinders of ``segment_radius`` [m]
        along the segments; with both arms also the shoulder line and a trunk line of
        ``trunk_length`` [m] (0: none) straight down from the shoulder midpoint. Use
        :data:`INITIAL_COLOR` (grey) and :data:`OPTIMISED_COLOR` (green) for the two postures.
        ``body_points``: a whole body's joint centres (world [m],
        :data:`~ergotasks.viz.geometry.BODY_POINTS`), drawn as spine, head, pelvis and leg
        lines in place of the trunk line (they stay when the arms move).
        """
        name = _name(name, "skeleton")
        pts = _to_skeleton(points)
        rgb, alpha = _color(color, opacity, f"skeleton {name!r}")
        jr = _positive(joint_radius, "skeleton joint_radius")
        sr = _positive(segment_radius, "skeleton segment_radius")
        trunk = float(trunk_length)
        if not (math.isfinite(trunk) and trunk >= 0.0):
            raise InputError(f"skeleton trunk_length must be >= 0 m, got {trunk_length!r}")
        handle = SkeletonHandle(self, name, tuple(pts), trunk, body_points)
        self._register(handle)
        material = _material(rgb, alpha)
        for s in handle.sides:
            for j in JOINTS:
                self._node(f"{handle.path}/{s}_{j}").set_object(mg.Sphere(jr), material)
        for seg in handle.segments:
            self._node(f"{handle.path}/{seg}/shape").set_object(mg.Cylinder(1.0, sr), material)
        handle.set_points(pts)
        return handle

    def add_body(
        self,
        name: str,
        model: HumanModel,
        torso: TorsoFrame,
        height: float,
        q: np.ndarray,
        color: object = HUMAN_COLOR,
        opacity: float | None = None,
        floor_z: float | None = 0.0,
        body_points: Mapping[str, Any] | None = None,
    ) -> BodyHandle:
        """Draw the human as a body of capsules at arm angles ``q`` (2, 4) [rad] (left, right).

        ``torso`` places the body in the world, ``height`` [m] sizes the trunk, head and legs
        (:func:`~ergotasks.viz.geometry.body_capsules`); ``floor_z`` [m] (None: no legs).
        ``body_points``: a whole-body model's joint centres (world [m],
        :data:`~ergotasks.viz.geometry.BODY_POINTS`): its trunk, head and legs are drawn
        there (:func:`~ergotasks.viz.geometry.whole_body_capsules`) instead.
        Move it with ``scene.item("bodies", name).set_q(q_left, q_right)`` or
        :meth:`animate` (``bodies={name: (n, 2, 4)}``).
        """
        name = _name(name, "body")
        rgb, alpha = _color(color, opacity, f"body {name!r}")
        if not isinstance(torso, TorsoFrame):
            raise InputError(f"body {name!r} torso must be a TorsoFrame, got {torso!r}")
        floor = None if floor_z is None else float(floor_z)
        if floor is not None and not math.isfinite(floor):
            raise InputError(f"body {name!r} floor_z must be finite or None, got {floor_z!r}")
        handle = BodyHandle(
            self, name, model, torso, _positive(height, "body height"), floor, q, body_points
        )
        caps = handle.capsules(q)
        self._register(handle)
        material = _material(rgb, alpha)
        for seg in handle.segments:
            r = caps[seg].radius
            self._node(f"{handle.path}/{seg}/shape").set_object(mg.Cylinder(1.0, r), material)
            for end in ("start", "end"):
                self._node(f"{handle.path}/{seg}/{end}").set_object(mg.Sphere(r), material)
        handle.set_q(*handle.check_q(q))
        return handle

    def add_floor(self, size: float = 6.0, z: float = 0.0, color: object = FLOOR_COLOR) -> None:
        """Draw the floor: a thin square slab of edge ``size`` [m] whose top is at ``z`` [m],
        centred under the scene; meshcat's own grid is hidden."""
        sz = _positive(size, "floor size")
        top = float(z)
        if not math.isfinite(top):
            raise InputError(f"floor z must be finite, got {z!r}")
        rgb, alpha = _color(color, None, "floor")
        node = self._node("floor")
        node.set_object(mg.Box([sz, sz, FLOOR_THICKNESS]), _material(rgb, alpha))
        pose = np.eye(4)
        pose[2, 3] = top - 0.5 * FLOOR_THICKNESS
        node.set_transform(pose)
        self._base["/Grid"].set_property("visible", False)

    def content_points(self) -> np.ndarray:
        """World points (n, 3) [m] that outline the items drawn: robot geometry origins,
        box corners, body capsule ends, skeleton joints, ellipsoid centres, frame origins."""
        pts: list[np.ndarray] = []
        for item in self._items["robots"].values():
            pts.extend(m[:3, 3] for m in item.placements(item.q).values())
        for item in self._items["objects"].values():
            half = 0.5 * item.size
            corners = np.array(np.meshgrid(*[(-h, h) for h in half])).reshape(3, -1).T
            pts.extend(item.pose[:3, :3] @ c + item.pose[:3, 3] for c in corners)
        for item in self._items["bodies"].values():
            for cap in item.capsules(item.q).values():
                pts.extend((cap.start, cap.end))
        for item in self._items["skeletons"].values():
            for arm in item.points.values():
                pts.extend(arm)
            if item.body is not None:
                pts.extend(item.body.values())
        for item in self._items["ellipsoids"].values():
            pts.append(item.matrix[:3, 3])
        for item in self._items["frames"].values():
            pts.append(item.pose[:3, 3])
        return np.array(pts, dtype=float).reshape(-1, 3)

    def frame_camera(
        self, direction: Sequence[float] = (0.35, -1.0, 0.45), margin: float = 0.1
    ) -> CameraFraming:
        """Point meshcat's camera at the centre of everything drawn, from ``direction``.

        meshcat's orbit camera always looks at the viewer's origin, so the scene root is
        translated by minus the centre (:attr:`view_center`) and the camera placed at
        ``(position - centre)`` (:func:`~ergotasks.viz.geometry.framing_camera`). Call it
        after adding the items; item poses stay in the world frame.
        """
        lower, upper = scene_bounds(self.content_points(), _positive(margin, "camera margin"))
        position, target = framing_camera(lower, upper, np.asarray(direction, dtype=float))
        self.view_center = target
        shift = np.eye(4)
        shift[:3, 3] = -target
        self._vis.set_transform(shift)
        self._base["/Axes"].set_property("visible", False)  # it marks the view centre now
        self.set_camera_position(position - target)
        return CameraFraming(position, target, lower, upper)

    def set_legend(self, entries: Sequence[tuple[str, object]]) -> None:
        """Legend of the static page: (label, colour) pairs, drawn as a box of swatches."""
        out = []
        for label, color in entries:
            if not isinstance(label, str) or not label:
                raise InputError(f"legend labels must be non-empty strings, got {label!r}")
            rgb, _ = _color(color, None, f"legend {label!r}")
            out.append((label, f"#{rgb:06x}"))
        self.legend = out

    def add_ellipsoid(
        self,
        name: str,
        center: np.ndarray,
        semi_axes: np.ndarray,
        directions: np.ndarray,
        scale: float = 0.05,
        color: object = 0x1F77B4,
        opacity: float | None = 0.35,
        max_radius: float | None = None,
    ) -> EllipsoidHandle:
        """Draw an ellipsoid: the unit sphere mapped by :func:`ellipsoid_matrix`.

        For a force ellipsoid (:func:`wrist_force_ellipsoids`) ``semi_axes`` are in [1/m] and
        ``scale`` [m per 1/m] turns them into drawn radii [m]; ``max_radius`` [m] caps them
        (near-singular arms have semi-axes up to 100 1/m).
        """
        name = _name(name, "ellipsoid")
        sc = _positive(scale, "ellipsoid scale")
        cap = None if max_radius is None else _positive(max_radius, "ellipsoid max_radius")
        rgb, alpha = _color(color, opacity, f"ellipsoid {name!r}")
        handle = EllipsoidHandle(self, name, sc, cap)
        handle._poses((center, semi_axes, directions))  # validate before drawing anything
        self._register(handle)
        self._node(f"{handle.path}/shape").set_object(mg.Sphere(1.0), _material(rgb, alpha))
        handle.set(center, semi_axes, directions)
        return handle

    def add_frame(self, name: str, pose: np.ndarray, length: float = 0.1) -> FrameHandle:
        """Draw a triad of axis ``length`` [m] at ``pose`` (x red, y green, z blue)."""
        name = _name(name, "frame")
        ln = _positive(length, "frame length")
        handle = FrameHandle(self, name, ln)
        poses = handle._poses(pose)
        self._register(handle)
        self._node(handle.path).set_object(mg.triad(ln))
        handle.set_pose(poses[0].matrix)
        return handle

    def set_camera_position(self, position: np.ndarray) -> None:
        """Put meshcat's default camera at ``position`` [m] (world, z up); it looks at the origin.

        meshcat's camera lives in a y-up frame turned by Rx(pi/2), hence (x, z, -y).
        """
        x, y, z = validate_position(position, "camera position")
        self._base["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])

    # ------------------------------------------------------------------ animation

    def animate(
        self,
        times: Sequence[float] | np.ndarray,
        *,
        robots: Mapping[str, Any] | None = None,
        objects: Mapping[str, Any] | None = None,
        skeletons: Mapping[str, Any] | None = None,
        ellipsoids: Mapping[str, Any] | None = None,
        frames: Mapping[str, Any] | None = None,
        bodies: Mapping[str, Any] | None = None,
        fps: float = 30.0,
        play: bool = True,
        repetitions: int = 1,
    ) -> AnimationInfo:
        """Record an animation (meshcat ``Animation`` + ``set_animation``) of added items.

        Args:
            times: Strictly increasing key times [s]; the clip starts at ``times[0]``.
            robots: name -> configurations, (n, nq) [rad].
            objects: name -> poses, (n, 4, 4).
            skeletons: name -> list of n side -> {shoulder, elbow, wrist} mappings [m].
            ellipsoids: name -> list of n (center, semi_axes, directions) or
                :class:`WorldEllipsoid`.
            frames: name -> poses, (n, 4, 4).
            bodies: name -> arm angles, (n, 2, 4) [rad] (left, right).
            fps: Frame rate of the clip's key times [1/s] (playback interpolates between keys:
                linear positions and scales, slerp rotations).
            play: Start playing when loaded.
            repetitions: Number of plays.

        Every sequence must have one entry per time. The static scene is not changed: the
        viewer shows the animation's first frame when it is loaded. Nodes whose transform
        equals their current one in every frame get no track (they are not in the returned
        ``paths``).
        """
        t = np.asarray(times, dtype=float)
        if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
            raise InputError(
                f"animation times must be a 1-D array of finite seconds, got {times!r}"
            )
        if t.size > 1 and np.any(np.diff(t) <= 0.0):
            raise InputError("animation times must be strictly increasing")
        fps = _positive(fps, "animation fps")
        if isinstance(repetitions, bool) or not isinstance(repetitions, int) or repetitions < 1:
            raise InputError(f"animation repetitions must be an int >= 1, got {repetitions!r}")
        tracks: list[tuple[_Item, Sequence[Any]]] = []
        for kind, given in (
            ("robots", robots),
            ("objects", objects),
            ("skeletons", skeletons),
            ("ellipsoids", ellipsoids),
            ("frames", frames),
            ("bodies", bodies),
        ):
            for name, values in (given or {}).items():
                item = self._get(kind, name)
                if isinstance(values, np.ndarray) and values.ndim == 0:
                    raise InputError(f"animation {kind} {name!r}: expected one value per time")
                try:
                    n = len(values)
                except TypeError as exc:
                    raise InputError(
                        f"animation {kind} {name!r} must be a sequence, got {values!r}"
                    ) from exc
                if n != t.size:
                    raise InputError(f"animation {kind} {name!r} has {n} values for {t.size} times")
                tracks.append((item, values))
        if not tracks:
            raise InputError("animation has nothing to animate: give robots, objects, ...")
        # Validate and compute every frame before sending anything.
        keyed = [[item._poses(values[k]) for k in range(t.size)] for item, values in tracks]
        anim = mc_animation.Animation(default_framerate=fps)
        paths: list[str] = []
        for per_item in keyed:
            for j, first in enumerate(per_item[0]):
                # A node that holds its current transform in every frame gets no track (the
                # trunk of a body, a robot's fixed base): the file stays smaller, the clip
                # the same.
                static = self.transform(first.path)
                if static is not None and all(
                    np.allclose(poses[j].matrix, static, rtol=0.0, atol=STILL_TOLERANCE)
                    for poses in per_item
                ):
                    continue
                paths.append(first.path)
                for k, poses in enumerate(per_item):
                    frame = anim.at_frame(self._vis, float((t[k] - t[0]) * fps))
                    _key_frame(frame[first.path], poses[j])
        self._vis.set_animation(anim, play=play, repetitions=repetitions)
        return AnimationInfo(float(t[-1] - t[0]), int(t.size), fps, tuple(paths))

    # ------------------------------------------------------------------ export

    def manifest(self) -> dict[str, Any]:
        """JSON-able summary: the meshcat path of every item and node, by kind and name."""
        base = self.base_path
        items: dict[str, dict[str, Any]] = {k: {} for k in KINDS}
        for kind in KINDS:
            for name, item in self._items[kind].items():
                entry: dict[str, Any] = {"path": f"{base}/{item.path}"}
                if isinstance(item, RobotHandle):
                    entry["nodes"] = [f"{base}/{p}" for p in item.node_paths]
                    entry["nq"] = int(item.model.nq)
                elif isinstance(item, BodyHandle):
                    entry["segments"] = list(item.segments)
                    entry["height_m"] = item.height
                elif isinstance(item, SkeletonHandle):
                    entry["sides"] = list(item.sides)
                    entry["segments"] = list(item.segments)
                items[kind][name] = entry
        return {
            "generator": f"ergotasks {_version('ergotasks')}, meshcat {_version('meshcat')}",
            "root": base,
            "items": items,
            "animated": self._window.tree.animation is not None,
            "view_center": [float(v) for v in self.view_center],
            "legend": [list(e) for e in self.legend],
        }

    def static_html(self, title: str = "ergotasks scene") -> str:
        """Self-contained HTML of the scene: no server and no network needed to view it.

        meshcat's viewer (``main.min.js``) is inlined; each recorded command is embedded as
        base64 msgpack (the bytes meshcat's server would embed) and replayed in order when the
        page loads. A JSON manifest (:meth:`manifest`) sits in ``<script id="ergotasks-scene">``.
        """
        return static_page(self._window.commands(), self.manifest(), title, self.legend)

    def write_html(self, path: str | os.PathLike[str], title: str = "ergotasks scene") -> Path:
        """Write :meth:`static_html` to ``path`` (parent folders created); returns the path."""
        out = Path(path)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(self.static_html(title), encoding="utf-8")
        except OSError as exc:
            raise InputError(f"cannot write the scene HTML to {out}: {exc}") from exc
        return out
