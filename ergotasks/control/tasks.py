"""Tasks of the bimanual model-predictive impedance controller (paper eq. cost_function).

The paper's cost has four terms per prediction step k::

    ||w_k + K_I X~_k||^2_QI + ||v_k + C^T K_C C X~_k||^2_QC
        + ||s_k + F_e,k - K_F F~_k||^2_QF + ||u_k - w_k - v_k - s_k||^2_Qu

Each of the first three is a *task* (:class:`MPCTask`; :func:`paper_tasks` builds the paper's
list): it asks one part of the command (w, v or s) to equal an
affine function of the state, its *target* ``part*_k = offset_k - G X_k``:

* :class:`ImpedanceTask` (w): single-arm impedance, w* = a_ref - K_I X, with
  K_I = [K_p, K_d] the per-arm stiffness and damping (per unit mass) and a_ref the reference
  acceleration (feed-forward; the paper's error form leaves it implicit).
* :class:`CouplingTask` (v): dual-arm coupling, v* = -C^T K_C C X, with the collaborative
  matrix C = [I, -I] by default, so C X is the relative error e_l - e_r of the two hands and
  the term pulls the hands back to their reference hand-to-hand pose when one is disturbed.
* :class:`ForceTask` (s): direct force feedback, s* = -f_e + K_F (F_e - F_d) / m, with f_e the
  acceleration the measured external wrench F_e causes at the hand (the interaction model's
  disturbance; ``Lambda^-1 F_e`` on a robot with Cartesian inertia Lambda), F_d the desired
  wrench and m the apparent mass of the impedance (F~ = F_e - F_d). The first part cancels the
  wrench's effect, the second re-applies it through the impedance: at rest the hand then
  yields by ``e = K_F F~ / (m K_p)``, an apparent stiffness ``m K_p / K_F`` [N/m] whatever the
  arm's own inertia. K_F = 0 rejects the measured wrench (rigid), K_F = 1 is the impedance
  ``m e_ddot + m K_d e_dot + m K_p e = F~``.

The fourth term (weight Q_u, "the split") ties u to the sum of the parts. w, v, s appear only
in the cost, so they are eliminated in closed form (:func:`equivalent_weight`,
:func:`impedance_law`): for a fixed u, the minimum over (w, v, s) is ``||u - u*||^2_Qeq`` with::

    Qeq = (Q_I^-1 + Q_C^-1 + Q_F^-1 + Q_u^-1)^-1,  u* = w* + v* + s*

(``shared/design/mpic.md``). u* is the bimanual impedance law.

Layout (:class:`StackLayout`): both arms stacked, left first. Per arm the error has ``dim``
components (3: position [m]; 6: position [m] then rotation vector [rad]); the state of one arm is
``[e (dim), e_dot (dim)]``, the stacked state ``X = [X_left, X_right]`` has ``4 dim``
components and the stacked command ``u = [u_left, u_right]`` has ``2 dim``. Gains are per
unit mass: stiffness [1/s^2], damping [1/s]; commands are accelerations [m/s^2, rad/s^2].
Weights are positive per-component diagonals.

Adding a task. Subclass :class:`MPCTask` and give its constant gain G (:meth:`MPCTask.gain`,
``(n_u, n_x)``) and its offset over the horizon, either as any function of the
:class:`TaskContext` (:meth:`MPCTask.offset`) or as per-component coefficients of it
(:meth:`MPCTask.offset_coefficients`, :class:`OffsetCoefficients`); hand the list to
:class:`ergotasks.control.MPIC` (``tasks=``). The controller sums the targets (the impedance
law) and the weights (``Qeq``), so nothing else changes; the simulation's 1 kHz servo law is the
same sum (``examples/custom_mpc_task.py``). When every task gives coefficients, the MPIC folds
the offsets into its prediction matrices once, and a step on which no bound binds costs one
matrix-vector product (:mod:`ergotasks.control.mpic`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ergotasks.exceptions import InputError

__all__ = [
    "CouplingTask",
    "ForceTask",
    "ImpedanceTask",
    "MPCTask",
    "OffsetCoefficients",
    "StackLayout",
    "TaskContext",
    "arm_vector",
    "equivalent_weight",
    "impedance_law",
    "paper_tasks",
]

ARMS = ("left", "right")


def arm_vector(value, dim: int, name: str, positive: bool = False, nonneg: bool = False):
    """Broadcast a scalar, a ``(dim,)`` or a ``(2, dim)`` value to a ``(2, dim)`` array.

    Raises:
        InputError: wrong shape, non-finite entries (``inf`` is allowed only for bounds, which
            pass ``nonneg=True``), or a sign that ``positive``/``nonneg`` forbids.
    """
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full((2, dim), float(a))
    elif a.shape == (dim,):
        a = np.tile(a, (2, 1))
    elif a.shape != (2, dim):
        raise InputError(
            f"{name} has shape {a.shape}; expected a scalar, ({dim},) or (2, {dim}) "
            "(rows: left, right arm)"
        )
    if np.any(np.isnan(a)) or (not nonneg and not np.all(np.isfinite(a))):
        raise InputError(f"{name} must be finite, got {a.tolist()}")
    if positive and not np.all(a > 0):
        raise InputError(f"{name} must be > 0, got {a.tolist()}")
    if nonneg and not np.all(a >= 0):
        raise InputError(f"{name} must be >= 0, got {a.tolist()}")
    return a


@dataclass(frozen=True)
class StackLayout:
    """Index layout of the stacked two-arm state and command.

    Attributes:
        dim: Error components per arm, 3 (position) or 6 (position + rotation vector).
    """

    dim: int
    _se: np.ndarray = field(init=False, repr=False, compare=False)
    _sv: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.dim not in (3, 6):
            raise InputError(f"dim must be 3 (position) or 6 (pose), got {self.dim!r}")
        m = self.dim
        se = np.zeros((2 * m, 4 * m))
        sv = np.zeros((2 * m, 4 * m))
        for a in range(2):
            se[a * m : (a + 1) * m, 2 * a * m : 2 * a * m + m] = np.eye(m)
            sv[a * m : (a + 1) * m, 2 * a * m + m : 2 * (a + 1) * m] = np.eye(m)
        object.__setattr__(self, "_se", se)
        object.__setattr__(self, "_sv", sv)

    @property
    def n_u(self) -> int:
        """Stacked command size, 2 dim."""
        return 2 * self.dim

    @property
    def n_x(self) -> int:
        """Stacked state size, 4 dim."""
        return 4 * self.dim

    @property
    def select_error(self) -> np.ndarray:
        """S_e, shape ``(n_u, n_x)``: ``S_e X = [e_left, e_right]``."""
        return self._se

    @property
    def select_rate(self) -> np.ndarray:
        """S_v, shape ``(n_u, n_x)``: ``S_v X = [e_dot_left, e_dot_right]``."""
        return self._sv

    def stack_state(self, state) -> np.ndarray:
        """``(2, 2 dim)`` per-arm states ``[e, e_dot]`` -> stacked ``(4 dim,)``."""
        s = np.asarray(state, dtype=float)
        if s.shape != (2, 2 * self.dim):
            raise InputError(
                f"state has shape {s.shape}; expected (2, {2 * self.dim}): rows left/right, "
                f"columns [error ({self.dim}), error rate ({self.dim})]"
            )
        if not np.all(np.isfinite(s)):
            raise InputError(f"state must be finite, got {s.tolist()}")
        return s.reshape(-1)


class TaskContext(NamedTuple):
    """Time-varying inputs of the tasks over the horizon, each of shape ``(N, n_u)``.

    Attributes:
        acceleration_ref: Reference acceleration a_ref,k [m/s^2, rad/s^2].
        force: f_e,k, the acceleration the measured external wrench causes at the hands
            [m/s^2, rad/s^2] (interaction model ``e_ddot = u - a_ref + f_e``).
        desired_force: F_d,k / m, the desired external wrench per unit apparent mass
            [m/s^2, rad/s^2].
        wrench: F_e,k / m, the measured external wrench per unit apparent mass
            [m/s^2, rad/s^2]; ``None``: equal to ``force`` (a plant of inertia m).
    """

    acceleration_ref: np.ndarray
    force: np.ndarray
    desired_force: np.ndarray
    wrench: np.ndarray | None = None


class OffsetCoefficients(NamedTuple):
    """A task offset that is affine in the context, per component (each ``(n_u,)``)::

    offset_k = acceleration_ref * a_ref,k + force * f_e,k + desired_force * F_d,k / m
               + wrench * F_e,k / m + constant
    """

    acceleration_ref: np.ndarray
    force: np.ndarray
    desired_force: np.ndarray
    wrench: np.ndarray
    constant: np.ndarray

    def apply(self, context: TaskContext) -> np.ndarray:
        """The offset over the horizon, shape ``(N, n_u)``."""
        c = context
        w = c.force if c.wrench is None else c.wrench
        return (
            self.acceleration_ref * c.acceleration_ref
            + self.force * c.force
            + self.desired_force * c.desired_force
            + self.wrench * w
            + self.constant
        )


class MPCTask(ABC):
    """One term ``sum_k ||part_k - part*_k||^2_Q`` of the MPIC cost, ``part*_k = offset_k - G X_k``.

    (Not :class:`ergotasks.tasks.Task`, which is a task of the posture QP.)

    Subclasses give the constant gain G (:meth:`gain`) and the time-varying offset: either
    :meth:`offset_coefficients` (an affine offset; :meth:`offset` then follows from it) or
    :meth:`offset` itself. The weight Q is a positive diagonal, shape ``(2, dim)`` per arm.
    """

    name = "task"

    def __init__(self, layout: StackLayout, weight=1.0) -> None:
        self.layout = layout
        self.weight = arm_vector(weight, layout.dim, f"{self.name} weight", positive=True)

    @property
    def weight_vector(self) -> np.ndarray:
        """Stacked diagonal of Q, shape ``(n_u,)``."""
        return self.weight.reshape(-1)

    @abstractmethod
    def gain(self) -> np.ndarray:
        """G, shape ``(n_u, n_x)`` [1/s^2 on errors, 1/s on error rates]."""

    def offset_coefficients(self) -> OffsetCoefficients | None:
        """The offset as :class:`OffsetCoefficients` of the context, or None (default) when
        :meth:`offset` is some other function of it."""
        return None

    def offset(self, context: TaskContext) -> np.ndarray:
        """Offset of the target, shape ``(N, n_u)`` [m/s^2, rad/s^2]."""
        coef = self.offset_coefficients()
        if coef is None:
            raise NotImplementedError(
                f"{type(self).__name__} must define offset() or offset_coefficients()"
            )
        return coef.apply(context)

    def _coefficients(self, **nonzero) -> OffsetCoefficients:
        """:class:`OffsetCoefficients` with the given fields, the others zero."""
        zero = np.zeros(self.layout.n_u)
        return OffsetCoefficients(
            *(np.broadcast_to(nonzero.get(k, zero), zero.shape) for k in OffsetCoefficients._fields)
        )

    def target(self, states: np.ndarray, context: TaskContext) -> np.ndarray:
        """part*_k = offset_k - G X_k for states of shape ``(N, n_x)``; shape ``(N, n_u)``."""
        return self.offset(context) - np.asarray(states) @ self.gain().T

    def cost(self, part: np.ndarray, states: np.ndarray, context: TaskContext) -> float:
        """The task's cost term sum_k ||part_k - part*_k||^2_Q (paper eq. cost_function)."""
        r = np.asarray(part) - self.target(states, context)
        return float(np.sum(r * r * self.weight_vector))


