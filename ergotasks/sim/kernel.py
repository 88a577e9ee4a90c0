"""The servo step of the co-carry simulation as one compiled kernel (numba), or plain Python.

Everything :func:`ergotasks.sim.run_cocarry` does between two MPIC ticks, per 1 ms step:
read the MuJoCo state, the wrist sensors (:func:`wrist_wrench`) with the plant's noise and
delay, the arms' kinematics and dynamics (:func:`arm_dynamics`), the pose error
(:func:`log3`), the Cartesian inertia, the wrench's acceleration and the disturbance observer
(:func:`servo_pre`), then the bimanual impedance law with the tick's correction, the torque law
(:func:`arm_torque`), the torque clip, the human hands (:func:`hand_forces`) and pushes, and the
records (:func:`servo_post`). The equations are those documented in :mod:`ergotasks.sim.cocarry`,
:mod:`ergotasks.control.torque`, :mod:`ergotasks.sim.human_side` and
:mod:`ergotasks.sim.scene`; they are written once, here, and those modules call these functions.

Two executions of the same source. :data:`PLAIN` holds the functions as written (plain
Python and numpy: the fallback); :func:`compiled` returns them compiled by ``numba.njit``
(``cache=True``: the compile, about 50 s of CPU, is paid once per machine
and version of this file; later processes load it in about a second). numba's cache notices
changes to this file only, so every function the kernel runs is defined here.
:func:`active` is the compiled set unless numba does not import or the environment sets
``ERGOTASKS_NO_NUMBA=1``. The functions take few, packed arguments (one float work vector,
one int vector, per-step tables and records as 2-D arrays with named column ranges, the
``*_SLOTS`` tables below) because numba's call overhead is about 0.25 us per array argument.

Arm model (:func:`arm_chain`): a serial chain of revolute z joints read from the pinocchio
model (joint placements, link inertias, armature, the ee frame), so the kernel's dynamics are
those of the controller's model; :func:`arm_dynamics` is the recursive Newton-Euler algorithm
at zero joint acceleration (``C(q, qd) qd + g``), the joint-space inertia summed over the
links, ``M = sum_j m_j Jc_j^T Jc_j + Jw_j^T I_j Jw_j`` (+ armature), and the ee Jacobian and
classical acceleration ``J_dot qd`` (world axes, as pinocchio's ``LOCAL_WORLD_ALIGNED``);
tested equal to pinocchio to 1e-10 (tests/test_sim_kernel.py).
"""

from __future__ import annotations

import math
import os
import sys
import types
from pathlib import Path

import numpy as np

from ergotasks.exceptions import ModelError

__all__ = [
    "IX_SLOTS",
    "PAR_SLOTS",
    "PLAIN",
    "REC_SLOTS",
    "TAB_SLOTS",
    "WS_SLOTS",
    "active",
    "arm_chain",
    "arm_torque",
    "compiled",
    "numba_available",
]

NJ = 7  # joints per arm
CHAIN_ROW = 26  # per joint: R (9), p (3), mass, com (3), inertia about com (9), armature


def _slots(fields: list[tuple[str, int]]) -> dict[str, tuple[int, int]]:
    out, k = {}, 0
    for name, size in fields:
        out[name] = (k, k + size)
        k += size
    out["_size"] = (k, k)
    return out


#: Columns of the per-step record table ``rec`` (n, width).
REC_SLOTS = _slots(
    [
        ("pos", 6), ("rot", 18), ("tau", 14), ("q", 14), ("cmd", 14), ("wrench", 12),
        ("hand_force", 6), ("share", 1), ("object_q", 7), ("fallback", 1), ("u", 12),
        ("v", 14), ("wrench_noisy", 12),
    ]
)  # fmt: skip
#: Columns of the per-step input table ``tab`` (n, width) (``push`` flags at the end).
TAB_SLOTS = _slots(
    [
        ("ref_pos", 6), ("ref_rot_t", 18), ("ref_vel", 12), ("ref_acc", 12), ("hand_target", 6),
        ("hand_target_vel", 6), ("share", 1), ("noise", 12),
    ]
)  # fmt: skip
#: Entries of the float work vector ``ws``.
WS_SLOTS = _slots(
    [
        ("x", 24), ("jac", 84), ("mass_matrix", 98), ("minv", 98), ("jm", 84), ("lam_inv", 72),
        ("jdqd", 12), ("nle", 14), ("q", 14), ("v", 14), ("wrench_raw", 12), ("wrench", 12),
        ("nominal", 12), ("f_acc", 12), ("d_hat", 12), ("prev_v", 12), ("prev_f", 12),
        ("delta", 12), ("u_law", 12), ("ctx", 49), ("ee_pos", 6), ("ee_rot", 18), ("err", 1),
        ("finite", 1),
    ]
)  # fmt: skip
#: Entries of the constant float vector ``par`` (push wrenches, 6 each, at the end).
PAR_SLOTS = _slots(
    [
        ("gravity", 3), ("q_rest", 14), ("kn", 1), ("dn", 1), ("mass", 12), ("dv", 14),
        ("tc", 14), ("vs", 1), ("inv_mass", 12), ("ulim", 12), ("tau_max", 14), ("f_nom", 3),
        ("weight", 1), ("hand_k", 1), ("hand_d", 1), ("dt", 1), ("dob_gain", 1),
        ("hand_weight", 6), ("ft_a", 72), ("ft_b", 36), ("bias", 12),
    ]
)  # fmt: skip
#: Entries of the int vector ``ix`` (indices, flags, counters; push bodies at the end).
IX_SLOTS = _slots(
    [
        ("qadr", 14), ("dadr", 14), ("act", 14), ("ee_site", 2), ("human_site", 2),
        ("ft_site", 2), ("ft_adr", 12), ("obj_body", 1), ("obj_qadr", 1), ("obj_dadr", 1),
        ("lag", 1), ("lambda_law", 1), ("sensor", 1), ("dob", 1), ("law_affine", 1),
        ("friction", 1), ("n_push", 1), ("fallback", 1), ("have_prev", 1),
        ("clipped_steps", 1), ("clipped_samples", 1),
    ]
)  # fmt: skip

