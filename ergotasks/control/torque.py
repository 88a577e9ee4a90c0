"""Joint torques from the MPIC's Cartesian command (paper eq. control_torque), both arms.

Per arm (J the 6 x n ee Jacobian in world axes, rows linear then angular; M the arm's joint
inertia; tau_0 the null-space posture torque)::

    "lambda":  tau = J^T Lambda (u - J_dot qd - J M^-1 tau_0) + tau_0 + C(q, qd) qd + g(q)
    "paper":   tau = J^T (m u - Lambda J M^-1 tau_0) + tau_0 + C(q, qd) qd + g(q)

    Lambda = (J M^-1 J^T)^-1,   tau_0 = -K_n (q - q_rest) - D_n qd

plus, if given, the compensation of a nominal joint friction model (an identified one, e.g.
Gaz et al. 2019 for the Panda), ``tau_f = D_v qd + tau_c tanh(qd / v_s)``: viscous and
Coulomb friction, the sign function smoothed over ``v_s`` so that the law stays continuous
(at rest it compensates nothing: static friction is left to the impedance).

u is the Cartesian acceleration command [m/s^2, rad/s^2] and m the MPIC's nominal mass. With
Lambda and the J_dot qd term the closed loop is exactly ``x_ddot = u + Lambda^-1 F_ext``: the
MPIC's interaction model ``e_ddot = u - a_ref + f_e`` with constant matrices, so nothing is
re-condensed (``shared/design/mpic.md``); the wrench's acceleration is then
``f_e = Lambda^-1 F_ext`` (:meth:`TorqueLaw.wrench_acceleration`). The posture torque acts in
the dynamically consistent null space (``N^T tau_0``, N^T = I - J^T Lambda J M^-1), so it does
not move the hands: that is the ``- J M^-1 tau_0`` inside the brackets. The paper's law
(README, NOTES.md restores the qd) omits Lambda: its model error varies with the posture.
Written for the two 7-DoF arms of CURI (left first); the caller supplies the dynamics terms
(from pinocchio or MuJoCo) so the law has no model of its own. The law of one arm is written
once, as :func:`ergotasks.sim.kernel.arm_torque` (the simulation's compiled servo kernel runs
it); :class:`TorqueLaw` calls it per arm.
"""

from __future__ import annotations

import numpy as np

from ergotasks.exceptions import InputError

__all__ = ["TORQUE_LAWS", "TorqueLaw"]

TORQUE_LAWS = ("lambda", "paper")


