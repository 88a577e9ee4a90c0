"""MuJoCo co-carrying scene: CURI, the carried box, grasp welds and wrist force-torque sensors.

The scene is generated at run time with ``mujoco.MjSpec`` from the CURI MJCF that
:class:`ergotasks.robot.CuriModel` builds (``curi.xml``: same names, inertias and torque motors
as the pinocchio model), plus:

* a floor plane (``contype = conaffinity = 1``);
* the carried **box** ``object``: a free body with an explicit ``<inertial>`` (the CURI MJCF
  compiles with ``inertiafromgeom="false"``): mass m [kg] at the box centre and principal
  moments ``I = m/12 (b^2 + c^2, a^2 + c^2, a^2 + b^2)`` for edge lengths (a, b, c) [m] unless
  given. Its geom collides with the floor and with the arm links; contacts between the box and
  each hand and finger are excluded (the fingers of a real grasp are inside the handle);
* one **grasp** per robot hand: a ``weld`` equality between the site ``<side>_ee`` (the TCP) and
  a site ``grasp_<side>`` on the box placed at the initial ee pose in the object frame, so the
  constraint holds the two frames together with zero error at the start. A weld between two
  sites makes the site frames coincide (position and orientation; ``torquescale`` 1). It is a
  soft weld: MuJoCo's ``solref`` (time constant, damping ratio) sets its compliance. Measured
  statically in this scene (robot held, a known wrench on the box), per grasp:
  ``solref = (0.05, 1)`` (the default here: padded fingers on a handle) about 1.1e4 N/m and
  26 N m/rad; MuJoCo's default ``(0.02, 1)`` about 7e4 N/m and 160 N m/rad; ``(0.1, 1)``
  about 3e3 N/m and 6 N m/rad. The stiffness scales as 1/timeconst^2;
* one **wrist force-torque sensor** per arm: MuJoCo ``force`` and ``torque`` sensors on a site
  ``<side>_ft`` at the origin of the hand body (the flange, between ``panda_link7`` and the
  hand, where a wrist F/T sensor sits on a real Panda). MuJoCo's reading is the wrench that
  the parent (``panda_link7``) exerts on the hand subtree (hand + fingers), in the site frame
  (torque about the site). :meth:`CoCarryScene.wrist_wrenches` turns it into the external
  wrench on the hand at the TCP, in world axes, with a static tool compensation (the hand's
  weight at its centre of mass), as a real wrist sensor does; the hand's inertial wrench
  (0.76 kg with the fingers, times its acceleration) stays in the measurement, as it would on
  the robot. This is what the controller uses by default.
  :meth:`CoCarryScene.constraint_wrenches` reads the weld (and contact) forces themselves from
  MuJoCo's ``cfrc_ext`` instead: exact, no hand dynamics;
* two **human hand points** ``human_left``/``human_right``: sites on the box where the human
  partner holds it (forces are applied there by :mod:`ergotasks.sim.human_side`).

Time step and integrator are those of ``curi.xml`` (1 ms, Euler) unless overridden; gravity
(0, 0, -9.81) m/s^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ergotasks.exceptions import InputError, ModelError
from ergotasks.posegen import pose_pair, validate_pose
from ergotasks.robot import ArmPair, CuriModel, MujocoJointMap

__all__ = [
    "OBJECT_BODY",
    "BoxObject",
    "CoCarryScene",
    "build_scene",
    "cross3",
    "mujoco_warnings",
]

SIDES = ("left", "right")
OBJECT_BODY = "object"
GRAVITY = np.array([0.0, 0.0, -9.81])


def _import_mujoco() -> Any:
    import mujoco

    return mujoco


@dataclass(frozen=True)
class BoxObject:
    """The carried object: a solid box.

    Attributes:
        size: Full edge lengths (a, b, c) along the object frame's x, y, z [m].
        mass: Mass m [kg].
        inertia: Principal moments about the centre of mass, in the object frame [kg m^2];
            ``None`` for a uniform solid box, ``m/12 (b^2 + c^2, a^2 + c^2, a^2 + b^2)``.

    The object frame is at the box centre, which is also its centre of mass.
    """

    size: tuple[float, float, float] = (0.40, 0.34, 0.20)
    mass: float = 3.0
    inertia: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        size = np.asarray(self.size, dtype=float)
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise InputError(f"BoxObject.size must be 3 positive lengths [m], got {self.size!r}")
        object.__setattr__(self, "size", tuple(float(s) for s in size))
        if not (math.isfinite(self.mass) and self.mass > 0):
            raise InputError(f"BoxObject.mass must be > 0 [kg], got {self.mass!r}")
        if self.inertia is not None:
            ine = np.asarray(self.inertia, dtype=float)
            if ine.shape != (3,) or not np.all(np.isfinite(ine)) or np.any(ine <= 0):
                raise InputError(
                    f"BoxObject.inertia must be 3 positive moments [kg m^2], got {self.inertia!r}"
                )
            a, b, c = ine
            if a + b < c or a + c < b or b + c < a:
                raise InputError(
                    f"BoxObject.inertia {tuple(ine)} violates the triangle inequality "
                    "(no rigid body has these principal moments)"
                )
            object.__setattr__(self, "inertia", tuple(float(x) for x in ine))

    @property
    def principal_inertia(self) -> np.ndarray:
        """Principal moments about the centre of mass [kg m^2], (3,)."""
        if self.inertia is not None:
            return np.array(self.inertia)
        a, b, c = self.size
        return self.mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])

    @property
    def weight(self) -> float:
        """m g [N]."""
        return self.mass * float(-GRAVITY[2])


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis of 3-vectors (faster than ``np.cross`` on small arrays)."""
    a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2]
    b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1], axis=-1)