# numba freezes module-level ints as constants: one name per slot start
R_POS, R_ROT, R_TAU, R_Q = (REC_SLOTS[k][0] for k in ("pos", "rot", "tau", "q"))
R_CMD, R_W, R_HF, R_SHARE = (REC_SLOTS[k][0] for k in ("cmd", "wrench", "hand_force", "share"))
R_OBJQ, R_FB, R_U, R_V = (REC_SLOTS[k][0] for k in ("object_q", "fallback", "u", "v"))
R_WN = REC_SLOTS["wrench_noisy"][0]
T_RPOS, T_RROT, T_RVEL, T_RACC = (
    TAB_SLOTS[k][0] for k in ("ref_pos", "ref_rot_t", "ref_vel", "ref_acc")
)
T_HTGT, T_HVEL, T_SHARE, T_NOISE = (
    TAB_SLOTS[k][0] for k in ("hand_target", "hand_target_vel", "share", "noise")
)
T_PUSH = TAB_SLOTS["_size"][0]
W_X, W_JAC, W_M, W_MINV, W_JM, W_LI = (
    WS_SLOTS[k][0] for k in ("x", "jac", "mass_matrix", "minv", "jm", "lam_inv")
)
W_JDQD, W_NLE, W_Q, W_V, W_WRAW, W_WR = (
    WS_SLOTS[k][0] for k in ("jdqd", "nle", "q", "v", "wrench_raw", "wrench")
)
W_NOM, W_FACC, W_DHAT, W_PV, W_PF, W_DELTA = (
    WS_SLOTS[k][0] for k in ("nominal", "f_acc", "d_hat", "prev_v", "prev_f", "delta")
)
W_ULAW, W_CTX, W_EEP, W_EER, W_ERR, W_FIN = (
    WS_SLOTS[k][0] for k in ("u_law", "ctx", "ee_pos", "ee_rot", "err", "finite")
)
P_G, P_QREST, P_KN, P_DN, P_MASS, P_DV, P_TC, P_VS = (
    PAR_SLOTS[k][0] for k in ("gravity", "q_rest", "kn", "dn", "mass", "dv", "tc", "vs")
)
P_IMASS, P_ULIM, P_TMAX, P_FNOM, P_WEIGHT = (
    PAR_SLOTS[k][0] for k in ("inv_mass", "ulim", "tau_max", "f_nom", "weight")
)
P_HK, P_HD, P_DT, P_DOBG, P_HW, P_FTA, P_FTB, P_BIAS = (
    PAR_SLOTS[k][0]
    for k in ("hand_k", "hand_d", "dt", "dob_gain", "hand_weight", "ft_a", "ft_b", "bias")
)
P_PUSH = PAR_SLOTS["_size"][0]
I_QADR, I_DADR, I_ACT, I_EE, I_HS, I_FTS, I_FTA = (
    IX_SLOTS[k][0] for k in ("qadr", "dadr", "act", "ee_site", "human_site", "ft_site", "ft_adr")
)
I_OBJ, I_OQ, I_OD, I_LAG, I_LAMBDA, I_SENSOR, I_DOB = (
    IX_SLOTS[k][0]
    for k in ("obj_body", "obj_qadr", "obj_dadr", "lag", "lambda_law", "sensor", "dob")
)
I_AFFINE, I_FRIC, I_NPUSH, I_FB, I_PREV, I_CLIPS, I_CLIPN = (
    IX_SLOTS[k][0]
    for k in (
        "law_affine", "friction", "n_push", "fallback", "have_prev", "clipped_steps",
        "clipped_samples",
    )
)  # fmt: skip
I_PUSH = IX_SLOTS["_size"][0]


# ---------------------------------------------------------------------------- arm model


