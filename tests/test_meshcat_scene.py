"""Meshcat scene: robot, object, skeletons, force ellipsoids, frames, animation, static HTML.

Everything here is headless: scenes are recorded without a server; the only server the tests
start (the live-viewer tests) is bound to 127.0.0.1 and checked to be terminated.
"""

from __future__ import annotations

import base64
import importlib.metadata as md
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import meshcat
import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from ergotasks.exceptions import InputError, ModelError
from ergotasks.human import JOINT_LIMITS, HumanModel, TorsoFrame
from ergotasks.metrics.manipulability import SINGULAR_FLOOR
from ergotasks.robot import CuriModel
from ergotasks.viz import geometry, items
from ergotasks.viz.meshcat_scene import (
    ELLIPSOID_COLORS,
    INITIAL_COLOR,
    OPTIMISED_COLOR,
    Scene,
    ellipsoid_matrix,
    segment_pose,
    serve,
    skeleton_points,
    wrist_force_ellipsoids,
)

REPO = Path(__file__).resolve().parents[1]
ARTIFACTS = REPO / "test-artifacts"
VIEWER_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
CHROMIUM = Path("/usr/bin/chromium")
ELL_SCALE = 0.04
TIMES = np.array([0.5, 1.0, 2.0])  # non-uniform, not starting at 0
FPS = 30.0


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _children() -> set[int]:
    """Pids of this process's children (Linux /proc)."""
    me = os.getpid()
    out = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == me:
            out.add(int(entry.name))
    return out


def _payloads(html_text: str) -> list[str]:
    """Base64 command payloads embedded by Scene.static_html."""
    return re.findall(r'^"([A-Za-z0-9+/=]+)",$', html_text, re.M)


def _decode(html_text: str) -> list[dict]:
    return [umsgpack.unpackb(base64.b64decode(p)) for p in _payloads(html_text)]


def _matrix(cmd: dict) -> np.ndarray:
    return np.array(cmd["matrix"], dtype=float).reshape(4, 4).T  # meshcat sends column-major


def _transforms(cmds: list[dict]) -> dict[str, np.ndarray]:
    return {c["path"]: _matrix(c) for c in cmds if c["type"] == "set_transform"}


def _quat_matrix(xyzw: list[float]) -> np.ndarray:
    x, y, z, w = xyzw
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


# ----------------------------------------------------------------------------------------
# Fixtures
# ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def curi(tmp_path_factory: pytest.TempPathFactory) -> CuriModel:
    return CuriModel(cache_dir=tmp_path_factory.mktemp("curi"))


@pytest.fixture(scope="module")
def human() -> dict:
    model = HumanModel.from_height(1.75)
    torso = TorsoFrame(np.array([1.05, 0.02, 1.30]), _rz(np.pi - 0.1))  # facing the robot
    q_init = np.array([0.25, 0.9, 0.1, -0.3])
    q_opt = np.array([0.15, 0.6, 0.05, -0.1])
    return {"model": model, "torso": torso, "q_init": q_init, "q_opt": q_opt}


@pytest.fixture(scope="module")
def panda_urdf() -> tuple[Path, Path]:
    dist = md.distribution("example-robot-data")
    rel = "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
    files = [f for f in dist.files if str(f) == rel]
    if not files:
        pytest.fail(f"example-robot-data has no {rel}")
    urdf = Path(files[0].locate())
    return urdf, urdf.parents[4]  # .../share: resolves package://example-robot-data/...


