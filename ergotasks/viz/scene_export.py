"""``scene.html`` of a scenario run, recognisable at first glance: the human as a body moving
from the initial to the optimised posture as the simulation moves it (grey and green stick arms
mark the two postures), CURI with its torso and base, the floor, the object with its grasp
frames, the wrist force ellipsoids and the robot hand targets, framed by the camera, with a
legend. Without a simulation the body, the robot and the object are drawn at the optimised
posture and the generated targets.

A whole-body run (``optimization.trunk``) draws the model's trunk, head and legs: the body at
the optimised trunk (where the simulated human's torso stays during the carry), and the two
stick postures through the whole body (initial grey, optimised green, as ``posture.png``),
each with the arms where that posture's trunk puts the shoulders. An arms-only scene is
unchanged.

Live use (``live --meshcat``): :func:`build_run_scene` returns the :class:`Scene`; update it
with ``scene.item("bodies", "human").set_q(q_left, q_right)`` (arm angles [rad]),
``scene.item("robots", "curi").set_q(q)`` (14 joints [rad]),
``scene.item("objects", "object").set_pose(T)`` and
``scene.item("frames", "target_left").set_pose(T)`` (4x4 world poses [m]); see
:func:`move_run_scene`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ergotasks.posture.state import LEFT, RIGHT
from ergotasks.viz.geometry import HUMAN_COLOR, ROBOT_PRIMITIVE_COLOR
from ergotasks.viz.meshcat_scene import (
    INITIAL_COLOR,
    OBJECT_COLOR,
    OPTIMISED_COLOR,
    Scene,
    serve,
    skeleton_points,
    wrist_force_ellipsoids,
)

ELLIPSOID_SCALE = 0.02  # [m per 1/m]
CAMERA_POSITION = np.array([0.6, -2.6, 1.7])  # the former fixed side view (kept for tests)
CAMERA_DIRECTION = np.array([0.35, -1.0, 0.45])  # side view: human and robot side by side
MAX_ANIMATION_FRAMES = 120
ROBOT_BASE_SIZE = np.array([0.6, 0.5, 0.3])  # [m] drawn box: CURI's base has no model geometry
GRASP_FRAME_LENGTH = 0.08  # [m]
LEGEND = (
    ("human (moved by the simulation)", HUMAN_COLOR),  # without one: "(optimised posture)"
    ("initial posture (arms)", INITIAL_COLOR),
    ("optimised posture (arms)", OPTIMISED_COLOR),
    ("CURI robot: torso and base", ROBOT_PRIMITIVE_COLOR),
    ("object", OBJECT_COLOR),
)


def _points(sk: dict) -> dict:
    return {
        side: {"shoulder": a.shoulder, "elbow": a.elbow, "wrist": a.wrist} for side, a in sk.items()
    }


def _arms(q: np.ndarray) -> np.ndarray:
    return np.stack([q[LEFT], q[RIGHT]])


def _grasp_poses(run: Any, object_pose: np.ndarray) -> dict[str, np.ndarray]:
    """World poses of the four grasp frames on the object at ``object_pose`` (4x4)."""
    out = {}
    rg, hg = run.resolved.robot_grasps, run.resolved.human_grasps
    for side in ("left", "right"):
        out[f"grasp_robot_{side}"] = object_pose @ np.asarray(getattr(rg, side).matrix, float)
        m = np.eye(4)
        m[:3, 3] = np.asarray(getattr(hg, side), dtype=float)
        out[f"grasp_human_{side}"] = object_pose @ m
    return out


def _robot_base_pose(run: Any) -> np.ndarray:
    """The drawn base box standing on the floor under CURI's ``torso_base`` frame."""
    pose = np.array(run.robot.params.torso_base_matrix(), dtype=float)
    pose[2, 3] = 0.5 * ROBOT_BASE_SIZE[2]
    return pose


def _whole_body(run: Any, q: np.ndarray, optimised: bool) -> tuple[Any, dict | None]:
    """The arm frame and the whole-body points (world) of posture q (the initial or the
    ``optimised`` one): a trunk run's through its trunk angles (and the optimum's neck,
    :meth:`~ergotasks.posture.trunk.TrunkPostureProblem.neck`), else the subject's torso and
    None."""
    if getattr(run.subject, "body", None) is None or len(q) == 8:
        return run.subject.torso, None
    return run.human_frame(q), run.trunk_problem.body_points(q, optimised)