def arm_chain(model, joint_ids: list[int], frame_id: int) -> np.ndarray:
    """The serial chain of one arm from a pinocchio model, ``(NJ + 1, CHAIN_ROW)``.

    Rows 0..6 per joint: placement in the parent joint's frame (R row-major, p), link mass,
    centre of mass and rotational inertia about it (joint frame), armature; row 7: the ee
    frame's placement in the last joint's frame. The joints must be revolute about z
    (``JointModelRZ``), each the child of the previous one, the first a child of the universe.
    """
    if len(joint_ids) != NJ:
        raise ModelError(f"arm_chain needs {NJ} joints, got {len(joint_ids)}")
    out = np.zeros((NJ + 1, CHAIN_ROW))
    for k, j in enumerate(joint_ids):
        jm = model.joints[j]
        if jm.shortname() != "JointModelRZ":
            raise ModelError(f"joint {model.names[j]}: {jm.shortname()}, the kernel needs RZ")
        parent = joint_ids[k - 1] if k else 0
        if model.parents[j] != parent:
            raise ModelError(f"joint {model.names[j]} is not a child of joint {parent}")
        pl, inert = model.jointPlacements[j], model.inertias[j]
        out[k, 0:9] = pl.rotation.reshape(-1)
        out[k, 9:12] = pl.translation
        out[k, 12] = inert.mass
        out[k, 13:16] = inert.lever
        out[k, 16:25] = inert.inertia.reshape(-1)
        out[k, 25] = model.armature[jm.idx_v]
    fr = model.frames[frame_id]
    if fr.parentJoint != joint_ids[-1]:
        raise ModelError(f"frame {fr.name} is not on the arm's last joint")
    out[NJ, 0:9] = fr.placement.rotation.reshape(-1)
    out[NJ, 9:12] = fr.placement.translation
    return out


def cross(a, b, out):
    """out = a x b (3-vectors)."""
    x = a[1] * b[2] - a[2] * b[1]
    y = a[2] * b[0] - a[0] * b[2]
    z = a[0] * b[1] - a[1] * b[0]
    out[0] = x
    out[1] = y
    out[2] = z