class ImpedanceTask(MPCTask):
    """Single-arm impedance per arm: target w* = a_ref - K_p e - K_d e_dot.

    Args:
        layout: Stack layout.
        stiffness: K_p per unit mass [1/s^2], scalar, ``(dim,)`` or ``(2, dim)``, >= 0.
        damping: K_d per unit mass [1/s], same shapes, >= 0.
        weight: Q_I diagonal (> 0).
    """

    name = "impedance"

    def __init__(self, layout: StackLayout, stiffness, damping, weight=1.0) -> None:
        super().__init__(layout, weight)
        self.stiffness = arm_vector(stiffness, layout.dim, "stiffness", nonneg=True)
        self.damping = arm_vector(damping, layout.dim, "damping", nonneg=True)
        lay = layout
        self._gain = (
            self.stiffness.reshape(-1)[:, None] * lay.select_error
            + self.damping.reshape(-1)[:, None] * lay.select_rate
        )

    def gain(self) -> np.ndarray:
        return self._gain

    def offset_coefficients(self) -> OffsetCoefficients:
        return self._coefficients(acceleration_ref=1.0)


class CouplingTask(MPCTask):
    """Dual-arm coupling: target v* = -C^T (K_Cp C e + K_Cd C e_dot).

    With the default collaborative matrix C = [I, -I], C e = e_left - e_right is the error of
    the hand-to-hand pose; the term holds it when one arm is pushed.

    Args:
        layout: Stack layout.
        stiffness: K_Cp per unit mass [1/s^2], scalar or ``(r,)``, >= 0.
        damping: K_Cd per unit mass [1/s], scalar or ``(r,)``, >= 0.
        weight: Q_C diagonal (> 0).
        matrix: Collaborative matrix C, shape ``(r, 2 dim)``; default ``[I, -I]`` (r = dim).
    """

    name = "coupling"

    def __init__(self, layout: StackLayout, stiffness, damping, weight=1.0, matrix=None) -> None:
        super().__init__(layout, weight)
        m = layout.dim
        cm = np.hstack([np.eye(m), -np.eye(m)]) if matrix is None else np.array(matrix, float)
        if cm.ndim != 2 or cm.shape[1] != 2 * m or not np.all(np.isfinite(cm)):
            raise InputError(
                f"collaborative matrix has shape {cm.shape}; expected finite (r, {2 * m})"
            )
        r = cm.shape[0]
        self.matrix = cm
        self.stiffness = self._vec(stiffness, r, "coupling stiffness")
        self.damping = self._vec(damping, r, "coupling damping")
        gp = cm.T @ (self.stiffness[:, None] * cm)
        gd = cm.T @ (self.damping[:, None] * cm)
        self._gain = gp @ layout.select_error + gd @ layout.select_rate

    @staticmethod
    def _vec(value, r: int, name: str) -> np.ndarray:
        a = np.asarray(value, dtype=float)
        a = np.full(r, float(a)) if a.ndim == 0 else a
        if a.shape != (r,) or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise InputError(f"{name} must be a scalar or ({r},) of finite values >= 0, got {a}")
        return a

    def gain(self) -> np.ndarray:
        return self._gain

    def offset_coefficients(self) -> OffsetCoefficients:
        return self._coefficients()