@pytest.fixture(scope="module")
def full_scene(curi: CuriModel, human: dict, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """CURI + box + initial/optimised skeletons + wrist ellipsoids + frames + 3-frame clip."""
    before = _children()
    rng = np.random.default_rng(7)
    hm, torso = human["model"], human["torso"]
    pts_init = skeleton_points(hm, human["q_init"], human["q_init"], torso)
    pts_opt = skeleton_points(hm, human["q_opt"], human["q_opt"], torso)
    ells = wrist_force_ellipsoids(hm, human["q_opt"], human["q_opt"], torso)
    box_pose = np.eye(4)
    box_pose[:3, :3] = _rz(0.2)
    box_pose[:3, 3] = [0.8, 0.0, 1.05]
    scene = Scene()
    robot = scene.add_robot(curi.files.urdf, model=curi.model, name="curi", q=curi.q_home)
    scene.add_object("box", [0.3, 0.5, 0.2], box_pose)
    scene.add_skeleton("initial", pts_init, color=INITIAL_COLOR)
    scene.add_skeleton("optimised", pts_opt, color=OPTIMISED_COLOR)
    for side, e in ells.items():
        scene.add_ellipsoid(
            side, e.center, e.semi_axes, e.directions, ELL_SCALE, ELLIPSOID_COLORS[side]
        )
    fk = curi.fk(curi.q_home)
    scene.add_frame("target_left", fk.left.homogeneous, 0.12)
    scene.add_frame("target_right", fk.right.homogeneous, 0.12)
    scene.set_camera_position([2.5, -2.0, 1.8])
    qs = np.stack([curi.q_home, curi.q_home + 0.1, curi.random_q(rng, margin=0.2)])
    boxes = []
    for k in range(3):
        p = box_pose.copy()
        p[:3, 3] += [0.0, 0.05 * k, 0.02 * k]
        boxes.append(p)
    lerp = [human["q_init"] + a * (human["q_opt"] - human["q_init"]) for a in (0.0, 0.5, 1.0)]
    skel = [skeleton_points(hm, q, q, torso) for q in lerp]
    ell_seq = [wrist_force_ellipsoids(hm, q, q, torso) for q in lerp]
    info = scene.animate(
        TIMES,
        robots={"curi": qs},
        objects={"box": boxes},
        skeletons={"initial": skel},
        ellipsoids={s: [e[s] for e in ell_seq] for s in ("left", "right")},
        fps=FPS,
    )
    path = scene.write_html(tmp_path_factory.mktemp("html") / "scene.html")
    text = path.read_text(encoding="utf-8")
    return {
        "scene": scene,
        "robot": robot,
        "path": path,
        "html": text,
        "cmds": _decode(text),
        "ells": ells,
        "qs": qs,
        "boxes": boxes,
        "skel": skel,
        "ell_seq": ell_seq,
        "info": info,
        "new_children": _children() - before,
    }


# ----------------------------------------------------------------------------------------
# Static HTML
# ----------------------------------------------------------------------------------------


def test_recording_and_export_start_no_process(full_scene: dict) -> None:
    assert full_scene["new_children"] == set()
    assert full_scene["scene"].visualizer is None


def test_static_html_is_self_contained(full_scene: dict) -> None:
    text = full_scene["html"]
    assert re.search(r"<script\b[^>]*\bsrc\s*=", text, re.I) is None
    outside = re.sub(r"<script\b[^>]*>.*?</script>", "", text, flags=re.S | re.I)
    for bad in ("src=", "href=", "<link", "<iframe", "<img", "http:", "https:", "//cdn"):
        assert bad not in outside.lower(), bad
    # The only URLs anywhere (inlined viewer included): the XHTML namespace string and the
    # default websocket address of Viewer.connect(), which the static page never calls.
    urls = set(re.findall(r"(?:https?|wss?)://[^\s\"'<>`)]+", text))
    assert urls <= {"http://www.w3.org/1999/xhtml", "ws://${location.host}"}, urls
    replay = text.split("const commands = [")[1]
    assert "connect(" not in replay and "fetch(" not in replay
    # The viewer is inlined verbatim, and the payloads decode to meshcat commands.
    assert VIEWER_JS.read_text() in text
    assert {c["type"] for c in full_scene["cmds"]} == {
        "set_object",
        "set_transform",
        "set_property",
        "set_animation",
    }


def test_static_html_contains_every_item(full_scene: dict, curi: CuriModel) -> None:
    scene, cmds = full_scene["scene"], full_scene["cmds"]
    base = scene.base_path
    assert base == "/meshcat/ergotasks"
    objects = {c["path"]: c for c in cmds if c["type"] == "set_object"}
    gmodel = full_scene["robot"].geometry
    names = [g.name for g in gmodel.geometryObjects]
    assert len(names) == 24
    expected = [f"{base}/robots/curi/{n}/shape" for n in names]
    expected += [f"{base}/objects/box"]
    for skel in ("initial", "optimised"):
        expected += [
            f"{base}/skeletons/{skel}/{s}_{j}"
            for s in ("left", "right")
            for j in ("shoulder", "elbow", "wrist")
        ]
        segs = ["left_upper_arm", "left_forearm", "right_upper_arm", "right_forearm"]
        expected += [f"{base}/skeletons/{skel}/{g}/shape" for g in segs + ["shoulders", "trunk"]]
    expected += [f"{base}/ellipsoids/{s}/shape" for s in ("left", "right")]
    expected += [f"{base}/frames/target_left", f"{base}/frames/target_right"]
    assert sorted(objects) == sorted(expected)
    # Panda meshes keep their Collada materials and embed the whole file.
    dae = objects[f"{base}/robots/curi/left_panda_link4_0/shape"]["object"]["object"]
    assert dae["type"] == "_meshfile_object" and dae["format"] == "dae"
    src = gmodel.geometryObjects[gmodel.getGeometryId("left_panda_link4_0")].meshPath
    assert dae["data"] == Path(src).read_text(encoding="utf-8")
    torso = objects[f"{base}/robots/curi/torso_base_0/shape"]["object"]["geometries"][0]
    assert torso["type"] == "CylinderGeometry" and torso["height"] == pytest.approx(1.0)
    # The manifest lists the same items.
    manifest = re.search(
        r'<script type="application/json" id="ergotasks-scene">(.*?)</script>',
        full_scene["html"],
        re.S,
    )
    assert manifest is not None
    data = json.loads(manifest.group(1))
    assert data["root"] == base and data["animated"] is True
    assert sorted(data["items"]["robots"]["curi"]["nodes"]) == sorted(
        f"{base}/robots/curi/{n}" for n in names
    )
    assert set(data["items"]["skeletons"]) == {"initial", "optimised"}
    assert set(data["items"]["ellipsoids"]) == {"left", "right"}
    # Camera: world (x, y, z) -> meshcat's y-up camera frame (x, z, -y).
    cam = [c for c in cmds if c["type"] == "set_property"]
    assert cam == [
        {
            "type": "set_property",
            "path": "/Cameras/default/rotated/<object>",
            "property": "position",
            "value": [2.5, 1.8, 2.0],
        }
    ]


def test_static_html_size_is_plausible(full_scene: dict) -> None:
    robot = full_scene["robot"]
    mesh_bytes = sum(
        Path(g.meshPath).stat().st_size
        for g in robot.geometry.geometryObjects
        if g.meshPath.endswith(".dae")
    )
    size = full_scene["path"].stat().st_size
    js = VIEWER_JS.stat().st_size
    # Every mesh embedded once, base64 (4/3), plus the viewer; small overhead beyond that.
    low = 4 / 3 * mesh_bytes + js
    assert low < size < 1.05 * low + 2e6, (size, low)


def test_scene_html_matches_recorded_commands(full_scene: dict) -> None:
    scene = full_scene["scene"]
    assert full_scene["cmds"] == scene.commands()
    # The animation is replayed last, after every object exists.
    assert full_scene["cmds"][-1]["type"] == "set_animation"


# ----------------------------------------------------------------------------------------
# Ellipsoids
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("side", ["left", "right"])
def test_ellipsoid_transform_sent(full_scene: dict, side: str) -> None:
    ell = full_scene["ells"][side]
    base = full_scene["scene"].base_path
    tf = _transforms(full_scene["cmds"])
    full = tf[f"{base}/ellipsoids/{side}"] @ tf[f"{base}/ellipsoids/{side}/shape"]
    np.testing.assert_allclose(
        full, ellipsoid_matrix(ell.center, ell.semi_axes, ell.directions, ELL_SCALE), atol=1e-12
    )
    np.testing.assert_allclose(full[:3, 3], ell.center, atol=1e-12)
    cols = full[:3, :3]
    np.testing.assert_allclose(np.linalg.norm(cols, axis=0), ELL_SCALE * ell.semi_axes, rtol=1e-12)
    dots = np.abs(np.sum(cols / np.linalg.norm(cols, axis=0) * ell.directions, axis=0))
    np.testing.assert_allclose(dots, 1.0, atol=1e-12)
    handle = full_scene["scene"].item("ellipsoids", side)
    np.testing.assert_allclose(handle.matrix, full, atol=1e-12)
    np.testing.assert_allclose(
        full_scene["scene"].world_transform(f"ellipsoids/{side}/shape"), full
    )


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("flip", [False, True])
def test_ellipsoid_matrix_maps_unit_sphere_onto_ellipsoid(seed: int, flip: bool) -> None:
    rng = np.random.default_rng(seed)
    d = _random_rotation(rng)
    if flip:  # eigh may return a left-handed basis
        d[:, 1] *= -1.0
    a = rng.uniform(0.5, 20.0, 3)
    c = rng.normal(size=3)
    m = ellipsoid_matrix(c, a, d, scale=0.03)
    assert np.linalg.det(m[:3, :3]) > 0.0  # no reflection reaches three.js
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    x = (m[:3, :3] @ u.T).T  # points on the drawn ellipsoid, relative to c
    quad = np.einsum("ni,ij,nj->n", x, d @ np.diag((0.03 * a) ** -2) @ d.T, x)
    np.testing.assert_allclose(quad, 1.0, rtol=1e-10)
    np.testing.assert_allclose(m[:3, 3], c)
    capped = ellipsoid_matrix(c, a, d, scale=0.03, max_radius=0.1)
    np.testing.assert_allclose(np.linalg.norm(capped[:3, :3], axis=0), np.minimum(0.03 * a, 0.1))


@pytest.mark.parametrize("seed", range(10))
def test_wrist_force_ellipsoids_are_the_force_ellipsoid(seed: int, human: dict) -> None:
    rng = np.random.default_rng(100 + seed)
    hm = human["model"]
    torso = TorsoFrame(rng.normal(size=3), _random_rotation(rng))
    q = {s: rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]) for s in ("left", "right")}
    ells = wrist_force_ellipsoids(hm, q["left"], q["right"], torso)
    checked = 0
    pts = skeleton_points(hm, q["left"], q["right"], torso)
    for side, e in ells.items():
        np.testing.assert_allclose(e.center, pts[side].wrist)
        j = hm.arm(side).wrist_jacobian(q[side])
        jjt = j @ j.T
        assert e.near_singular == (np.linalg.eigvalsh(jjt)[0] < SINGULAR_FLOOR)
        if e.near_singular:  # clamped semi-axis: the quadric check does not apply
            continue
        checked += 1
        for i in range(3):
            f_torso = torso.vector_to_torso(e.semi_axes[i] * e.directions[:, i])
            assert f_torso @ jjt @ f_torso == pytest.approx(1.0, rel=1e-9)
        np.testing.assert_allclose(e.directions.T @ e.directions, np.eye(3), atol=1e-12)
    assert checked > 0