def arm_dynamics(chain, q, v, gravity, jac, jdqd, pos, rot, mass_matrix, nle):
    """Kinematics and dynamics of one arm at (q, v) (module docstring).

    Writes: jac (6, 7) ee Jacobian, rows linear (of the ee origin) then angular, world axes;
    jdqd (6,) J_dot qd (classical acceleration at zero joint acceleration); pos (3,) and
    rot (3, 3) the ee pose; mass_matrix (7, 7) M(q); nle (7,) C(q, qd) qd + g(q) [N m].
    Scalar loops (no temporaries: the compiled version allocates almost nothing).
    """
    n = NJ
    # row 0: the base (world); row j + 1: joint j's frame, origin, axis, link velocity,
    # angular acceleration and origin acceleration (qdd = 0, no gravity)
    rw = np.zeros((n + 1, 3, 3))
    pw = np.zeros((n + 1, 3))
    zw = np.zeros((n + 1, 3))
    om = np.zeros((n + 1, 3))
    al = np.zeros((n + 1, 3))
    ac = np.zeros((n + 1, 3))
    rr = np.empty((3, 3))
    r = np.empty(3)
    t1 = np.empty(3)
    t2 = np.empty(3)
    t3 = np.empty(3)
    for i in range(3):
        rw[0, i, i] = 1.0
    for j in range(n):
        b, c = j, j + 1  # parent row, this row
        for i in range(3):
            for k in range(3):
                rr[i, k] = (
                    rw[b, i, 0] * chain[j, 3 * 0 + k]
                    + rw[b, i, 1] * chain[j, 3 * 1 + k]
                    + rw[b, i, 2] * chain[j, 3 * 2 + k]
                )
        cq, sq = math.cos(q[j]), math.sin(q[j])
        for i in range(3):
            rw[c, i, 0] = cq * rr[i, 0] + sq * rr[i, 1]
            rw[c, i, 1] = -sq * rr[i, 0] + cq * rr[i, 1]
            rw[c, i, 2] = rr[i, 2]
            zw[c, i] = rr[i, 2]
            pw[c, i] = pw[b, i] + (
                rw[b, i, 0] * chain[j, 9] + rw[b, i, 1] * chain[j, 10] + rw[b, i, 2] * chain[j, 11]
            )
            r[i] = pw[c, i] - pw[b, i]
        # a_j = a_parent + alpha_parent x r + w_parent x (w_parent x r)
        cross(al[b], r, t1)
        cross(om[b], r, t2)
        cross(om[b], t2, t3)
        # w_j = w_parent + z_j qd_j; alpha_j = alpha_parent + (w_parent x z_j) qd_j
        cross(om[b], zw[c], t2)
        for i in range(3):
            ac[c, i] = ac[b, i] + t1[i] + t3[i]
            om[c, i] = om[b, i] + zw[c, i] * v[j]
            al[c, i] = al[b, i] + t2[i] * v[j]
    e = n  # the last joint's row
    for i in range(3):
        for k in range(3):
            rot[i, k] = (
                rw[e, i, 0] * chain[n, k]
                + rw[e, i, 1] * chain[n, 3 + k]
                + rw[e, i, 2] * chain[n, 6 + k]
            )
        pos[i] = pw[e, i] + (
            rw[e, i, 0] * chain[n, 9] + rw[e, i, 1] * chain[n, 10] + rw[e, i, 2] * chain[n, 11]
        )
        r[i] = pos[i] - pw[e, i]
    cross(al[e], r, t1)
    cross(om[e], r, t2)
    cross(om[e], t2, t3)
    for i in range(3):
        jdqd[i] = ac[e, i] + t1[i] + t3[i]
        jdqd[3 + i] = al[e, i]
    for j in range(n):
        for i in range(3):
            r[i] = pos[i] - pw[j + 1, i]
        cross(zw[j + 1], r, t1)
        for i in range(3):
            jac[i, j] = t1[i]
            jac[3 + i, j] = zw[j + 1, i]
    # links, last to first: centre of mass, inertia in world axes, Newton-Euler with gravity as
    # a base acceleration -g, and M += m Jc^T Jc + Jw^T I Jw over the joints that move the link
    force = np.zeros(3)
    moment = np.zeros(3)  # the subtree's moment about the origin of the current joint
    cw = np.empty(3)
    acc = np.empty(3)
    f_link = np.empty(3)
    n_link = np.empty(3)
    ri = np.empty((3, 3))
    inertia = np.empty((3, 3))
    iz = np.empty(3)
    jc = np.empty((3, n))
    mass_matrix[:, :] = 0.0
    for j in range(n - 1, -1, -1):
        c = j + 1
        m = chain[j, 12]
        for i in range(3):
            cw[i] = (
                rw[c, i, 0] * chain[j, 13] + rw[c, i, 1] * chain[j, 14] + rw[c, i, 2] * chain[j, 15]
            )
        for i in range(3):
            for k in range(3):
                ri[i, k] = (
                    rw[c, i, 0] * chain[j, 16 + k]
                    + rw[c, i, 1] * chain[j, 19 + k]
                    + rw[c, i, 2] * chain[j, 22 + k]
                )
        for i in range(3):
            for k in range(3):
                inertia[i, k] = (
                    ri[i, 0] * rw[c, k, 0] + ri[i, 1] * rw[c, k, 1] + ri[i, 2] * rw[c, k, 2]
                )
        cross(al[c], cw, t1)
        cross(om[c], cw, t2)
        cross(om[c], t2, t3)
        for i in range(3):
            acc[i] = ac[c, i] - gravity[i] + t1[i] + t3[i]
            f_link[i] = m * acc[i]
            t2[i] = inertia[i, 0] * om[c, 0] + inertia[i, 1] * om[c, 1] + inertia[i, 2] * om[c, 2]
        cross(om[c], t2, t1)
        cross(cw, f_link, t3)
        for i in range(3):
            n_link[i] = (
                (inertia[i, 0] * al[c, 0] + inertia[i, 1] * al[c, 1] + inertia[i, 2] * al[c, 2])
                + t1[i]
                + t3[i]
            )
        # moment about p_j: the link's own + the child subtree's moved from p_child
        if j < n - 1:
            for i in range(3):
                r[i] = pw[c + 1, i] - pw[c, i]
            cross(r, force, t1)
            for i in range(3):
                moment[i] += t1[i]
        for i in range(3):
            moment[i] += n_link[i]
            force[i] += f_link[i]
        nle[j] = zw[c, 0] * moment[0] + zw[c, 1] * moment[1] + zw[c, 2] * moment[2]
        for k in range(j + 1):
            for i in range(3):
                r[i] = pw[c, i] + cw[i] - pw[k + 1, i]
            cross(zw[k + 1], r, t1)
            for i in range(3):
                jc[i, k] = t1[i]
        for k in range(j + 1):
            for i in range(3):
                iz[i] = (
                    inertia[i, 0] * zw[k + 1, 0]
                    + inertia[i, 1] * zw[k + 1, 1]
                    + inertia[i, 2] * zw[k + 1, 2]
                )
            for l_ in range(k, j + 1):
                val = m * (jc[0, k] * jc[0, l_] + jc[1, k] * jc[1, l_] + jc[2, k] * jc[2, l_])
                val += zw[l_ + 1, 0] * iz[0] + zw[l_ + 1, 1] * iz[1] + zw[l_ + 1, 2] * iz[2]
                mass_matrix[k, l_] += val
    for k in range(n):
        mass_matrix[k, k] += chain[k, 25]
        for l_ in range(k + 1, n):
            mass_matrix[l_, k] = mass_matrix[k, l_]


def log3(r, out):
    """out = log(R), the rotation vector of the rotation matrix R (3, 3) [rad].

    ``theta = acos((tr R - 1) / 2)``, ``log R = theta / (2 sin theta) vee(R - R^T)`` (with
    ``theta / sin theta ~ 1 + theta^2 / 6`` below 1e-4); within 1e-2 of pi, where that is
    ill-conditioned, ``|w_i| = theta sqrt((R_ii - cos theta) / (1 - cos theta))`` with the
    signs of vee(R - R^T) (the form pinocchio's ``log3`` uses).
    """
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    c = min(1.0, max(-1.0, 0.5 * (tr - 1.0)))
    theta = math.acos(c)
    if theta < math.pi - 1e-2:
        t = theta / math.sin(theta) if theta > 1e-4 else 1.0 + theta * theta / 6.0
        out[0] = 0.5 * t * (r[2, 1] - r[1, 2])
        out[1] = 0.5 * t * (r[0, 2] - r[2, 0])
        out[2] = 0.5 * t * (r[1, 0] - r[0, 1])
    else:
        beta = theta * theta / (1.0 - c)
        skew = (r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1])
        for i in range(3):
            w2 = (r[i, i] - c) * beta
            mag = math.sqrt(w2) if w2 > 0.0 else 0.0
            out[i] = mag if skew[i] > 0.0 else -mag