def mujoco_warnings(data: Any) -> dict[str, int]:
    """MuJoCo warnings raised so far: ``{name: count}`` for every warning with count > 0."""
    mujoco = _import_mujoco()
    out = {}
    for i in range(int(mujoco.mjtWarning.mjNWARNING)):
        n = int(data.warning[i].number)
        if n:
            out[mujoco.mjtWarning(i).name] = n
    return out


@dataclass(frozen=True, eq=False)
class CoCarryScene:
    """A compiled co-carrying scene and the indices the simulation needs.

    Attributes:
        model, data: MuJoCo model and data.
        joints: CURI's joints in pinocchio order (:class:`ergotasks.robot.MujocoJointMap`).
        box: The carried object.
        object_body: Body id of the box. object_qpos, object_dof: first qpos / qvel index of
            its free joint (position, then quaternion w, x, y, z / linear, then angular
            velocity in the body frame).
        grasp_eq: Equality ids of the two welds.
        ft_site: Site ids of the wrist sensors. ft_force_adr, ft_torque_adr: their
            ``sensordata`` addresses (3 values each).
        hand_body: Body id of each hand (root of the subtree the sensor measures).
        hand_mass: Mass of each hand subtree [kg].
        ee_site: Site ids of ``<side>_ee``.
        human_site: Site ids of the human hand points (left, right).
        human_points: Human hand points in the object frame [m], (2, 3).
        robot_grasps: ee poses in the object frame (4x4 each).
        xml: The generated MJCF (``MjSpec.to_xml``), for inspection.
    """

    model: Any
    data: Any
    joints: MujocoJointMap
    box: BoxObject
    object_body: int
    object_qpos: int
    object_dof: int
    grasp_eq: ArmPair[int]
    ft_site: ArmPair[int]
    ft_force_adr: ArmPair[int]
    ft_torque_adr: ArmPair[int]
    hand_body: ArmPair[int]
    hand_mass: ArmPair[float]
    ee_site: ArmPair[int]
    human_site: tuple[int, int]
    human_points: np.ndarray
    robot_grasps: tuple[np.ndarray, np.ndarray]
    xml: str = field(repr=False, default="")

    def __post_init__(self) -> None:
        cache = {
            "_ft_sites": np.array(self.ft_site, dtype=int),
            "_ee_sites": np.array(self.ee_site, dtype=int),
            "_hand_bodies": np.array(self.hand_body, dtype=int),
            "_human_sites": np.array(self.human_site, dtype=int),
            "_ft_adr": np.array(
                [
                    [self.ft_force_adr[a] + k for k in range(3)]
                    + [self.ft_torque_adr[a] + k for k in range(3)]
                    for a in range(2)
                ],
                dtype=int,
            ).reshape(-1),
            "_hand_weight": np.array(self.hand_mass)[:, None] * GRAVITY,
        }
        d = self.data
        a_mats, b_mats = [], []
        for a in range(2):
            sid, hb = self.ft_site[a], self.hand_body[a]
            rot = d.site_xmat[sid].reshape(3, 3)
            p_s = d.site_xpos[sid]
            r = rot.T @ (d.site_xpos[self.ee_site[a]] - p_s)
            c = rot.T @ (d.subtree_com[hb] - p_s)
            sr, sc = _skew(r), _skew(c)
            eye = np.eye(3)
            a_mats.append(np.block([[-eye, np.zeros((3, 3))], [sr, -eye]]))
            b_mats.append(np.vstack([-eye, sr - sc]))
        m = self.model
        subtree = []
        roots = set()
        for hb in self.hand_body:
            ids = []
            for b in range(m.nbody):
                bb = b
                while bb > 0 and bb != hb:
                    bb = int(m.body_parentid[bb])
                if bb == hb:
                    ids.append(b)
            subtree.append(np.array(ids, dtype=int))
            roots.add(int(m.body_rootid[hb]))
        if len(roots) != 1:
            raise ModelError("both hands must hang from one root body (the fixed torso)")
        cache["_hand_subtree"] = subtree
        cache["_cfrc_root"] = roots.pop()
        cache["_ft_a"] = np.array(a_mats)
        cache["_ft_b"] = np.array(b_mats)
        for k, val in cache.items():
            object.__setattr__(self, k, val)

    # ------------------------------------------------------------------ object state

    def object_pose(self) -> np.ndarray:
        """``T_world_object`` (4x4) from the box's free joint."""
        mujoco = _import_mujoco()
        qp = self.data.qpos[self.object_qpos : self.object_qpos + 7]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, qp[3:7])
        out = np.eye(4)
        out[:3, :3] = rot.reshape(3, 3)
        out[:3, 3] = qp[:3]
        return out

    def object_twist(self) -> np.ndarray:
        """``[v, omega]`` (6,) of the box's origin (its centre of mass), world axes [m/s, rad/s]."""
        qv = self.data.qvel[self.object_dof : self.object_dof + 6]
        rot = self.data.xmat[self.object_body].reshape(3, 3)
        return np.concatenate([qv[:3], rot @ qv[3:6]])

    def human_point_state(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (2, 3) [m] and velocities (2, 3) [m/s] of the human hand points."""
        mujoco = _import_mujoco()
        d = self.data
        pos = d.site_xpos[self._human_sites]
        qv = d.qvel[self.object_dof : self.object_dof + 6]
        omega = d.xmat[self.object_body].reshape(3, 3) @ qv[3:6]
        com = d.xipos[self.object_body]
        vel = np.empty((2, 3))
        tmp = np.empty(3)
        for a in range(2):
            mujoco.mju_cross(tmp, omega, pos[a] - com)
            vel[a] = qv[:3] + tmp
        return pos, vel

    # ------------------------------------------------------------------ sensing

    def wrist_wrenches(self) -> np.ndarray:
        """External wrench on each hand at its TCP, world axes: (2, 6) ``[F; M]`` [N, N m].

        From the wrist sensor reading (``F_s``, ``M_s``: wrench of ``panda_link7`` on the
        hand subtree, site frame, torque about the site) with static tool compensation, in
        the site (= hand) frame with ``w`` the hand weight ``m_h g`` in site axes::

            F = -F_s - w
            M(ee) = -M_s - c x w - r x F

        (c: hand centre of mass, r: TCP, both constant in the hand frame), then rotated to
        world axes. Values are those of the last ``mj_step``/``mj_forward`` (one time step
        old when read after a step).
        """
        from ergotasks.sim.kernel import wrist_wrench

        out = np.empty((2, 6))
        d = self.data
        wrist_wrench(
            d.site_xmat, d.sensordata, self._ft_sites, self._ft_adr, self._hand_weight,
            self._ft_a, self._ft_b, out,
        )  # fmt: skip
        return out

    def constraint_wrenches(self) -> np.ndarray:
        """External wrench on each hand at its TCP, world axes, (2, 6) ``[F; M]`` [N, N m],
        read from MuJoCo's ``cfrc_ext`` (weld and contact forces on the hand subtree, computed
        by ``mj_rnePostConstraint``): exact, with no hand dynamics in it."""
        d = self.data
        out = np.empty((2, 6))
        tmp = np.empty(3)
        origin = d.subtree_com[self._cfrc_root]  # cfrc_ext is about the root's subtree com
        for a in range(2):
            tot = d.cfrc_ext[self._hand_subtree[a]].sum(axis=0)  # [torque; force] about o
            f = tot[3:]
            _import_mujoco().mju_cross(tmp, origin - d.site_xpos[self.ee_site[a]], f)
            out[a, :3] = f
            out[a, 3:] = tot[:3] + tmp
        return out

    def wrist_wrenches_reference(self) -> np.ndarray:
        """:meth:`wrist_wrenches` written out with world-frame cross products (for tests)."""
        d = self.data
        out = np.empty((2, 6))
        for a in range(2):
            sid = self.ft_site[a]
            rot = d.site_xmat[sid].reshape(3, 3)
            f_s = rot @ d.sensordata[self.ft_force_adr[a] : self.ft_force_adr[a] + 3]
            m_s = rot @ d.sensordata[self.ft_torque_adr[a] : self.ft_torque_adr[a] + 3]
            p_s = d.site_xpos[sid]
            w_h = self.hand_mass[a] * GRAVITY
            f = -f_s - w_h
            m = -m_s - np.cross(d.subtree_com[self.hand_body[a]] - p_s, w_h)
            out[a, :3] = f
            out[a, 3:] = m + np.cross(p_s - d.site_xpos[self.ee_site[a]], f)
        return out

    def weld_violation(self) -> np.ndarray:
        """Per grasp: position [m] and angle [rad] between ``<side>_ee`` and ``grasp_<side>``,
        shape (2, 2)."""
        mujoco = _import_mujoco()
        d = self.data
        out = np.empty((2, 2))
        for a, side in enumerate(SIDES):
            g = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, f"grasp_{side}")
            e = self.ee_site[a]
            out[a, 0] = np.linalg.norm(d.site_xpos[g] - d.site_xpos[e])
            r = d.site_xmat[g].reshape(3, 3).T @ d.site_xmat[e].reshape(3, 3)
            out[a, 1] = math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(r) - 1.0))))
        return out

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings so far (:func:`mujoco_warnings`)."""
        return mujoco_warnings(self.data)