# ----------------------------------------------------------------------------------------
# Skeleton
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "direction",
    [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.3, -0.2, 0.9], [1.0, 0.0, 0.0], [0.0, 0.0, -2.0]],
)
def test_segment_pose_maps_caps_onto_ends(direction: list[float]) -> None:
    start = np.array([0.3, -0.1, 1.2])
    end = start + np.asarray(direction) * 0.37
    sp = segment_pose(start, end)
    assert sp.length == pytest.approx(np.linalg.norm(end - start))
    m = sp.pose @ np.diag([1.0, sp.length, 1.0, 1.0])
    np.testing.assert_allclose(m @ [0.0, -0.5, 0.0, 1.0], [*start, 1.0], atol=1e-12)
    np.testing.assert_allclose(m @ [0.0, 0.5, 0.0, 1.0], [*end, 1.0], atol=1e-12)
    rot = sp.pose[:3, :3]
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)


def test_segment_pose_of_a_point_is_finite() -> None:
    sp = segment_pose([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert sp.length == geometry.MIN_LENGTH
    np.testing.assert_allclose(sp.pose[:3, :3], np.eye(3))


def test_skeleton_points_follow_the_human_model(human: dict) -> None:
    hm, torso = human["model"], human["torso"]
    pts = skeleton_points(hm, human["q_init"], human["q_opt"], torso)
    for side, q in (("left", human["q_init"]), ("right", human["q_opt"])):
        fk = hm.arm(side).fk(q)
        np.testing.assert_allclose(pts[side].elbow, torso.to_world(fk.elbow))
        np.testing.assert_allclose(pts[side].wrist, torso.to_world(fk.wrist))
        np.testing.assert_allclose(pts[side].shoulder, torso.to_world(hm.arm(side).shoulder))
        arm = hm.arm(side)
        assert np.linalg.norm(pts[side].elbow - pts[side].shoulder) == pytest.approx(arm.upper_arm)
        assert np.linalg.norm(pts[side].wrist - pts[side].elbow) == pytest.approx(arm.forearm)


@pytest.mark.parametrize("skel", ["initial", "optimised"])
def test_skeleton_nodes_sit_on_the_joints(full_scene: dict, human: dict, skel: str) -> None:
    scene = full_scene["scene"]
    q = human["q_init"] if skel == "initial" else human["q_opt"]
    pts = skeleton_points(human["model"], q, q, human["torso"])
    wt = scene.world_transform
    for side in ("left", "right"):
        p = pts[side]
        for joint in ("shoulder", "elbow", "wrist"):
            np.testing.assert_allclose(
                wt(f"skeletons/{skel}/{side}_{joint}")[:3, 3], getattr(p, joint)
            )
        for seg, a, b in (("upper_arm", p.shoulder, p.elbow), ("forearm", p.elbow, p.wrist)):
            m = wt(f"skeletons/{skel}/{side}_{seg}/shape")
            np.testing.assert_allclose(m @ [0, -0.5, 0, 1], [*a, 1], atol=1e-12)
            np.testing.assert_allclose(m @ [0, 0.5, 0, 1], [*b, 1], atol=1e-12)
    m = wt(f"skeletons/{skel}/shoulders/shape")
    np.testing.assert_allclose(m @ [0, 0.5, 0, 1], [*pts["left"].shoulder, 1], atol=1e-12)
    mid = 0.5 * (pts["left"].shoulder + pts["right"].shoulder)
    m = wt(f"skeletons/{skel}/trunk/shape")
    np.testing.assert_allclose(m @ [0, 0.5, 0, 1], [*(mid - [0, 0, 0.5]), 1], atol=1e-12)


def test_skeleton_of_one_arm_has_no_torso_line(human: dict) -> None:
    pts = skeleton_points(human["model"], human["q_init"], human["q_init"])
    scene = Scene()
    h = scene.add_skeleton("right_only", {"right": pts["right"]._asdict()})
    assert h.segments == ("right_upper_arm", "right_forearm")
    with pytest.raises(InputError, match="sides"):
        h.set_points(pts)


# ----------------------------------------------------------------------------------------
# Robot
# ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def curi_scene(curi: CuriModel) -> Scene:
    scene = Scene()
    scene.add_robot(curi.files.urdf, model=curi.model, name="curi")
    return scene


@pytest.mark.parametrize("seed", range(4))
def test_robot_nodes_follow_pinocchio(curi: CuriModel, curi_scene: Scene, seed: int) -> None:
    scene = curi_scene
    robot = scene.item("robots", "curi")
    q = curi.random_q(np.random.default_rng(seed))
    robot.set_q(q)
    np.testing.assert_array_equal(robot.q, q)
    for side in ("left", "right"):
        for link in ("panda_link1", "panda_link4", "panda_link7", "panda_hand"):
            got = scene.world_transform(f"robots/curi/{side}_{link}_0")
            want = curi.frame_pose(q, f"{side}_{link}").homogeneous
            np.testing.assert_allclose(got, want, atol=1e-12)
    # URDF cylinders run along z, meshcat's along y: the fixed child turns y onto z.
    shape = scene.transform("robots/curi/torso_base_0/shape")
    np.testing.assert_allclose(shape[:3, 1], [0.0, 0.0, 1.0])
    assert scene.transform("robots/curi/left_panda_link1_0/shape") is None  # unit mesh scale


def test_panda_with_package_dirs_and_colour(panda_urdf: tuple[Path, Path]) -> None:
    urdf, share = panda_urdf
    scene = Scene()
    robot = scene.add_robot(urdf, package_dirs=share, name="panda", color=0xFF8000, opacity=0.5)
    model = pin.buildModelFromUrdf(str(urdf))
    gmodel = pin.buildGeomFromUrdf(
        model, str(urdf), pin.GeometryType.VISUAL, package_dirs=[str(share)]
    )
    assert len(robot.node_paths) == gmodel.ngeoms > 0
    objs = [c for c in scene.commands() if c["type"] == "set_object"]
    assert len(objs) == gmodel.ngeoms
    for c in objs:  # colour override: meshcat's DaeMeshGeometry route with one material
        assert c["object"]["geometries"][0]["type"] == "_meshfile"
        assert c["object"]["geometries"][0]["format"] == "dae"
        assert c["object"]["materials"][0]["color"] == 0xFF8000
        assert c["object"]["materials"][0]["opacity"] == 0.5
    light = Scene()
    light.add_robot(urdf, package_dirs=[share], geometry="collision")
    stl = [c for c in light.commands() if c["type"] == "set_object"]
    kinds = {(g["type"], g.get("format")) for c in stl for g in c["object"]["geometries"]}
    assert kinds == {("_meshfile", "stl"), ("BoxGeometry", None)}  # finger boxes, link meshes


def test_robot_errors(tmp_path: Path, curi: CuriModel) -> None:
    scene = Scene()
    with pytest.raises(InputError, match="does not exist"):
        scene.add_robot(tmp_path / "missing.urdf")
    with pytest.raises(InputError, match="geometry"):
        scene.add_robot(curi.files.urdf, geometry="both")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><oops")
    with pytest.raises(ModelError):
        scene.add_robot(bad)
    robot = scene.add_robot(curi.files.urdf, model=curi.model, geometry="collision")
    with pytest.raises(InputError, match="14 finite"):
        robot.set_q(np.zeros(7))
    with pytest.raises(InputError, match="already"):
        scene.add_robot(curi.files.urdf, model=curi.model, geometry="collision")


# ----------------------------------------------------------------------------------------
# Animation
# ----------------------------------------------------------------------------------------


def _clips(full_scene: dict) -> dict[str, dict[str, dict]]:
    anim = full_scene["cmds"][-1]
    assert anim["type"] == "set_animation" and anim["options"]["play"] is True
    return {a["path"]: {t["name"]: t for t in a["clip"]["tracks"]} for a in anim["animations"]}


def test_animation_times_and_robot_keys(full_scene: dict, curi: CuriModel) -> None:
    clips = _clips(full_scene)
    base = full_scene["scene"].base_path
    info = full_scene["info"]
    assert info.duration == pytest.approx(TIMES[-1] - TIMES[0]) and info.n_frames == 3
    assert len(clips) == len(info.paths)
    tracks = clips[f"{base}/robots/curi/right_panda_link6_0"]
    assert set(tracks) == {".position", ".quaternion"}
    times = [k["time"] / FPS for k in tracks[".position"]["keys"]]
    np.testing.assert_allclose(times, TIMES - TIMES[0])
    for k, q in enumerate(full_scene["qs"]):
        want = curi.frame_pose(q, "right_panda_link6")
        np.testing.assert_allclose(
            tracks[".position"]["keys"][k]["value"], want.translation, atol=1e-12
        )
        rot = _quat_matrix(tracks[".quaternion"]["keys"][k]["value"])
        np.testing.assert_allclose(rot, want.rotation, atol=1e-9)


def test_animation_object_skeleton_and_ellipsoid_keys(full_scene: dict) -> None:
    clips = _clips(full_scene)
    base = full_scene["scene"].base_path
    box = clips[f"{base}/objects/box"]
    for k, pose in enumerate(full_scene["boxes"]):
        np.testing.assert_allclose(box[".position"]["keys"][k]["value"], pose[:3, 3])
        np.testing.assert_allclose(
            _quat_matrix(box[".quaternion"]["keys"][k]["value"]), pose[:3, :3], atol=1e-9
        )
    # A forearm keeps its length: its scale gets no track and stays the static one.
    assert f"{base}/skeletons/initial/left_forearm/shape" not in clips
    assert f"{base}/skeletons/initial/left_shoulder" not in clips  # the shoulder stays put
    still = full_scene["scene"].transform("skeletons/initial/left_forearm/shape")
    seg = clips[f"{base}/skeletons/initial/left_forearm"]
    for k, pts in enumerate(full_scene["skel"]):
        length = np.linalg.norm(pts["left"].wrist - pts["left"].elbow)
        np.testing.assert_allclose(np.diag(still)[:3], [1.0, length, 1.0], atol=1e-12)
        middle = 0.5 * (pts["left"].wrist + pts["left"].elbow)
        np.testing.assert_allclose(seg[".position"]["keys"][k]["value"], middle, atol=1e-12)
        wrist = clips[f"{base}/skeletons/initial/left_wrist"][".position"]["keys"][k]["value"]
        np.testing.assert_allclose(wrist, pts["left"].wrist)
    shape = clips[f"{base}/ellipsoids/right/shape"]
    node = clips[f"{base}/ellipsoids/right"]
    for k, ells in enumerate(full_scene["ell_seq"]):
        e = ells["right"]
        np.testing.assert_allclose(shape[".scale"]["keys"][k]["value"], ELL_SCALE * e.semi_axes)
        rot = _quat_matrix(node[".quaternion"]["keys"][k]["value"])
        full = rot * (ELL_SCALE * e.semi_axes)
        np.testing.assert_allclose(
            full,
            ellipsoid_matrix(e.center, e.semi_axes, e.directions, ELL_SCALE)[:3, :3],
            atol=1e-9,
        )
    assert f"{base}/skeletons/optimised/left_wrist" not in clips  # not animated


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"times": [0.0, 1.0], "objects": {"box": [np.eye(4)]}}, "1 values for 2 times"),
        ({"times": [0.0, 0.0], "objects": {"box": [np.eye(4)] * 2}}, "increasing"),
        ({"times": [0.0], "objects": {"crate": [np.eye(4)]}}, "no object 'crate'"),
        ({"times": [0.0]}, "nothing to animate"),
        ({"times": [0.0], "objects": {"box": [np.zeros((4, 4))]}}, "pose"),
        ({"times": [0.0], "objects": {"box": [np.eye(4)]}, "repetitions": 0}, "repetitions"),
        ({"times": [np.nan], "objects": {"box": [np.eye(4)]}}, "finite"),
    ],
)
def test_animation_errors(kwargs: dict, match: str) -> None:
    scene = Scene()
    scene.add_object("box", [0.1, 0.1, 0.1], np.eye(4))
    n_before = len(scene.commands())
    times = kwargs.pop("times")
    with pytest.raises(InputError, match=match):
        scene.animate(times, **kwargs)
    assert len(scene.commands()) == n_before  # nothing sent