class TorqueLaw:
    """The torque law of both arms (module docstring).

    Args:
        law: ``"lambda"`` or ``"paper"``.
        mass: MPIC nominal mass per arm and component, ``(2, 6)`` [kg, kg m^2] (paper law).
        q_rest: Posture of the null-space task, ``(2 n,)`` [rad].
        nullspace_stiffness: K_n [N m/rad]. nullspace_damping: D_n [N m s/rad].
        friction_viscous: D_v per joint ``(2 n,)`` [N m s/rad] or None.
        friction_coulomb: tau_c per joint ``(2 n,)`` [N m] or None.
        friction_velocity: v_s [rad/s] of the smoothed sign.
    """

    def __init__(
        self,
        law: str,
        mass: np.ndarray,
        q_rest: np.ndarray,
        nullspace_stiffness: float = 5.0,
        nullspace_damping: float = 2.0,
        friction_viscous: np.ndarray | None = None,
        friction_coulomb: np.ndarray | None = None,
        friction_velocity: float = 0.01,
    ) -> None:
        if law not in TORQUE_LAWS:
            raise InputError(f"torque law {law!r}; valid: {TORQUE_LAWS}")
        self.law = law
        self.mass = np.asarray(mass, dtype=float).reshape(2, 6)
        self.q_rest = np.asarray(q_rest, dtype=float).reshape(-1)
        self.n = self.q_rest.size // 2
        self.kn = float(nullspace_stiffness)
        self.dn = float(nullspace_damping)
        zero = np.zeros(2 * self.n)
        self.dv = zero if friction_viscous is None else np.asarray(friction_viscous, float)
        self.tc = zero if friction_coulomb is None else np.asarray(friction_coulomb, float)
        if self.dv.shape != zero.shape or self.tc.shape != zero.shape:
            raise InputError(f"friction_viscous / friction_coulomb must have shape {zero.shape}")
        if not friction_velocity > 0:
            raise InputError(f"friction_velocity must be > 0 [rad/s], got {friction_velocity}")
        self.vs = float(friction_velocity)
        self._friction = bool(np.any(self.dv) or np.any(self.tc))
        self.lam_inv = np.empty((2, 6, 6))
        self._jac = np.empty((2, 6, self.n))
        self._jac_t = self._jac.transpose(0, 2, 1)  # a view
        self._jm = np.empty((2, 6, self.n))  # J M^-1

    def update(self, jacobian: np.ndarray, minv: np.ndarray) -> np.ndarray:
        """Set the arms' Jacobians ``(2, 6, n)`` and inverse joint inertias ``(2, n, n)``;
        returns Lambda^-1 = J M^-1 J^T, ``(2, 6, 6)``."""
        self._jac[:] = jacobian
        np.matmul(self._jac, minv, out=self._jm)
        np.matmul(self._jm, self._jac_t, out=self.lam_inv)
        return self.lam_inv

    def wrench_acceleration(self, wrench: np.ndarray) -> np.ndarray:
        """f_e = Lambda^-1 F per arm, ``(2, 6)`` [m/s^2, rad/s^2], for wrenches ``(2, 6)``."""
        return (self.lam_inv @ np.asarray(wrench)[..., None])[..., 0]

    def affine(
        self, jdot_qd: np.ndarray, q: np.ndarray, v: np.ndarray, bias: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The law as ``tau = T u + t_0`` at the current state (for joint constraints in the
        MPIC, :class:`ergotasks.control.MPCJointLimits`).

        Returns:
            T ``(2 n, 12)`` (block diagonal: ``J^T Lambda`` per arm, ``J^T diag(m)`` for the
            paper's law) and t_0 = :meth:`torque` at u = 0, ``(2 n,)`` [N m].
        """
        jt = self._jac.transpose(0, 2, 1)
        if self.law == "lambda":
            blocks = jt @ np.linalg.inv(self.lam_inv)
        else:
            blocks = jt * self.mass[:, None, :]
        t_map = np.zeros((2 * self.n, 12))
        for a in range(2):
            t_map[a * self.n : (a + 1) * self.n, 6 * a : 6 * a + 6] = blocks[a]
        return t_map, self.torque(np.zeros((2, 6)), jdot_qd, q, v, bias)

    def torque(
        self, u: np.ndarray, jdot_qd: np.ndarray, q: np.ndarray, v: np.ndarray, bias: np.ndarray
    ) -> np.ndarray:
        """Joint torques ``(2 n,)`` [N m].

        Args:
            u: Cartesian command ``(2, 6)`` [m/s^2, rad/s^2].
            jdot_qd: J_dot qd per arm ``(2, 6)`` (classical ee acceleration at zero joint
                acceleration) [m/s^2, rad/s^2].
            q, v: Joint positions [rad] and velocities [rad/s], ``(2 n,)``.
            bias: C(q, qd) qd + g(q), ``(2 n,)`` [N m].
        """
        from ergotasks.sim.kernel import arm_torque  # not at import: ergotasks.sim needs us

        n = self.n
        u = np.ascontiguousarray(u, dtype=float).reshape(2, 6)
        jdot_qd = np.ascontiguousarray(jdot_qd, dtype=float).reshape(2, 6)
        q, v, bias = (np.ascontiguousarray(a, dtype=float).reshape(-1) for a in (q, v, bias))
        tau = np.empty(2 * n)
        lam = self.law == "lambda"
        for a in range(2):
            s = slice(a * n, (a + 1) * n)
            arm_torque(
                lam, self._jac[a], self._jm[a], self.lam_inv[a], u[a], jdot_qd[a], q[s], v[s],
                bias[s], self.q_rest[s], self.kn, self.dn, self.mass[a], self.dv[s], self.tc[s],
                self.vs, self._friction, tau[s],
            )  # fmt: skip
        return tau