# ---------------------------------------------------------------------------- control laws


def matvec(a, v):
    """``a @ v``. The compiled set runs :func:`_matvec_loop` in its place: numba's BLAS call
    costs about 1 us on these small matrices."""
    return a @ v


def matmul(a, b):
    """``a @ b`` (see :func:`matvec`)."""
    return a @ b


def solve(a, b):
    """``np.linalg.solve(a, b)`` for a vector b (see :func:`matvec`)."""
    return np.linalg.solve(a, b)


def arm_torque(
    lambda_law, jac, jm, lam_inv, u, jdqd, q, v, bias, q_rest, kn, dn, mass, dv, tc, vs, friction,
    out,
):  # fmt: skip
    """The torque law of one arm (:mod:`ergotasks.control.torque`), into ``out`` (n,) [N m].

    Args:
        lambda_law: True for ``"lambda"``, False for ``"paper"``.
        jac: J (6, n). jm: J M^-1 (6, n). lam_inv: Lambda^-1 = J M^-1 J^T (6, 6).
        u, jdqd: Command and J_dot qd (6,) [m/s^2, rad/s^2].
        q, v, bias: (n,) [rad, rad/s, N m] (bias = C(q, qd) qd + g).
        q_rest (n,), kn, dn: Null-space posture task. mass (6,): the paper law's m.
        dv, tc (n,), vs: Friction compensation (used if ``friction``).
    """
    tau0 = kn * (q_rest - q) - dn * v
    jm_tau0 = matvec(jm, tau0)
    if lambda_law:
        force = solve(lam_inv, (u - jdqd) - jm_tau0)
    else:
        force = mass * u - solve(lam_inv, jm_tau0)
    out[:] = matvec(jac.T, force) + tau0 + bias
    if friction:
        out += dv * v + tc * np.tanh(v / vs)


def hand_forces(pos, vel, target, target_vel, share, weight, stiffness, damping, out):
    """Human hand forces on the object, (2, 3) [N] (:class:`ergotasks.sim.HumanHands`):
    ``F_i = K (p*_i - p_i) + D (v*_i - v_i) + (s W / 2) z``."""
    out[:, :] = stiffness * (target - pos) + damping * (target_vel - vel)
    out[:, 2] += 0.5 * share * weight


def wrist_wrench(site_xmat, sensordata, ft_site, ft_adr, hand_weight, ft_a, ft_b, out):
    """External wrench on each hand at its TCP, world axes, (2, 6) [N, N m], from the wrist
    sensors with static tool compensation (:meth:`ergotasks.sim.CoCarryScene.wrist_wrenches`):
    in the site frame ``ext = A raw + B R^T w_hand``, then rotated to world axes."""
    raw = np.empty(6)
    for a in range(2):
        rot = site_xmat[ft_site[a]].reshape((3, 3))
        for k in range(6):
            raw[k] = sensordata[ft_adr[6 * a + k]]
        w_loc = matvec(rot.T, hand_weight[a])
        ext = matvec(ft_a[a], raw) + matvec(ft_b[a], w_loc)
        out[a, 0:3] = matvec(rot, ext[0:3])
        out[a, 3:6] = matvec(rot, ext[3:6])


# ---------------------------------------------------------------------------- the servo step