# ----------------------------------------------------------------------------------------
# Validation, removal, textures
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda s: s.add_object("a/b", [1, 1, 1], np.eye(4)), "name"),
        (lambda s: s.add_object("", [1, 1, 1], np.eye(4)), "name"),
        (lambda s: s.add_object("o", [1, 0, 1], np.eye(4)), "size"),
        (lambda s: s.add_object("o", [1, 1, 1], np.diag([1, 1, -1, 1])), "reflection"),
        (lambda s: s.add_object("o", [1, 1, 1], np.eye(4), color=0x1000000), "colour"),
        (lambda s: s.add_object("o", [1, 1, 1], np.eye(4), color=(1.2, 0, 0)), "colour"),
        (lambda s: s.add_ellipsoid("e", np.zeros(3), [1, 0, 1], np.eye(3)), "semi-axes"),
        (lambda s: s.add_ellipsoid("e", np.zeros(3), [1, 1, 1], 2 * np.eye(3)), "orthonormal"),
        (lambda s: s.add_ellipsoid("e", np.zeros(3), [1, 1, 1], np.eye(3), scale=0), "scale"),
        (lambda s: s.add_frame("f", np.eye(4), length=-1), "length"),
        (lambda s: s.add_skeleton("k", {"middle": {}}), "sides"),
        (lambda s: s.add_skeleton("k", {"left": {"shoulder": [0, 0, 0]}}), "missing"),
        (lambda s: s.add_skeleton("k", {"left": {"shoulder": 0, "elbow": 0, "wrist": 0}}), "shape"),
        (lambda s: s.item("robots", "none"), "no robot"),
        (lambda s: s.items("cameras"), "kind"),
        (lambda s: s.set_camera_position([0, 0]), "camera"),
    ],
)
def test_invalid_input_raises_input_error(call, match: str) -> None:
    scene = Scene()
    with pytest.raises(InputError, match=match):
        call(scene)
    assert scene.commands() == []  # nothing half-drawn


def test_duplicate_and_remove() -> None:
    scene = Scene()
    scene.add_frame("target", np.eye(4))
    with pytest.raises(InputError, match="already"):
        scene.add_frame("target", np.eye(4))
    scene.remove("frames", "target")
    assert not any("frames/target" in c["path"] for c in scene.commands())
    assert scene.items("frames") == {}
    pose = np.eye(4)
    pose[:3, 3] = [1, 2, 3]
    handle = scene.add_frame("target", pose, length=0.2)
    np.testing.assert_allclose(scene.transform("frames/target"), pose)
    np.testing.assert_allclose(handle.pose, pose)