class ForceTask(MPCTask):
    """Direct force feedback: target s* = -f_e + K_F (F_e - F_d) / m (module docstring).

    Args:
        layout: Stack layout.
        gain: K_F (dimensionless), scalar, ``(dim,)`` or ``(2, dim)``. 0 rejects the measured
            wrench (rigid), 1 makes the hand an impedance of apparent mass m, stiffness
            m K_p and damping m K_d to it.
        weight: Q_F diagonal (> 0).
    """

    name = "force"

    def __init__(self, layout: StackLayout, gain=0.0, weight=1.0) -> None:
        super().__init__(layout, weight)
        self.force_gain = arm_vector(gain, layout.dim, "force gain")
        self._kf = self.force_gain.reshape(-1)
        self._zero = np.zeros((layout.n_u, layout.n_x))

    def gain(self) -> np.ndarray:
        return self._zero

    def offset_coefficients(self) -> OffsetCoefficients:
        return self._coefficients(force=-1.0, wrench=self._kf, desired_force=-self._kf)


def equivalent_weight(tasks, split_weight) -> np.ndarray:
    """Qeq = (sum_i Q_i^-1 + Q_u^-1)^-1 of the eliminated cost, stacked diagonal ``(n_u,)``.

    Args:
        tasks: The tasks (each with a positive diagonal weight).
        split_weight: Q_u, positive, ``(n_u,)``.
    """
    inv = 1.0 / np.asarray(split_weight, dtype=float)
    for t in tasks:
        inv = inv + 1.0 / t.weight_vector
    return 1.0 / inv