def servo_pre(i, qpos, qvel, sensordata, site_xpos, site_xmat, xipos, ix, par, chain, tab, rec, ws):
    """First half of servo step ``i``: records of the true state, the measurement (noise,
    delay), the arms' model at it, the state X = [e, e_dot], Lambda^-1, the nominal wrench,
    f_e and the disturbance observer (:mod:`ergotasks.sim.cocarry`). Returns the largest
    position error component [m] (NaN if one is); ``ws`` ``finite`` is 1.0 if X and the
    measured wrench are finite, else 0.0."""
    for a in range(2):
        s = ix[I_EE + a]
        for k in range(3):
            rec[i, R_POS + 3 * a + k] = site_xpos[s, k]
        for k in range(9):
            rec[i, R_ROT + 9 * a + k] = site_xmat[s, k]
    for k in range(14):
        rec[i, R_Q + k] = qpos[ix[I_QADR + k]]
        rec[i, R_V + k] = qvel[ix[I_DADR + k]]
    wraw = ws[W_WRAW : W_WRAW + 12].reshape((2, 6))
    if ix[I_SENSOR]:
        wrist_wrench(
            site_xmat,
            sensordata,
            ix[I_FTS : I_FTS + 2],
            ix[I_FTA : I_FTA + 12],
            par[P_HW : P_HW + 6].reshape((2, 3)),
            par[P_FTA : P_FTA + 72].reshape((2, 6, 6)),
            par[P_FTB : P_FTB + 36].reshape((2, 6, 3)),
            wraw,
        )
    for k in range(12):
        rec[i, R_WN + k] = (ws[W_WRAW + k] + par[P_BIAS + k]) + tab[i, T_NOISE + k]
    # the measurement: the sample lag steps ago (the first one until there is one that old)
    lag = ix[I_LAG]
    j = i - lag if i >= lag else 0
    q = ws[W_Q : W_Q + 14]
    v = ws[W_V : W_V + 14]
    wrench = ws[W_WR : W_WR + 12].reshape((2, 6))
    q[:] = rec[j, R_Q : R_Q + 14]
    v[:] = rec[j, R_V : R_V + 14]
    for k in range(12):
        ws[W_WR + k] = rec[j, R_WN + k]
        rec[i, R_W + k] = ws[W_WR + k]
    x = ws[W_X : W_X + 24].reshape((2, 12))
    jac = ws[W_JAC : W_JAC + 84].reshape((2, 6, 7))
    mm = ws[W_M : W_M + 98].reshape((2, 7, 7))
    minv = ws[W_MINV : W_MINV + 98].reshape((2, 7, 7))
    jm = ws[W_JM : W_JM + 84].reshape((2, 6, 7))
    lam_inv = ws[W_LI : W_LI + 72].reshape((2, 6, 6))
    jdqd = ws[W_JDQD : W_JDQD + 12].reshape((2, 6))
    nle = ws[W_NLE : W_NLE + 14]
    eep = ws[W_EEP : W_EEP + 6].reshape((2, 3))
    eer = ws[W_EER : W_EER + 18].reshape((2, 3, 3))
    grav = par[P_G : P_G + 3]
    rel = np.empty((3, 3))
    for a in range(2):
        qa = q[7 * a : 7 * a + 7]
        va = v[7 * a : 7 * a + 7]
        arm_dynamics(chain[a], qa, va, grav, jac[a], jdqd[a], eep[a], eer[a], mm[a],
                     nle[7 * a : 7 * a + 7])  # fmt: skip
        minv[a] = inv(mm[a])
        jm[a] = matmul(jac[a], minv[a])
        lam_inv[a] = matmul(jm[a], jac[a].T)
        for k in range(3):
            x[a, k] = eep[a, k] - tab[i, T_RPOS + 3 * a + k]
        rel[:, :] = matmul(eer[a], tab[i, T_RROT + 9 * a : T_RROT + 9 * a + 9].reshape((3, 3)))
        log3(rel, x[a, 3:6])
        x[a, 6:12] = matvec(jac[a], va) - tab[i, T_RVEL + 6 * a : T_RVEL + 6 * a + 6]
    # nominal robot share of the weight at the box centre, per hand (desired wrench):
    # (c - p_ee) x (0, 0, f_z) = f_z (l_y, -l_x, 0)
    nominal = ws[W_NOM : W_NOM + 12].reshape((2, 6))
    ob = ix[I_OBJ]
    fz = par[P_FNOM + 2]
    for a in range(2):
        for k in range(3):
            nominal[a, k] = par[P_FNOM + k]
        nominal[a, 3] = fz * (xipos[ob, 1] - rec[i, R_POS + 3 * a + 1])
        nominal[a, 4] = -fz * (xipos[ob, 0] - rec[i, R_POS + 3 * a + 0])
        nominal[a, 5] = 0.0
    # f_e = Lambda^-1 F (lambda law), then the disturbance observer:
    # d = a_meas - u_then - Lambda^-1 F_then, low-pass filtered, added to f_e
    f_acc = ws[W_FACC : W_FACC + 12].reshape((2, 6))
    if ix[I_LAMBDA]:
        for a in range(2):
            f_acc[a] = matvec(lam_inv[a], wrench[a])
    if ix[I_DOB]:
        dt = par[P_DT]
        gain = par[P_DOBG]
        ju = i - 1 - lag if i >= lag else -1  # u_sent: the command lag steps before the last
        for a in range(2):
            for k in range(6):
                v_ee = x[a, 6 + k] + tab[i, T_RVEL + 6 * a + k]
                c = 6 * a + k
                if ix[I_PREV]:
                    u_then = rec[ju, R_U + c] if ju >= 0 else 0.0
                    d_raw = (v_ee - ws[W_PV + c]) / dt - u_then - ws[W_PF + c]
                    ws[W_DHAT + c] += gain * (d_raw - ws[W_DHAT + c])
                ws[W_PV + c] = v_ee
                ws[W_PF + c] = f_acc[a, k]
                f_acc[a, k] = f_acc[a, k] + ws[W_DHAT + c]
        ix[I_PREV] = 1
    err = 0.0
    for a in range(2):
        for k in range(3):
            e = abs(x[a, k])
            if e > err or e != e:  # NaN stays
                err = e
    ws[W_ERR] = err
    finite = 1.0
    for k in range(24):
        if not math.isfinite(ws[W_X + k]):
            finite = 0.0
    for k in range(12):
        if not math.isfinite(ws[W_WR + k]):
            finite = 0.0
    ws[W_FIN] = finite
    return err