def test_dae_textures_are_embedded(tmp_path: Path) -> None:
    png = bytes.fromhex("89504e470d0a1a0a")  # only the bytes matter here
    (tmp_path / "tex.png").write_bytes(png)
    text = (
        '<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">'
        '<library_images><image id="i"><init_from>tex.png</init_from></image></library_images>'
        "</COLLADA>"
    )
    res = items._dae_resources(tmp_path / "m.dae", text)
    assert res == {"tex.png": "data:image/png;base64," + base64.b64encode(png).decode()}
    with pytest.raises(ModelError, match="texture"):
        items._dae_resources(tmp_path / "m.dae", text.replace("tex.png", "gone.png"))
    assert items._dae_resources(tmp_path / "m.dae", "<COLLADA><library_images/></COLLADA>") == {}


# ----------------------------------------------------------------------------------------
# Live viewer (a real meshcat server, bound to 127.0.0.1, always terminated)
# ----------------------------------------------------------------------------------------


def _listening(port: int) -> list[str]:
    """Local addresses (hex ip:port) in LISTEN state for ``port`` (/proc/net/tcp, tcp6)."""
    out = []
    for name in ("tcp", "tcp6"):
        path = Path("/proc/net") / name
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            if state == "0A" and local.endswith(f":{port:04X}"):
                out.append(local)
    return out


def _small_scene(urdf: Path, share: Path, human: dict) -> Scene:
    scene = Scene()
    robot = scene.add_robot(urdf, package_dirs=share, name="panda", geometry="collision")
    scene.add_object("box", [0.2, 0.3, 0.1], np.eye(4))
    pts = skeleton_points(human["model"], human["q_init"], human["q_init"], human["torso"])
    scene.add_skeleton("initial", pts)
    e = wrist_force_ellipsoids(human["model"], human["q_init"], human["q_init"])["left"]
    scene.add_ellipsoid("left", e.center, e.semi_axes, e.directions)
    scene.add_frame("target", np.eye(4))
    scene.animate([0.0, 1.0], robots={"panda": [robot.q, robot.q + 0.2]})
    return scene