def _quat(rot: np.ndarray) -> np.ndarray:
    mujoco = _import_mujoco()
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).reshape(-1))
    return q


def _check_solref(solref: tuple[float, float], name: str) -> np.ndarray:
    arr = np.asarray(solref, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InputError(
            f"{name} must be two finite numbers (timeconst [s], dampratio), got {solref!r}"
        )
    if (arr[0] > 0) != (arr[1] > 0) or arr[0] == 0:
        raise InputError(
            f"{name}={tuple(arr)}: give (timeconst > 0, dampratio > 0) or the direct form "
            "(-stiffness < 0, -damping < 0)"
        )
    return arr


def build_scene(
    robot: CuriModel,
    box: BoxObject,
    object_pose: np.ndarray,
    q_init: np.ndarray,
    human_points: np.ndarray,
    robot_grasps: tuple[np.ndarray, np.ndarray] | None = None,
    grasp_solref: tuple[float, float] = (0.05, 1.0),
    grasp_solimp: tuple[float, ...] | None = None,
    timestep: float | None = None,
    floor: bool = True,
) -> CoCarryScene:
    """Generate and compile the co-carrying scene (module docstring).

    Args:
        robot: The CURI model (its generated ``curi.xml`` is the robot part).
        box: The carried object.
        object_pose: Initial ``T_world_object`` (4x4 or (position, rotation)).
        q_init: Initial CURI posture (14,) [rad], pinocchio order.
        human_points: Human hand points (left, right) in the object frame [m], (2, 3).
        robot_grasps: ee poses in the object frame (4x4 each); ``None``: the ee poses at
            ``q_init`` (the robot grasps where its hands are). When given they must agree with
            the ee poses at ``q_init`` within 1 mm / 1e-3 rad.
        grasp_solref, grasp_solimp: MuJoCo ``solref``/``solimp`` of the welds (module
            docstring; None: MuJoCo's default solimp).
        timestep: Simulation time step [s]; ``None`` keeps curi.xml's 1 ms.
        floor: Add a floor plane at z = 0.

    Returns:
        :class:`CoCarryScene`, with ``data`` at ``q_init``, the box at ``object_pose``, zero
        velocities and ``mj_forward`` done.
    """
    mujoco = _import_mujoco()
    obj = validate_pose(object_pose, "object_pose")
    q_init = robot.check_vector(q_init, "q_init")
    hp = np.asarray(human_points, dtype=float)
    if hp.shape != (2, 3) or not np.all(np.isfinite(hp)):
        raise InputError(f"human_points must be finite (2, 3) [m] (left, right), got {hp.shape}")
    solref = _check_solref(grasp_solref, "grasp_solref")
    ee = robot.fk(q_init)
    inv_obj = np.linalg.inv(obj)
    at_q = tuple(inv_obj @ ee.side(s).homogeneous for s in SIDES)
    if robot_grasps is None:
        grasps = at_q
    else:
        grasps = pose_pair(robot_grasps, "robot_grasps")
        for side, g, a in zip(SIDES, grasps, at_q, strict=True):
            dp = float(np.linalg.norm(g[:3, 3] - a[:3, 3]))
            r = g[:3, :3].T @ a[:3, :3]
            da = math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(r) - 1.0))))
            if dp > 1e-3 or da > 1e-3:
                raise InputError(
                    f"robot_grasps[{side}] is {dp:.3g} m / {da:.3g} rad from the {side} ee pose "
                    "at q_init in the object frame; grasp where the hand is (pass "
                    "robot_grasps=None) or move q_init there (ergotasks.robot.solve_ik)"
                )
    if timestep is not None and not (math.isfinite(timestep) and 0 < timestep <= 0.01):
        raise InputError(f"timestep must be in (0, 0.01] s, got {timestep!r}")

    try:
        spec = mujoco.MjSpec.from_file(str(robot.files.mjcf))
    except ValueError as exc:
        raise ModelError(f"MuJoCo cannot read {robot.files.mjcf}: {exc}") from exc
    spec.modelname = "curi_cocarry"
    if timestep is not None:
        spec.option.timestep = float(timestep)
    if floor:
        spec.worldbody.add_geom(
            name="floor",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0.0, 0.0, 0.05],
            rgba=[0.3, 0.35, 0.4, 1.0],
        )
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=obj[:3, 3], quat=_quat(obj[:3, :3]))
    body.add_freejoint(name=f"{OBJECT_BODY}_free")
    body.explicitinertial = True
    body.mass = float(box.mass)
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.inertia = box.principal_inertia
    body.add_geom(
        name=f"{OBJECT_BODY}_box",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=0.5 * np.array(box.size),
        rgba=[0.75, 0.55, 0.3, 1.0],
        contype=1,
        conaffinity=1,
    )
    for side, g in zip(SIDES, grasps, strict=True):
        body.add_site(name=f"grasp_{side}", pos=g[:3, 3], quat=_quat(g[:3, :3]), size=[0.01] * 3)
    for side, p in zip(SIDES, hp, strict=True):
        body.add_site(name=f"human_{side}", pos=p, size=[0.015] * 3, rgba=[0.2, 0.4, 0.9, 1.0])
    for side in SIDES:
        weld = spec.add_equality(
            name=f"grasp_{side}",
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            name1=f"{side}_ee",
            name2=f"grasp_{side}",
        )
        data = np.zeros(weld.data.shape)
        data[6] = 1.0  # relpose quaternion (ignored for sites)
        data[10] = 1.0  # torquescale
        weld.data = data
        weld.solref = solref
        if grasp_solimp is not None:
            weld.solimp = np.asarray(grasp_solimp, dtype=float)
        for part in ("panda_hand", "panda_leftfinger", "panda_rightfinger"):
            if spec.body(f"{side}_{part}") is not None:
                spec.add_exclude(bodyname1=f"{side}_{part}", bodyname2=OBJECT_BODY)
        hand_name = (
            f"{side}_panda_hand"
            if spec.body(f"{side}_panda_hand") is not None
            else f"{side}_panda_link7"
        )
        hand = spec.body(hand_name)
        if hand_name.endswith("link7"):
            raise ModelError("the co-carrying scene needs CURI with its hands (gripper: true)")
        hand.add_site(name=f"{side}_ft", size=[0.012] * 3)
        spec.add_sensor(
            name=f"{side}_ft_force",
            type=mujoco.mjtSensor.mjSENS_FORCE,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"{side}_ft",
        )
        spec.add_sensor(
            name=f"{side}_ft_torque",
            type=mujoco.mjtSensor.mjSENS_TORQUE,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"{side}_ft",
        )
    try:
        model = spec.compile()
    except ValueError as exc:
        raise ModelError(f"the co-carrying scene does not compile: {exc}") from exc
    data = mujoco.MjData(model)
    joints = robot.mujoco_joint_map(model)

    def sid(name: str, kind: Any) -> int:
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise ModelError(f"co-carrying scene: no {kind.name} {name!r}")
        return int(i)

    site, bod = mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_BODY
    obj_id = sid(OBJECT_BODY, bod)
    jnt = int(model.body_jntadr[obj_id])
    hand_ids = [sid(f"{s}_panda_hand", bod) for s in SIDES]
    sensors = {}
    for s in SIDES:
        for kind in ("force", "torque"):
            k = sid(f"{s}_ft_{kind}", mujoco.mjtObj.mjOBJ_SENSOR)
            sensors[s, kind] = int(model.sensor_adr[k])
    oq, od = int(model.jnt_qposadr[jnt]), int(model.jnt_dofadr[jnt])
    joints.set_state(data, q_init)
    data.qpos[oq : oq + 3] = obj[:3, 3]
    data.qpos[oq + 3 : oq + 7] = _quat(obj[:3, :3])
    data.qvel[od : od + 6] = 0.0
    mujoco.mj_forward(model, data)
    return CoCarryScene(
        model=model,
        data=data,
        joints=joints,
        box=box,
        object_body=obj_id,
        object_qpos=oq,
        object_dof=od,
        grasp_eq=ArmPair(*(sid(f"grasp_{s}", mujoco.mjtObj.mjOBJ_EQUALITY) for s in SIDES)),
        ft_site=ArmPair(*(sid(f"{s}_ft", site) for s in SIDES)),
        ft_force_adr=ArmPair(sensors["left", "force"], sensors["right", "force"]),
        ft_torque_adr=ArmPair(sensors["left", "torque"], sensors["right", "torque"]),
        hand_body=ArmPair(*hand_ids),
        hand_mass=ArmPair(*(float(model.body_subtreemass[h]) for h in hand_ids)),
        ee_site=ArmPair(*(sid(f"{s}_ee", site) for s in SIDES)),
        human_site=(sid("human_left", site), sid("human_right", site)),
        human_points=hp.copy(),
        robot_grasps=(grasps[0].copy(), grasps[1].copy()),
        xml=spec.to_xml(),
    )