def servo_post(i, qpos, qvel, site_xpos, xipos, xmat, xfrc, ctrl, ix, par, law, gain, tab, rec, ws):
    """Second half of servo step ``i``: the impedance law (``u*(X) = H [1, a_ref, f_e, F / m,
    F_d / m] - G X``, the MPIC's affine servo law; or ``u_law`` as written by the caller),
    ``u = clip(clip(u*) + delta)``, the torque law and its clip, the human hands, the pushes and
    the records (:mod:`ergotasks.sim.cocarry`)."""
    x = ws[W_X : W_X + 24]
    wrench = ws[W_WR : W_WR + 12]
    u_law = ws[W_ULAW : W_ULAW + 12]
    if ix[I_AFFINE]:
        ctx = ws[W_CTX : W_CTX + 49]
        ctx[0] = 1.0
        for k in range(12):
            w_m = wrench[k] * par[P_IMASS + k]
            ctx[1 + k] = tab[i, T_RACC + k]
            ctx[13 + k] = ws[W_FACC + k] if ix[I_LAMBDA] else w_m
            ctx[25 + k] = w_m
            ctx[37 + k] = ws[W_NOM + k] * par[P_IMASS + k]
        u_law[:] = matvec(law, ctx) - matvec(gain, x)
    u = np.empty(12)
    for k in range(12):
        lim = par[P_ULIM + k]
        uk = min(max(u_law[k], -lim), lim) + ws[W_DELTA + k]
        uk = min(max(uk, -lim), lim)
        u[k] = uk
        rec[i, R_U + k] = uk
    rec[i, R_FB] = float(ix[I_FB])
    jac = ws[W_JAC : W_JAC + 84].reshape((2, 6, 7))
    jm = ws[W_JM : W_JM + 84].reshape((2, 6, 7))
    lam_inv = ws[W_LI : W_LI + 72].reshape((2, 6, 6))
    tau = np.empty(14)
    for a in range(2):
        j0 = 7 * a
        arm_torque(
            ix[I_LAMBDA], jac[a], jm[a], lam_inv[a], u[6 * a : 6 * a + 6],
            ws[W_JDQD + 6 * a : W_JDQD + 6 * a + 6], ws[W_Q + j0 : W_Q + j0 + 7],
            ws[W_V + j0 : W_V + j0 + 7], ws[W_NLE + j0 : W_NLE + j0 + 7],
            par[P_QREST + j0 : P_QREST + j0 + 7], par[P_KN], par[P_DN],
            par[P_MASS + 6 * a : P_MASS + 6 * a + 6], par[P_DV + j0 : P_DV + j0 + 7],
            par[P_TC + j0 : P_TC + j0 + 7], par[P_VS], ix[I_FRIC], tau[j0 : j0 + 7],
        )  # fmt: skip
    over = 0
    for k in range(14):
        rec[i, R_CMD + k] = tau[k]
        lim = par[P_TMAX + k]
        if abs(tau[k]) > lim:
            over += 1
            tau[k] = min(max(tau[k], -lim), lim)
        rec[i, R_TAU + k] = tau[k]
        ctrl[ix[I_ACT + k]] = tau[k]
    if over:
        ix[I_CLIPS] += 1
        ix[I_CLIPN] += over
    # human hands: the hand points (positions of the last forward pass) and their velocity
    # v = v_o + omega x (p - c) from the object's free joint (omega in world axes)
    ob = ix[I_OBJ]
    od = ix[I_OD]
    pos = np.empty((2, 3))
    vel = np.empty((2, 3))
    arm = np.empty((2, 3))
    omega = matvec(xmat[ob].reshape((3, 3)), qvel[od + 3 : od + 6])
    for a in range(2):
        pos[a] = site_xpos[ix[I_HS + a]]
        arm[a] = pos[a] - xipos[ob]
        cross(omega, arm[a], vel[a])
        vel[a] += qvel[od : od + 3]
    hf = np.empty((2, 3))
    share = tab[i, T_SHARE]
    hand_forces(
        pos, vel, tab[i, T_HTGT : T_HTGT + 6].reshape((2, 3)),
        tab[i, T_HVEL : T_HVEL + 6].reshape((2, 3)), share, par[P_WEIGHT], par[P_HK],
        par[P_HD], hf,
    )  # fmt: skip
    for k in range(6):
        rec[i, R_HF + k] = hf[k // 3, k % 3]
    rec[i, R_SHARE] = share
    n_push = ix[I_NPUSH]
    if n_push:
        xfrc[:, :] = 0.0
    m0 = np.empty(3)
    m1 = np.empty(3)
    cross(arm[0], hf[0], m0)
    cross(arm[1], hf[1], m1)
    for k in range(3):
        xfrc[ob, k] = hf[0, k] + hf[1, k]
        xfrc[ob, 3 + k] = m0[k] + m1[k]
    for p in range(n_push):
        if tab[i, T_PUSH + p] != 0.0:
            for k in range(6):
                xfrc[ix[I_PUSH + p], k] += par[P_PUSH + 6 * p + k]
    oq = ix[I_OQ]
    for k in range(7):
        rec[i, R_OBJQ + k] = qpos[oq + k]


def servo_step(
    i, qpos, qvel, sensordata, site_xpos, site_xmat, xipos, xmat, xfrc, ctrl, ix, par, chain,
    law, gain, tab, rec, ws,
):  # fmt: skip
    """A whole servo step between MPIC ticks: :func:`servo_pre` then :func:`servo_post`."""
    err = servo_pre(i, qpos, qvel, sensordata, site_xpos, site_xmat, xipos, ix, par, chain, tab,
                    rec, ws)  # fmt: skip
    servo_post(i, qpos, qvel, site_xpos, xipos, xmat, xfrc, ctrl, ix, par, law, gain, tab, rec, ws)
    return err


# ---------------------------------------------------------------------------- the two sets

_NAMES = (
    "cross", "arm_dynamics", "log3", "arm_torque", "hand_forces", "wrist_wrench",
    "servo_pre", "servo_post", "servo_step",
)  # fmt: skip

#: The kernel functions as written: plain Python and numpy (the fallback).
PLAIN = types.SimpleNamespace(**{name: globals()[name] for name in _NAMES}, name="python")

_COMPILED: types.SimpleNamespace | None = None


def _matvec_loop(a, v):
    """``a @ v`` as loops (the compiled set's :func:`ergotasks.control.torque.matvec`)."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        acc = 0.0
        for k in range(a.shape[1]):
            acc += a[i, k] * v[k]
        out[i] = acc
    return out


def _matmul_loop(a, b):
    """``a @ b`` as loops (the compiled set's :func:`ergotasks.control.torque.matmul`)."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            acc = 0.0
            for k in range(a.shape[1]):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc
    return out


def _solve_loop(a, b):
    """``np.linalg.solve(a, b)`` by Gaussian elimination with partial pivoting, as loops."""
    n = a.shape[0]
    m = a.copy()
    x = b.copy()
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(m[i, k]) > abs(m[p, k]):
                p = i
        if p != k:
            for j in range(n):
                m[k, j], m[p, j] = m[p, j], m[k, j]
            x[k], x[p] = x[p], x[k]
        for i in range(k + 1, n):
            f = m[i, k] / m[k, k]
            for j in range(k + 1, n):
                m[i, j] -= f * m[k, j]
            x[i] -= f * x[k]
    for k in range(n - 1, -1, -1):
        acc = x[k]
        for j in range(k + 1, n):
            acc -= m[k, j] * x[j]
        x[k] = acc / m[k, k]
    return x


def _inv_loop(a):
    """``np.linalg.inv(a)`` by Gauss-Jordan elimination with partial pivoting, as loops."""
    n = a.shape[0]
    m = a.copy()
    out = np.eye(n)
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(m[i, k]) > abs(m[p, k]):
                p = i
        if p != k:
            for j in range(n):
                m[k, j], m[p, j] = m[p, j], m[k, j]
                out[k, j], out[p, j] = out[p, j], out[k, j]
        d = 1.0 / m[k, k]
        for j in range(n):
            m[k, j] *= d
            out[k, j] *= d
        for i in range(n):
            if i != k:
                f = m[i, k]
                if f != 0.0:
                    for j in range(n):
                        m[i, j] -= f * m[k, j]
                        out[i, j] -= f * out[k, j]
    return out


def inv(a):
    """``np.linalg.inv(a)`` (the compiled set runs :func:`_inv_loop`)."""
    return np.linalg.inv(a)


#: The loop versions the compiled set runs in place of numpy's small dense operations.
_LOOPS = {"matvec": _matvec_loop, "matmul": _matmul_loop, "solve": _solve_loop, "inv": _inv_loop}


def numba_available() -> bool:
    """True if numba imports and ``ERGOTASKS_NO_NUMBA`` is not set (to anything but 0)."""
    if os.environ.get("ERGOTASKS_NO_NUMBA", "0") not in ("", "0"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def cache_ready() -> bool:
    """Whether numba's cache holds an index for every kernel function at its current line
    (next to this file, or under ``NUMBA_CACHE_DIR``): False means the next
    :func:`compiled` call compiles (about 50 s of CPU). A heuristic for messages only: numba
    itself decides whether an entry is stale."""
    roots = [Path(__file__).parent / "__pycache__"]
    if os.environ.get("NUMBA_CACHE_DIR"):
        roots.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    found = {p.name for root in roots if root.is_dir() for p in root.rglob("kernel.*.nbi")}
    funcs = [globals()[n] for n in _NAMES] + list(_LOOPS.values())
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    return all(f"kernel.{f.__name__}-{f.__code__.co_firstlineno}.{tag}.nbi" in found for f in funcs)


def compiled() -> types.SimpleNamespace:
    """The kernel functions compiled by ``numba.njit(cache=True)`` (compiled at first call;
    each calls the compiled versions of the others)."""
    global _COMPILED
    if _COMPILED is None:
        import numba

        glb = dict(globals())
        divides = ("solve", "inv")  # numpy's error model: a zero pivot gives inf, not a raise
        funcs = {
            name: numba.njit(cache=True, **({"error_model": "numpy"} if name in divides else {}))(f)
            for name, f in _LOOPS.items()
        }
        for name in _NAMES:
            f = globals()[name]
            clone = types.FunctionType(f.__code__, glb, name, f.__defaults__, f.__closure__)
            clone.__doc__ = f.__doc__
            funcs[name] = numba.njit(cache=True, error_model="numpy")(clone)
        glb.update(funcs)
        _COMPILED = types.SimpleNamespace(**funcs, name="numba")
    return _COMPILED


def active() -> types.SimpleNamespace:
    """:func:`compiled` if :func:`numba_available`, else :data:`PLAIN`."""
    return compiled() if numba_available() else PLAIN