def build_run_scene(run: Any) -> Scene:
    """The run's scene, at the start of the transition, animated along the simulation."""
    subject, model = run.subject, run.subject.model
    q0, q1 = run.posture.q_init, run.posture.q_opt
    (frame0, body0), (frame1, body1) = _whole_body(run, q0, False), _whole_body(run, q1, True)
    scene = Scene()
    scene.add_floor(z=0.0)
    robot = scene.add_robot(
        run.robot.files.urdf,
        name="curi",
        model=run.robot.model,
        geometry="compact",
        primitive_color=ROBOT_PRIMITIVE_COLOR,
        q=run.q_robot_init,
    )
    scene.add_object("curi_base", ROBOT_BASE_SIZE, _robot_base_pose(run), ROBOT_PRIMITIVE_COLOR)
    size = np.asarray(run.scenario.object.size, dtype=float)
    scene.add_object("object", size, run.resolved.object_pose)
    scene.add_object("object_target", size, run.pose_targets.object_pose, opacity=0.25)
    for name, pose in _grasp_poses(run, run.resolved.object_pose).items():
        scene.add_frame(name, pose, length=GRASP_FRAME_LENGTH)
    if body1 is None:
        scene.add_body("human", model, subject.torso, subject.height, _arms(q0), floor_z=0.0)
    else:  # the simulated torso: the optimised one, fixed during the carry
        scene.add_body(
            "human", model, frame1, subject.height, _arms(q1), floor_z=0.0, body_points=body1
        )
    postures = (("initial", q0, INITIAL_COLOR, frame0, body0),
                ("optimised", q1, OPTIMISED_COLOR, frame1, body1))  # fmt: skip
    for name, q, color, frame, body in postures:
        sk = skeleton_points(model, q[LEFT], q[RIGHT], frame)
        scene.add_skeleton(name, _points(sk), color=color, trunk_length=0.0, body_points=body)
        for side, ell in wrist_force_ellipsoids(model, q[LEFT], q[RIGHT], frame).items():
            scene.add_ellipsoid(
                f"{name}_{side}",
                ell.center,
                ell.semi_axes,
                ell.directions,
                scale=ELLIPSOID_SCALE,
                color=color,
            )
    for side, pose in (("left", run.pose_targets.ee_left), ("right", run.pose_targets.ee_right)):
        scene.add_frame(f"target_{side}", pose)
    sim = getattr(run, "sim_result", None)
    simulated = sim is not None and len(sim.t) > 1
    legend = list(LEGEND)
    if not simulated:
        legend[0] = ("human (optimised posture)", HUMAN_COLOR)
    if body1 is not None:
        legend[1] = ("initial posture (body and arms)", INITIAL_COLOR)
        legend[2] = ("optimised posture (body and arms)", OPTIMISED_COLOR)
    scene.set_legend(legend)
    if simulated:
        idx = np.unique(np.linspace(0, len(sim.t) - 1, MAX_ANIMATION_FRAMES).astype(int))
        times = np.asarray(sim.t)[idx]
        obj = np.asarray(sim.object_pose)[idx]
        grasps = [_grasp_poses(run, T) for T in obj]
        frames = {name: [g[name] for g in grasps] for name in grasps[0]}
        bodies = {}
        if getattr(sim, "human_q", None) is not None and len(sim.human_q):
            ht, hq = np.asarray(sim.human_t), np.asarray(sim.human_q)
            k = np.clip(np.searchsorted(ht, times), 0, len(ht) - 1)
            bodies["human"] = hq[k]
        scene.animate(
            times - times[0],
            robots={"curi": np.asarray(sim.q)[idx]},
            objects={"object": obj},
            frames=frames,
            bodies=bodies,
        )
    else:  # no simulation: everything at the optimised posture and the generated targets
        robot.set_q(run.q_robot_target)
        scene.item("bodies", "human").set_q(q1[LEFT], q1[RIGHT])
        scene.item("objects", "object").set_pose(run.pose_targets.object_pose)
        for name, pose in _grasp_poses(run, run.pose_targets.object_pose).items():
            scene.item("frames", name).set_pose(pose)
    scene.frame_camera(CAMERA_DIRECTION)
    return scene


def move_run_scene(
    scene: Scene,
    *,
    human_q: np.ndarray | None = None,
    robot_q: np.ndarray | None = None,
    object_pose: np.ndarray | None = None,
    targets: tuple[np.ndarray, np.ndarray] | None = None,
) -> None:
    """Update a scene from :func:`build_run_scene` (live): human arm angles (2, 4) [rad],
    robot joints (14,) [rad], object pose and the left/right hand targets (4x4 [m])."""
    if human_q is not None:
        q = np.asarray(human_q, dtype=float)
        scene.item("bodies", "human").set_q(q[0], q[1])
    if robot_q is not None:
        scene.item("robots", "curi").set_q(robot_q)
    if object_pose is not None:
        scene.item("objects", "object").set_pose(object_pose)
    if targets is not None:
        scene.item("frames", "target_left").set_pose(targets[0])
        scene.item("frames", "target_right").set_pose(targets[1])


def write_run_scene(run: Any, path: Path, live: bool = False) -> Path:
    """Write the run's self-contained scene; with ``live`` also serve it on a local Meshcat
    server (127.0.0.1), print the URL and keep the scene as ``run.live_scene``.

    The robot is drawn with its collision meshes (.stl) plus the torso's visual primitives
    (the .dae visual meshes would add about 30 MB); with the 120-frame animation of robot,
    object, grasp frames and body arms the file is about 2 MB (hrc_box_II_A: 2.1 MB).
    """
    scene = build_run_scene(run)
    out = scene.write_html(path, title=f"ergotasks: {run.scenario.name}")
    if live:
        serve(scene)  # prints the URL; the caller closes run.live_scene when done
        run.live_scene = scene
    return out
