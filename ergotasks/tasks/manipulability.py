"""ManipulabilityTask: per-arm directional force manipulability towards m0 (eq. 8: beta m(q)^2).

Error e = [m_l - m0, m_r - m0] [1/m] with m_a the force manipulability of arm a along the load
direction (:mod:`ergotasks.metrics.manipulability`); cost ``w ||e||^2``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dsyevd as _dsyevd

from ergotasks.exceptions import InputError, SolverError
from ergotasks.human.arm import cross_matrix
from ergotasks.metrics.manipulability import (
    READINGS,
    Manipulability,
    directional_manipulability,
    radius_pair_derivatives,
    radius_pair_values,
    unit_direction,
)
from ergotasks.posture.state import ARM_FRAMES, LEFT, RIGHT, ArmState, PostureState
from ergotasks.tasks.base import Task


class ArmTerms(NamedTuple):
    """Per-arm values of one term and their derivatives in that arm's angles.

    Attributes:
        values: (2,) [left, right].
        gradients: d value / dq_arm, (2, 4) [per rad]; None when not requested.
        hessians: Second derivatives, (2, 4, 4) [per rad^2]; None when not requested or not
            available.
    """

    values: np.ndarray
    gradients: np.ndarray | None
    hessians: np.ndarray | None


class ManipulabilityTask(Task):
    """Cost ``weight * m(q)^2``, m(q)^2 = (m_l - m0)^2 + (m_r - m0)^2 (eq. 8).

    Written as the two-row error e = [m_l - m0, m_r - m0], so its Gauss-Newton term is smooth
    even where m(q) = 0. The residuals stay large at the optimum (m0 is a reference, not a
    reachable target), so the task also gives the curvature Gauss-Newton drops
    (:meth:`curvature_rows`, ``"radius"`` reading).

    Args:
        weight: beta of eq. 8.
        m0: Reference norm [1/m].
        direction: Load direction in the torso frame (normalised).
        reading: ``"radius"`` (smooth, default) or ``"axis"``
            (:mod:`ergotasks.metrics.manipulability`).
    """

    name = "manipulability"

    def __init__(
        self,
        weight: float = 1.0,
        m0: float = 5.0,
        direction: np.ndarray = (0.0, 0.0, 1.0),
        reading: str = "radius",
    ) -> None:
        super().__init__(weight)
        if reading not in READINGS:
            raise InputError(f"manipulability reading must be one of {READINGS}, got {reading!r}")
        if not (np.isfinite(m0) and m0 >= 0):
            raise InputError(f"m0 must be finite and >= 0 [1/m], got {m0!r}")
        self.m0 = float(m0)
        self.direction = unit_direction(np.array(direction, dtype=float), "load direction")
        self.reading = reading
        # u in each arm frame, u_arm = A^T u (A = ARM_TO_TORSO), and its cross matrices
        u_arm = self.direction @ ARM_FRAMES  # (2, 3); the frames are signed permutations
        self._u_arm = u_arm
        self._u_col = np.ascontiguousarray(u_arm[:, :, None])
        self._u_cross = cross_matrix(u_arm)
        self._last: tuple[PostureState, int, ArmTerms] | None = None
        self._curvature: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the cached terms and the lagged curvature rows."""
        self._last = self._curvature = None

    def arm_values(self, arm: ArmState, gradient: bool = True) -> Manipulability:
        """Directional manipulability of one arm (value [1/m], gradient, singular flag)."""
        return directional_manipulability(
            arm.jacobian, self.direction, self.reading, arm.hessian if gradient else None
        )

    def arm_terms(self, state: PostureState, order: int = 1) -> ArmTerms:
        """Both arms' m_l, m_r [1/m] and their derivatives in q_arm.

        ``order`` 0 gives the values, 1 adds the gradients (2, 4) [1/(m rad)], 2 also the
        Hessians (2, 4, 4) [1/(m rad^2)] (``"radius"`` reading only; None for ``"axis"``).
        The values and gradients are those of
        :func:`~ergotasks.metrics.manipulability.directional_manipulability`; the
        ``"radius"`` ones are computed in each arm's frame (w_a = J_a^T u_arm,
        :func:`~ergotasks.metrics.manipulability.radius_pair_derivatives`). The last result
        is kept for the same state object.
        """
        if order not in (0, 1, 2):
            raise InputError(f"manipulability derivative order must be 0, 1 or 2, got {order!r}")
        last = self._last
        if last is not None and last[0] is state and last[1] >= order:
            return last[2]
        if self.reading != "radius" or state.kinematics is None:  # (built from ArmStates)
            mv = directional_manipulability(
                state.jacobians, self.direction, self.reading, state.hessians if order else None
            )
            terms = ArmTerms(np.asarray(mv.value, dtype=float), mv.gradient, None)
        else:
            w = state.kinematics.columns @ self._u_col  # J^T u, (2, 4, 1)
            if order == 0:
                terms = ArmTerms(np.array(radius_pair_values(w)), None, None)
            else:
                proj = state.projected_derivatives(self._u_arm, order == 2, self._u_cross)
                terms = ArmTerms(*radius_pair_derivatives(w, proj.first, proj.second))
        self._last = (state, order, terms)
        return terms

    def compute_error(self, state: PostureState) -> np.ndarray:
        """[m_l - m0, m_r - m0] [1/m]."""
        return self.arm_terms(state, 0).values - self.m0

    def compute_jacobian(self, state: PostureState) -> np.ndarray:
        """(2, nv): block-diagonal per-arm gradients."""
        grads = self.arm_terms(state, 1).gradients
        jac = np.zeros((2, state.nv))
        jac[0, LEFT] = grads[0]
        jac[1, RIGHT] = grads[1]
        return jac

    def cost(self, state: PostureState) -> float:
        """``weight * ((m_l - m0)^2 + (m_r - m0)^2)``."""
        last = self._last
        if last is None or last[0] is not state:
            if self.reading == "radius" and state.kinematics is not None:  # the fast path
                ml, mr = radius_pair_values(state.kinematics.columns @ self._u_col)
                rl, rr = ml - self.m0, mr - self.m0
                return self.weight * (rl * rl + rr * rr)
        ml, mr = self.arm_terms(state, 0).values.tolist()
        rl, rr = ml - self.m0, mr - self.m0
        return self.weight * (rl * rl + rr * rr)

    def curvature_rows(self, state: PostureState, reuse: float = 0.0) -> np.ndarray | None:
        """Rows R (k, nv), ``R^T R = [w sum_a (m_a - m0) hess m_a]_+`` (per-arm 4 x 4 blocks,
        negative eigenvalues dropped, one LAPACK ``dsyevd`` an arm); None for the ``"axis"``
        reading (no Hessians) or a zero weight.

        Rows computed within ``reuse`` [rad] (largest joint change) of q are reused (a lagged
        Hessian; values and gradients stay exact).
        """
        if self.weight <= 0.0:
            return None
        lag = self._curvature
        if (
            lag is not None
            and lag[0].shape == state.q.shape
            and float(np.abs(state.q - lag[0]).max()) < reuse
        ):
            return lag[1]
        terms = self.arm_terms(state, 2)
        if terms.hessians is None:
            return None
        blocks = []
        scales = (self.weight * (terms.values - self.m0)).tolist()
        for scale, hess in zip(scales, terms.hessians, strict=True):
            lam, vec, info = _dsyevd(scale * hess)
            if info != 0:
                raise SolverError(
                    f"eigendecomposition of the manipulability curvature failed ({info})"
                )
            keep = [x > 1e-12 for x in lam.tolist()]
            first = keep.index(True) if True in keep else len(keep)
            # eigenvalues ascending: the kept ones are the last ones (a slice, faster)
            kept = slice(first, None) if all(keep[first:]) else np.array(keep)
            blocks.append((vec[:, kept] * np.sqrt(lam[kept])).T)  # rows sqrt(lambda) v^T
        n_left = blocks[0].shape[0]
        out = np.zeros((n_left + blocks[1].shape[0], state.nv))
        out[:n_left, LEFT] = blocks[0]
        out[n_left:, RIGHT] = blocks[1]
        self._curvature = (state.q.copy(), out)
        return out
