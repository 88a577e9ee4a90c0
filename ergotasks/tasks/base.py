"""The task and constraint interfaces of the posture problem.

A :class:`Task` has an error e(q), its Jacobian J(q) = de/dq (k, nv) and a weight w; its cost
is ``w ||e(q)||^2``, its gradient ``2 w J^T e``; around q its Gauss-Newton model is
``w ||e + J dq||^2 = dq^T H dq / 2 + c^T dq + const`` with H = 2 w J^T J, c = 2 w J^T e.

A :class:`Constraint` is a set of inequalities g(q) <= 0 given by their linearisation at q,
``A dq <= b`` with ``A = dg/dq`` (k, nv) and ``b = -g(q)``; its violation is
``max(0, max_i g_i(q))``.

nv is the state's variable count (:attr:`PostureState.nv`). Every back end (placo, mink,
scipy) consumes these errors, Jacobians and half-spaces. Optional methods let a back end do
better where a task or constraint offers it; each has a generic fallback here:

* :meth:`Task.gauss_newton_rows`: rows (A, r) with ``||r + A dq||^2`` the model above;
* :meth:`Task.curvature_rows`: rows R with ``||R dq||^2`` the part of the second-order
  model that Gauss-Newton drops (none by default);
* :meth:`Task.epigraph_rows`: a task that is a max of affine models (cost
  ``w max_i (v_i + g_i dq)^2``) gives v, g so that a back end can add an epigraph variable
  (None by default: the task is a least-squares one);
* :meth:`Task.epigraph_pieces`: more pieces, exact on a trust-region box;
* :meth:`Task.epigraph_kinks`: convex kinks of those pieces near q (none by default);
* :meth:`Task.joint_target`: a task ``q - q_ref`` (J = I) gives q_ref for a native joint-space
  task (None by default);
* :meth:`Constraint.bounds`: a box ``lower <= q <= upper`` gives its bounds for native
  joint limits (None by default).
"""

from __future__ import annotations

import abc
import math
from typing import NamedTuple

import numpy as np

from ergotasks.exceptions import InputError
from ergotasks.posture.state import PostureState


class Objective(NamedTuple):
    """Quadratic QP term ``dq^T H dq / 2 + c^T dq``."""

    H: np.ndarray
    c: np.ndarray

    def value(self, dq: np.ndarray) -> float:
        """Value of the quadratic at ``dq``."""
        return float(0.5 * dq @ self.H @ dq + self.c @ dq)


def check_weight(weight: float, name: str) -> float:
    """A finite number >= 0 as float (ints accepted, never kept as int; bools refused)."""
    if type(weight) is float and 0.0 <= weight < math.inf:  # the common case, first
        return weight
    if isinstance(weight, bool):
        raise InputError(f"{name} must be a number, got {weight!r}")
    try:
        w = float(weight)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {weight!r}") from None
    if not np.isfinite(w) or w < 0:
        raise InputError(f"{name} must be finite and >= 0, got {weight!r}")
    return w


class Task(abc.ABC):
    """A least-squares task on the state's variables q (nv,) (the arm joints [q_l; q_r])."""

    name = "task"

    def __init__(self, weight: float) -> None:
        self.weight = check_weight(weight, f"{self.name} weight")

    @abc.abstractmethod
    def compute_error(self, state: PostureState) -> np.ndarray:
        """Error vector e(q), shape (k,)."""

    @abc.abstractmethod
    def compute_jacobian(self, state: PostureState) -> np.ndarray:
        """Jacobian de/dq, shape (k, state.nv)."""

    def cost(self, state: PostureState) -> float:
        """``weight * ||e(q)||^2``, the task's exact contribution to the cost."""
        e = self.compute_error(state)
        return self.weight * float(e @ e)

    def gradient(self, state: PostureState) -> np.ndarray:
        """d cost / dq = ``2 w J^T e``, (nv,)."""
        return 2.0 * self.weight * self.compute_jacobian(state).T @ self.compute_error(state)

    def compute_qp_objective(self, state: PostureState) -> Objective:
        """Gauss-Newton QP term of the task around ``state`` (weight applied)."""
        e = self.compute_error(state)
        jac = self.compute_jacobian(state)
        return Objective(2.0 * self.weight * jac.T @ jac, 2.0 * self.weight * jac.T @ e)

    def gauss_newton_rows(self, state: PostureState) -> tuple[np.ndarray, np.ndarray]:
        """Rows A (k, nv), r (k,) with ``||r + A dq||^2 = w ||e + J dq||^2``: sqrt(w) (J, e)."""
        k = math.sqrt(self.weight)
        e = np.atleast_1d(np.asarray(self.compute_error(state), dtype=float))
        jac = np.atleast_2d(np.asarray(self.compute_jacobian(state), dtype=float))
        return k * jac, k * e

    def curvature_rows(self, state: PostureState, reuse: float = 0.0) -> np.ndarray | None:
        """Rows R (k, nv): ``||R dq||^2`` is the convex part of the second-order term that
        Gauss-Newton drops, ``[w sum_i e_i hess e_i]_+``; None (the default): no such term.

        ``reuse`` [rad]: rows computed within this largest joint change of q may be reused
        (a lagged Hessian; 0 always recomputes).
        """
        return None

    def epigraph_rows(self, state: PostureState):
        """For a task whose cost is ``w max_i s_i(q)^2`` (s_i >= 0): values s_i (m,) and
        gradients (m, nv) of the pieces (a named pair ``values, jacobian``), so that a back end
        can minimise ``w t^2`` with ``t >= s_i + grad s_i . dq``; None (the default)."""
        return None

    def epigraph_pieces(self, state: PostureState, radius: float):
        """Epigraph pieces valid on the whole box ``|dq_i| <= radius`` [rad] (a back end that
        takes many rows adds them all); by default :meth:`epigraph_rows`."""
        return self.epigraph_rows(state)

    def epigraph_kinks(self, jacobian: np.ndarray, q: list[float], radius: float) -> list:
        """Convex kinks of the epigraph pieces within ``radius`` [rad] of q, as
        :class:`~ergotasks.tasks.kinks.Kink` tuples (a back end adds them to the epigraph rows
        exactly; ``jacobian`` (m, nv) may be fixed in place on a kink); none by default."""
        return []

    def reset(self) -> None:
        """Forget anything cached between calls (e.g. lagged curvature rows); back ends call
        it when a solve starts. Nothing by default."""
        return None

    def joint_target(self) -> np.ndarray | None:
        """q_ref when the task is ``e = q - q_ref`` (J = I), for a native joint-space task;
        None (the default)."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(weight={self.weight})"


class HalfSpaces(NamedTuple):
    """Linear inequalities ``A dq <= b`` (A (k, nv), b (k,))."""

    A: np.ndarray
    b: np.ndarray


class Constraint(abc.ABC):
    """Inequalities g(q) <= 0 on the state's variables, given by their linearisation at q."""

    name = "constraint"

    @abc.abstractmethod
    def compute_half_spaces(self, state: PostureState) -> HalfSpaces:
        """``A dq <= b`` with ``A = dg/dq`` (k, nv) and ``b = -g(q)`` (k,)."""

    def violation(self, state: PostureState) -> float:
        """``max(0, max_i g_i(q))``: how far outside the constraint q is (0 inside)."""
        b = np.asarray(self.compute_half_spaces(state).b, dtype=float)
        return max(0.0, float(-b.min())) if b.size else 0.0

    def bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lower, upper) (nv,) when the constraint is the box ``lower <= q <= upper``, for
        native joint limits; None (the default)."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