def impedance_law(tasks, states: np.ndarray, context: TaskContext) -> np.ndarray:
    """u*_k = sum of the task targets (offset_k - G X_k), shape ``(N, n_u)``.

    The minimiser of the eliminated cost for given states: the bimanual impedance law
    u* = a_ref - (K_I + C^T K_C C) X - f_e + K_F (F_e - F_d) / m for the paper's tasks.
    """
    return sum(t.target(states, context) for t in tasks)


def paper_tasks(params) -> list[MPCTask]:
    """The paper's cost (eq. cost_function) as a task list, from :class:`MPICParams` fields.

    Impedance (``stiffness``, ``damping``, ``weight_impedance``), then, if enabled, coupling
    (``coupling_stiffness``, ``coupling_damping``, ``weight_coupling``,
    ``collaborative_matrix``) and force feedback (``force_gain``, ``weight_force``). The split
    weight Q_u is ``params.weight_split``.
    """
    p = params
    lay = StackLayout(p.dim)
    tasks: list[MPCTask] = [ImpedanceTask(lay, p.stiffness, p.damping, p.weight_impedance)]
    if p.coupling:
        tasks.append(
            CouplingTask(
                lay,
                p.coupling_stiffness,
                p.coupling_damping,
                p.weight_coupling,
                p.collaborative_matrix,
            )
        )
    if p.force_feedback:
        tasks.append(ForceTask(lay, p.force_gain, p.weight_force))
    return tasks