def test_live_viewer_is_local_equals_static_html_and_is_terminated(
    panda_urdf: tuple[Path, Path], human: dict, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf, share = panda_urdf
    before = _children()
    with _small_scene(urdf, share, human) as scene:
        url = serve(scene)
        assert url in capsys.readouterr().out
        vis = scene.visualizer
        assert vis is not None and vis.url() == url
        proc = vis.window.server_proc
        assert _children() - before == {proc.pid}
        assert url.startswith("http://127.0.0.1:")
        port = int(url.split(":")[2].split("/")[0])
        assert _listening(port) == [f"0100007F:{port:04X}"]  # 127.0.0.1 only, not 0.0.0.0
        # Commands after attaching are forwarded too: the server's own static HTML (meshcat's
        # get_scene) embeds exactly the payloads of ours.
        scene.item("robots", "panda").set_q(np.full(scene.item("robots", "panda").model.nq, 0.3))
        server = sorted(re.findall(r'base64,([A-Za-z0-9+/=]+)"', vis.static_html()))
        assert server == sorted(_payloads(scene.static_html()))
        assert serve(scene) == url  # reused, not a second server
        assert _children() - before == {proc.pid}
    assert proc.poll() is not None
    assert scene.visualizer is None and vis.window.zmq_socket.closed
    with pytest.raises(ProcessLookupError):
        os.kill(proc.pid, 0)
    assert _children() == before


def test_passed_visualizer_is_not_owned(panda_urdf: tuple[Path, Path], human: dict) -> None:
    urdf, share = panda_urdf
    owner = Scene(root="owner")
    try:
        vis = owner.open_viewer()
        proc = vis.window.server_proc
        guest = Scene(vis=vis, root="guest")
        guest.add_frame("f", np.eye(4))
        guest.close()
        assert proc.poll() is None  # the guest does not own the server
        guest_payloads = set(_payloads(guest.static_html()))
        server_payloads = set(re.findall(r'base64,([A-Za-z0-9+/=]+)"', vis.static_html()))
        assert guest_payloads <= server_payloads
    finally:
        owner.close()
    assert proc.poll() is not None


NODE = Path(shutil.which("node") or "/usr/bin/node")
NODE_STUB = """
const decoded = [];
globalThis.MeshCat = { Viewer: class {
  handle_command_bytearray(b) { decoded.push(Buffer.from(b).toString("base64")); } } };
let attr = null;
globalThis.document = {
  getElementById: () => ({}), body: { setAttribute: (k, v) => { attr = v; } } };
globalThis.window = globalThis;
"""


def test_replay_script_decodes_every_payload_in_order(human: dict, tmp_path: Path) -> None:
    """Runs the page's replay script in node with a stub viewer (no DOM, no WebGL)."""
    if not NODE.is_file():
        pytest.skip(f"{NODE} is not installed: the replay script was not run")
    scene = Scene()
    scene.add_object("box", [0.2, 0.3, 0.1], np.eye(4))
    pts = skeleton_points(human["model"], human["q_init"], human["q_init"], human["torso"])
    scene.add_skeleton("initial", pts)
    scene.add_frame("target", np.eye(4))
    scene.animate([0.0, 1.0], objects={"box": [np.eye(4), np.eye(4)]})
    text = scene.static_html()
    replay = text.rsplit("<script>", 1)[1].split("</script>")[0]
    js = tmp_path / "replay.js"
    js.write_text(NODE_STUB + replay + "\nconsole.log(JSON.stringify({attr, decoded}));\n")
    run = subprocess.run([str(NODE), str(js)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    payloads = _payloads(text)
    assert out["decoded"] == payloads
    assert out["attr"] == f"{len(payloads)}/{len(payloads)}"


# ----------------------------------------------------------------------------------------
# Headless browser (optional)
# ----------------------------------------------------------------------------------------


def test_static_html_renders_in_headless_chromium(full_scene: dict, tmp_path: Path) -> None:
    from tests.browser import ARTIFACTS, changed_fraction, screenshot

    img = screenshot(full_scene["path"], ARTIFACTS / "meshcat_scene.png", tmp_path / "a")
    assert img.shape == (768, 1024, 3)
    empty = tmp_path / "empty.html"
    Scene().write_html(empty)
    blank = screenshot(empty, tmp_path / "empty.png", tmp_path / "b")
    # The robot, object, skeletons and ellipsoids cover a visible part of the picture that
    # the empty scene (same viewer, same background and grid) does not.
    assert changed_fraction(img, blank) > 0.01


# ----------------------------------------------------------------------------------------
# The human as a body, the robot's torso, framing and legend
# ----------------------------------------------------------------------------------------


ARM_PARTS = ("upper_arm", "forearm", "hand")


def _arms_at(human: dict, q: np.ndarray) -> dict:
    return skeleton_points(human["model"], q, q, human["torso"])


@pytest.mark.parametrize("floor_z", [0.0, None])
def test_body_capsules_join_the_arm_joints_and_stand_on_the_floor(
    human: dict, floor_z: float | None
) -> None:
    h = 1.75
    arms = _arms_at(human, human["q_init"])
    caps = geometry.body_capsules(arms, human["torso"], h, floor_z)
    assert tuple(caps) == geometry.body_segment_names(legs=floor_z is not None)
    for side in ("left", "right"):
        a = arms[side]
        np.testing.assert_array_equal(caps[f"{side}_upper_arm"].start, a.shoulder)
        np.testing.assert_array_equal(caps[f"{side}_upper_arm"].end, a.elbow)
        np.testing.assert_array_equal(caps[f"{side}_forearm"].end, a.wrist)
    up = human["torso"].rotation[:, 2]
    chin = human["torso"].origin + (0.870 - 0.818) * h * up
    np.testing.assert_allclose(caps["neck"].end, chin, atol=1e-12)
    if floor_z is not None:
        for side in ("left", "right"):
            ankle = caps[f"{side}_shank"].end
            assert ankle[2] == pytest.approx(floor_z + 0.039 * h, abs=1e-12)
            # The feet lie flat (z constant) and the knee sits between hip and ankle.
            assert caps[f"{side}_foot"].end[2] == pytest.approx(ankle[2], abs=1e-12)
            hip, knee = caps[f"{side}_thigh"].start, caps[f"{side}_thigh"].end
            assert ankle[2] < knee[2] < hip[2]
        gap = caps["left_thigh"].start - caps["right_thigh"].start
        assert np.linalg.norm(gap) == pytest.approx(0.191 * h, abs=1e-12)


def test_body_capsules_need_both_arms_and_no_legs_under_the_floor(human: dict) -> None:
    arms = _arms_at(human, human["q_init"])
    with pytest.raises(InputError, match="both arms"):
        geometry.body_capsules({"left": arms["left"]}, human["torso"], 1.75)
    with pytest.raises(InputError, match="body height"):
        geometry.body_capsules(arms, human["torso"], -1.0)
    high_floor = float(human["torso"].origin[2])  # the floor at shoulder height: no legs
    assert "left_thigh" not in geometry.body_capsules(arms, human["torso"], 1.75, high_floor)


def test_body_moves_its_arms_only(human: dict) -> None:
    scene = Scene()
    q0 = np.stack([human["q_init"], human["q_init"]])
    body = scene.add_body("human", human["model"], human["torso"], 1.75, q0)
    assert scene.manifest()["items"]["bodies"]["human"]["segments"] == list(body.segments)
    before = {seg: scene.world_transform(f"bodies/human/{seg}") for seg in body.segments}
    body.set_q(human["q_opt"], human["q_opt"])
    caps = body.capsules(body.q)
    for seg in body.segments:
        moved = not np.allclose(scene.world_transform(f"bodies/human/{seg}"), before[seg])
        assert moved == (seg.endswith(("upper_arm", "forearm", "hand"))), seg
        # The end spheres sit on the capsule's ends.
        for end, want in (("start", caps[seg].start), ("end", caps[seg].end)):
            got = scene.world_transform(f"bodies/human/{seg}/{end}")[:3, 3]
            np.testing.assert_allclose(got, want, atol=1e-9)
    with pytest.raises(InputError, match=r"\(2, 4\) finite angles"):
        body.set_q(np.zeros(3), np.zeros(4))


def test_body_animation_keys_the_moving_nodes_only(human: dict) -> None:
    scene = Scene()
    q0 = np.stack([human["q_init"], human["q_init"]])
    q1 = np.stack([human["q_opt"], human["q_opt"]])
    scene.add_body("human", human["model"], human["torso"], 1.75, q0)
    info = scene.animate([0.0, 1.0], bodies={"human": np.stack([q0, q1])})
    assert "bodies/human/left_forearm" in info.paths
    # The trunk, head and legs hold their pose: no track for them.
    assert not [p for p in info.paths if not p.split("/")[2].endswith(ARM_PARTS)]
    body = scene.item("bodies", "human")
    moving = [f"bodies/human/{s}" for s in body.segments if s.endswith(ARM_PARTS)]
    # Rigid segments: only their poses move, not their length or end spheres.
    assert sorted(info.paths) == sorted(moving)
    with pytest.raises(InputError, match="has 1 values for 2 times"):
        scene.animate([0.0, 1.0], bodies={"human": q0[None]})


def test_compact_robot_draws_the_torso_primitives(curi: CuriModel) -> None:
    scene = Scene()
    robot = scene.add_robot(
        curi.files.urdf, model=curi.model, geometry="compact", primitive_color=0x4C5B6B
    )
    names = [g.name for g in robot.geometry.geometryObjects]
    assert {"visual_torso_base_0", "visual_torso_end_0"} <= set(names)
    assert sum(n.startswith("visual_") for n in names) == 2  # only the primitives are added
    cmds = {c["path"]: c for c in scene.commands() if c["type"] == "set_object"}
    torso = cmds[f"{scene.base_path}/robots/robot/visual_torso_base_0/shape"]
    assert torso["object"]["geometries"][0]["type"] == "CylinderGeometry"
    assert torso["object"]["materials"][0]["color"] == 0x4C5B6B
    # The torso cylinder's centre is half the torso length above torso_base.
    centre = robot.placements(robot.q)["robots/robot/visual_torso_base_0"][:3, 3]
    np.testing.assert_allclose(centre, [0.0, 0.0, 0.5 * curi.params.torso_length], atol=1e-12)


def test_framing_camera_fits_the_bounding_sphere() -> None:
    lower, upper = np.array([-1.0, -0.5, 0.0]), np.array([1.0, 0.5, 2.0])
    pos, target = geometry.framing_camera(lower, upper, np.array([0.0, -2.0, 0.0]), fov_deg=60.0)
    np.testing.assert_allclose(target, [0.0, 0.0, 1.0])
    rho = 0.5 * np.linalg.norm(upper - lower)
    np.testing.assert_allclose(pos, target + [0.0, -rho / np.sin(np.radians(30.0)), 0.0])
    with pytest.raises(InputError, match="non-zero"):
        geometry.framing_camera(lower, upper, np.zeros(3))


def test_frame_camera_centres_the_view_and_keeps_world_poses(human: dict) -> None:
    scene = Scene()
    pose = np.eye(4)
    pose[:3, 3] = [2.0, 1.0, 1.0]
    scene.add_object("box", [0.2, 0.2, 0.2], pose)
    scene.add_floor()
    framing = scene.frame_camera((0.0, -1.0, 0.0), margin=0.1)
    np.testing.assert_allclose(framing.target, [2.0, 1.0, 1.0])
    np.testing.assert_allclose(scene.view_center, framing.target)
    # The root is shifted by minus the centre; the item transforms are unchanged.
    np.testing.assert_allclose(scene.transform("")[:3, 3], -framing.target)
    np.testing.assert_allclose(scene.world_transform("objects/box"), pose)
    assert scene.manifest()["view_center"] == [2.0, 1.0, 1.0]


def test_legend_is_in_the_page_and_validated() -> None:
    scene = Scene()
    scene.set_legend([("human <body>", 0xE4572E), ("robot", "#4c5b6b")])
    text = scene.static_html()
    assert '<div id="ergotasks-legend"' in text
    assert "human &lt;body&gt;" in text and "background:#e4572e" in text
    assert scene.manifest()["legend"] == [["human <body>", "#e4572e"], ["robot", "#4c5b6b"]]
    with pytest.raises(InputError, match="legend labels"):
        scene.set_legend([("", 0)])


# ----------------------------------------------------------------------------------------
# A simulated run's scene in headless Chromium, at the start and the end of the transition
# ----------------------------------------------------------------------------------------


def _color_mask(img: np.ndarray, color: int, tol: float = 40.0) -> np.ndarray:
    rgb = np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255], dtype=float)
    return np.abs(img - rgb).max(axis=-1) < tol


@pytest.fixture(scope="module")
def simulated_run(tmp_path_factory: pytest.TempPathFactory):
    """The simulated hrc_box_II_A run (no plots, no muscles), with its scene.html."""
    from ergotasks.runner import RunOptions, ScenarioRun
    from ergotasks.scenario import load

    out = tmp_path_factory.mktemp("run")
    scenario = load(REPO / "scenarios" / "hrc_box_II_A.yaml")
    run = ScenarioRun(scenario, out, RunOptions(muscles=False, plots=False), lambda m: None)
    report = run.run()
    assert report["simulation"]["status"] == "ok"
    return run


@pytest.fixture(scope="module")
def run_scene(simulated_run) -> Path:
    return simulated_run.out / "scene.html"


def test_run_scene_starts_in_the_initial_posture_and_moves_live(simulated_run) -> None:
    from ergotasks.viz.scene_export import build_run_scene, move_run_scene

    run = simulated_run
    scene = build_run_scene(run)
    body = scene.item("bodies", "human")
    q0, q1 = run.posture.q_init, run.posture.q_opt
    np.testing.assert_array_equal(body.q, np.stack([q0[:4], q0[4:]]))
    np.testing.assert_array_equal(scene.item("robots", "curi").q, run.q_robot_init)
    assert scene.commands()[-1]["type"] == "set_animation"  # the simulated transition
    # The live update API: what a `live --meshcat` loop calls.
    target = np.eye(4)
    target[:3, 3] = [0.5, 0.2, 1.0]
    move_run_scene(
        scene,
        human_q=np.stack([q1[:4], q1[4:]]),
        robot_q=run.q_robot_target,
        object_pose=run.pose_targets.object_pose,
        targets=(target, target),
    )
    np.testing.assert_array_equal(body.q, np.stack([q1[:4], q1[4:]]))
    np.testing.assert_array_equal(scene.item("robots", "curi").q, run.q_robot_target)
    np.testing.assert_array_equal(scene.world_transform("frames/target_left"), target)
    wrist = skeleton_points(run.subject.model, q1[:4], q1[4:], run.subject.torso)["left"].wrist
    got = scene.world_transform("bodies/human/left_forearm/end")[:3, 3]
    np.testing.assert_allclose(got, wrist, atol=1e-9)


def test_run_scene_is_self_contained(run_scene: Path) -> None:
    text = run_scene.read_text(encoding="utf-8")
    for needle in ("<link", 'src="http', "src='http", "import(", "fetch("):
        assert needle not in text.replace(
            text[text.index("<script>") : text.rindex("</script>")], ""
        )
    manifest = json.loads(text.split('id="ergotasks-scene">')[1].split("</script>")[0])
    assert set(manifest["items"]["bodies"]) == {"human"}
    # an arms-only run: the standing body placed from the height, as before the whole body
    segments = manifest["items"]["bodies"]["human"]["segments"]
    assert segments == list(geometry.body_segment_names(legs=True))
    assert "pelvis" not in manifest["items"]["skeletons"]["initial"]["segments"]
    assert {"visual_torso_base_0"} <= {
        p.rsplit("/", 1)[1] for p in manifest["items"]["robots"]["curi"]["nodes"]
    }
    assert {"grasp_robot_left", "grasp_human_right", "target_left"} <= set(
        manifest["items"]["frames"]
    )
    assert manifest["animated"] and len(manifest["legend"]) == 5


def test_run_scene_screenshots_show_the_body_moving(run_scene: Path, tmp_path: Path) -> None:
    from ergotasks.viz.geometry import HUMAN_COLOR, ROBOT_PRIMITIVE_COLOR
    from tests.browser import ARTIFACTS, screenshot

    start = screenshot(run_scene, ARTIFACTS / "run_scene_start.png", tmp_path / "a", fragment="t=0")
    end = screenshot(run_scene, ARTIFACTS / "run_scene_end.png", tmp_path / "b", fragment="t=end")
    human0, human1 = _color_mask(start, HUMAN_COLOR), _color_mask(end, HUMAN_COLOR)
    for img, human in ((start, human0), (end, human1)):
        # A body, not stick arms: a 1.74 m human of capsules covers far more than 0.5 % of
        # the picture; the slate torso and base of CURI too.
        assert human.mean() > 0.005
        assert _color_mask(img, ROBOT_PRIMITIVE_COLOR).mean() > 0.005
    # Trunk, head and legs stay; the arms move from the initial to the optimised posture.
    assert (human0 & human1).mean() > 0.003
    assert (human0 ^ human1).mean() > 0.002


def test_run_scene_without_simulation_shows_the_optimised_state(tmp_path: Path) -> None:
    from ergotasks.runner import RunOptions, ScenarioRun
    from ergotasks.scenario import load
    from ergotasks.viz.scene_export import build_run_scene

    scenario = load(REPO / "scenarios" / "hhc_side_table_b.yaml")
    options = RunOptions(simulate=False, muscles=False, plots=False, scene_html=False)
    run = ScenarioRun(scenario, tmp_path, options, lambda m: None)
    run.run()
    scene = build_run_scene(run)
    q1 = run.posture.q_opt
    np.testing.assert_array_equal(scene.item("bodies", "human").q, np.stack([q1[:4], q1[4:]]))
    np.testing.assert_array_equal(scene.item("robots", "curi").q, run.q_robot_target)
    target = run.pose_targets.object_pose
    np.testing.assert_allclose(scene.world_transform("objects/object"), target, atol=1e-12)
    assert scene.legend[0][0] == "human (optimised posture)"
    assert scene.manifest()["animated"] is False


# ----------------------------------------------------------------------------------------
# A whole-body model: trunk, head and legs drawn at its joint centres
# ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def whole_body() -> dict:
    """A bent-over body of 1.75 m (trunk flexed 40 deg, knees 30 deg) and its arm model."""
    from ergotasks.human import trunk as tr
    from ergotasks.human.torso import torso_frame_from_shoulders
    from ergotasks.posture.trunk import TrunkBody

    geometry_ = tr.BodyGeometry.from_height(1.75)
    q = np.zeros(tr.NQ)
    for name, deg in (("trunk_flexion", 40.0), ("left_knee_flexion", 30.0)):
        q[tr.JOINT_NAMES.index(name)] = np.radians(deg)
    base = TorsoFrame(np.array([0.1, 0.0, 0.93]), _rz(0.2))
    pts = {k: base.to_world(v) for k, v in tr.forward_kinematics(geometry_, q).items()}
    frame, _ = torso_frame_from_shoulders(pts["left_shoulder"], pts["right_shoulder"])
    body = TrunkBody.with_arm_frame(geometry_, q, base, frame)
    model = HumanModel.from_height(1.75)
    return {"body": body, "points": pts, "frame": frame, "model": model}


def test_whole_body_capsules_are_at_the_body_s_joint_centres(whole_body: dict) -> None:
    p, frame = whole_body["points"], whole_body["frame"]
    q = np.array([0.2, 0.5, 0.0, -0.2])
    arms = skeleton_points(whole_body["model"], q, q, frame)
    caps = geometry.whole_body_capsules(arms, p, 1.75)
    assert tuple(caps) == geometry.whole_body_segments()
    np.testing.assert_allclose(caps["abdomen"].start, p["pelvis"])
    np.testing.assert_allclose(caps["trunk"].start, p["spine"])
    mid = 0.5 * (arms["left"].shoulder + arms["right"].shoulder)
    np.testing.assert_allclose(caps["trunk"].end, mid)
    for side in ("left", "right"):
        np.testing.assert_allclose(caps[f"{side}_thigh"].start, p[f"{side}_hip"])
        np.testing.assert_allclose(caps[f"{side}_thigh"].end, p[f"{side}_knee"])
        np.testing.assert_allclose(caps[f"{side}_shank"].end, p[f"{side}_ankle"])
        np.testing.assert_array_equal(caps[f"{side}_forearm"].end, arms[side].wrist)
        foot = caps[f"{side}_foot"]
        assert foot.end[2] == pytest.approx(foot.start[2], abs=1e-12)  # flat
    # The head leans forward with the flexed trunk (its axis is the body's head axis).
    n = p["head_top"] - p["neck"]
    lean = caps["head"].start - caps["neck"].start
    np.testing.assert_allclose(np.cross(lean, n), 0.0, atol=1e-12)
    assert n[0] * np.cos(0.2) + n[1] * np.sin(0.2) > 0.1  # forward along the pelvis heading
    # bent knee: not the straight standing leg of body_capsules
    standing = geometry.body_capsules(arms, frame, 1.75, 0.0)
    assert np.linalg.norm(standing["left_shank"].end - caps["left_shank"].end) > 0.05


def test_body_with_whole_body_points_moves_its_arms_only(whole_body: dict) -> None:
    scene = Scene()
    q0 = np.zeros((2, 4))
    body = scene.add_body(
        "human", whole_body["model"], whole_body["frame"], 1.75, q0,
        body_points=whole_body["points"],
    )  # fmt: skip
    assert body.segments == geometry.whole_body_segments()
    assert scene.manifest()["items"]["bodies"]["human"]["segments"] == list(body.segments)
    before = {seg: scene.world_transform(f"bodies/human/{seg}") for seg in body.segments}
    body.set_q(np.array([0.3, 0.6, 0.1, -0.4]), np.array([0.2, 0.7, 0.0, -0.5]))
    caps = body.capsules(body.q)
    for seg in body.segments:
        moved = not np.allclose(scene.world_transform(f"bodies/human/{seg}"), before[seg])
        assert moved == seg.endswith(ARM_PARTS), seg
        for end, want in (("start", caps[seg].start), ("end", caps[seg].end)):
            got = scene.world_transform(f"bodies/human/{seg}/{end}")[:3, 3]
            np.testing.assert_allclose(got, want, atol=1e-9)
    info = scene.animate([0.0, 1.0], bodies={"human": np.stack([q0, q0 + 0.1])})
    assert not [p for p in info.paths if not p.split("/")[2].endswith(ARM_PARTS)]


def test_skeleton_with_whole_body_points_draws_spine_head_and_legs(whole_body: dict) -> None:
    scene = Scene()
    p, frame, model = whole_body["points"], whole_body["frame"], whole_body["model"]
    q = np.array([0.2, 0.5, 0.0, -0.2])
    sk = skeleton_points(model, q, q, frame)
    points = {s: a._asdict() for s, a in sk.items()}
    handle = scene.add_skeleton("initial", points, trunk_length=0.5, body_points=p)
    assert "trunk" not in handle.segments  # the body's spine replaces the vertical line
    assert set(geometry.SKELETON_BODY_LINES) <= set(handle.segments)
    for seg, (a, b) in geometry.SKELETON_BODY_LINES.items():
        want = segment_pose(p[a], p[b]).pose
        np.testing.assert_allclose(scene.world_transform(f"skeletons/initial/{seg}"), want)
    pts = scene.content_points()
    assert any(np.allclose(x, p["left_ankle"]) for x in pts)  # framed by the camera too
    plain = scene.add_skeleton("arms", points)
    assert "pelvis" not in plain.segments and "trunk" in plain.segments


@pytest.mark.parametrize(
    ("points", "fragment"),
    [
        ("spine", "must be a mapping"),
        ({"pelvis": [0, 0, 1]}, "missing 'spine'"),
        (lambda p: {**p, "neck": [0.0, np.nan, 1.0]}, "body point neck must be finite"),
    ],
)
def test_bad_whole_body_points_are_named(whole_body: dict, points, fragment: str) -> None:
    pts = points(whole_body["points"]) if callable(points) else points
    scene = Scene()
    with pytest.raises(InputError, match=re.escape(fragment)):
        scene.add_body("human", whole_body["model"], whole_body["frame"], 1.75,
                       np.zeros((2, 4)), body_points=pts)  # fmt: skip
    with pytest.raises(InputError, match=re.escape(fragment)):
        skel = skeleton_points(whole_body["model"], np.zeros(4), np.zeros(4))
        scene.add_skeleton("k", {s: a._asdict() for s, a in skel.items()}, body_points=pts)
    assert scene.items("bodies") == {} and scene.items("skeletons") == {}


@pytest.fixture(scope="module")
def trunk_run(tmp_path_factory: pytest.TempPathFactory):
    """The whole-body scenario, optimised, without simulation, muscles, plots or scene."""
    from ergotasks.runner import RunOptions, ScenarioRun
    from ergotasks.scenario import load

    scenario = load(REPO / "scenarios" / "hrc_box_flexed_trunk.yaml")
    options = RunOptions(simulate=False, muscles=False, plots=False, scene_html=False)
    run = ScenarioRun(scenario, tmp_path_factory.mktemp("trunk"), options, lambda m: None)
    run.run()
    return run


def test_run_scene_of_a_trunk_run_draws_both_bodies(trunk_run) -> None:
    from ergotasks.viz.scene_export import build_run_scene

    run = trunk_run
    scene = build_run_scene(run)
    q0, q1 = run.posture.q_init, run.posture.q_opt
    b0, b1 = run.trunk_problem.body_points(q0, False), run.trunk_problem.body_points(q1, True)
    assert np.linalg.norm(b0["head_top"] - b1["head_top"]) > 0.1  # the trunk straightened
    human = scene.item("bodies", "human")
    assert human.segments == geometry.whole_body_segments()
    for name in geometry.BODY_POINTS:
        np.testing.assert_array_equal(human.body[name], b1[name])
    for name, q, pts in (("initial", q0, b0), ("optimised", q1, b1)):
        sk = scene.item("skeletons", name)
        np.testing.assert_allclose(
            scene.world_transform(f"skeletons/{name}/thorax"),
            segment_pose(pts["spine"], pts["neck"]).pose,
        )
        # the arms hang from that posture's shoulders (the trunk moves them)
        frame = run.human_frame(q)
        want = skeleton_points(run.subject.model, q[:4], q[4:8], frame)
        np.testing.assert_allclose(sk.points["left"].wrist, want["left"].wrist, atol=1e-12)
    np.testing.assert_allclose(
        scene.item("ellipsoids", "optimised_left").matrix[:3, 3],
        skeleton_points(run.subject.model, q1[:4], q1[4:8], run.human_frame(q1))["left"].wrist,
        atol=1e-12,
    )
    assert scene.legend[1][0] == "initial posture (body and arms)"


def test_trunk_run_scene_shows_the_body_in_chromium(trunk_run, tmp_path: Path) -> None:
    from ergotasks.viz.geometry import HUMAN_COLOR, INITIAL_COLOR
    from ergotasks.viz.scene_export import write_run_scene
    from tests.browser import ARTIFACTS, screenshot

    html = write_run_scene(trunk_run, tmp_path / "scene.html")
    img = screenshot(html, ARTIFACTS / "trunk_run_scene.png", tmp_path / "a")
    assert _color_mask(img, HUMAN_COLOR).mean() > 0.005  # trunk, head, legs and arms
    assert _color_mask(img, INITIAL_COLOR, tol=12.0).mean() > 0.0005  # the grey stick body
