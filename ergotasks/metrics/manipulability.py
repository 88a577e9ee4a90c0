"""Force manipulability of a human arm along a load direction (paper Sec. II-A.2, eq. 8).

The force manipulability ellipsoid of an arm with wrist position Jacobian J (3 x 4, [m/rad])
is {f : f^T J J^T f <= 1} for unit joint torques (Yoshikawa 1985), i.e. the ellipsoid of
M^F = (J J^T)^-1. Its semi-axes are sqrt(eig(M^F)) = 1 / sigma_i(J) [1/m, force per unit
torque] along the eigenvectors of M^F (those of J J^T).

"The length of the maximum eigenvalue along the load direction" (eq. 8) has two readings
(``../shared/paper/NOTES.md``); both are offered, by name:

* ``"axis"``: sqrt(lambda_k(M^F)) for the eigenvector v_k of M^F most aligned with the load
  direction u (what the authors' public code does). It jumps when the alignment switches.
* ``"radius"``: the ellipsoid's radius along u, r = (u^T J J^T u)^(-1/2). Smooth; the
  optimiser's default.

Singular arms (a straight elbow makes J J^T rank deficient: the arm can resist any force along
itself) are handled by a floor: the quadratic forms u^T J J^T u and the eigenvalues of J J^T
are clamped below at :data:`SINGULAR_FLOOR` [m^2], so every value is finite (at most
``SINGULAR_FLOOR ** -0.5`` = 100 1/m) and a ``near_singular`` flag reports where the floor
binds. Inside the floor the gradient is zero.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ergotasks.exceptions import InputError

READINGS = ("axis", "radius")
SINGULAR_FLOOR = 1e-4  # [m^2]: J J^T quadratic forms below this are clamped (r <= 100 1/m)


class ForceEllipsoid(NamedTuple):
    """Force manipulability ellipsoid of M^F = (J J^T)^-1.

    Attributes:
        semi_axes: Semi-axis lengths sqrt(eig(M^F)) in descending order, (..., 3) [1/m],
            each clamped to at most ``SINGULAR_FLOOR ** -0.5``.
        directions: Unit directions of the semi-axes as columns, (..., 3, 3).
        near_singular: True where the smallest singular value squared is below the floor.
    """

    semi_axes: np.ndarray
    directions: np.ndarray
    near_singular: np.ndarray


class Manipulability(NamedTuple):
    """Directional force manipulability of one arm.

    Attributes:
        value: m(q) [1/m], shape (...) (a float for one arm).
        gradient: dm/dq, shape (..., 4) [1/(m rad)]; None when not requested.
        near_singular: True where the singular floor binds (a bool for one arm).
    """

    value: np.ndarray | float
    gradient: np.ndarray | None
    near_singular: np.ndarray | bool


def _result(value: np.ndarray, gradient: np.ndarray | None, near: np.ndarray) -> Manipulability:
    """A :class:`Manipulability`, with a float and a bool for one arm."""
    if np.ndim(value) == 0:
        return Manipulability(float(value), gradient, bool(near))
    return Manipulability(value, gradient, near)


def _check_reading(reading: str) -> str:
    if reading not in READINGS:
        raise InputError(f"manipulability reading must be one of {READINGS}, got {reading!r}")
    return reading


def unit_direction(direction: np.ndarray, name: str = "load direction") -> np.ndarray:
    """``direction`` normalised; InputError if it is not a finite non-zero 3-vector."""
    u = np.asarray(direction, dtype=float)
    if u.shape == (3,):  # one vector on floats (the same roundings as below: x^2 + y^2 + z^2)
        x, y, z = u.tolist()
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise InputError(f"{name} must be a finite 3-vector, got {direction!r}")
        n = math.sqrt(x * x + y * y + z * z)
        if n < 1e-12:
            raise InputError(f"{name} must be non-zero, got {direction!r}")
        return np.array([x / n, y / n, z / n])
    if u.shape[-1:] != (3,) or not np.all(np.isfinite(u)):
        raise InputError(f"{name} must be a finite 3-vector, got {direction!r}")
    n = np.linalg.norm(u, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise InputError(f"{name} must be non-zero, got {direction!r}")
    return u / n


def force_ellipsoid(jacobian: np.ndarray) -> ForceEllipsoid:
    """Semi-axes and directions of the force ellipsoid of position Jacobians (..., 3, n)."""
    j = np.asarray(jacobian, dtype=float)
    jjt = j @ np.swapaxes(j, -1, -2)
    mu, vec = np.linalg.eigh(jjt)  # ascending eigenvalues of J J^T -> descending axes of M^F
    near = mu[..., 0] < SINGULAR_FLOOR
    axes = np.maximum(mu, SINGULAR_FLOOR) ** -0.5
    return ForceEllipsoid(axes, vec, near)


def directional_manipulability(
    jacobian: np.ndarray,
    direction: np.ndarray,
    reading: str = "radius",
    hessian: np.ndarray | None = None,
) -> Manipulability:
    """Force manipulability along ``direction`` for Jacobians (..., 3, 4).

    Args:
        jacobian: Wrist position Jacobian J, (..., 3, 4) [m/rad], in the same frame as
            ``direction``.
        direction: Load direction u (any non-zero 3-vector, normalised here).
        reading: ``"radius"`` (u^T J J^T u)^(-1/2) or ``"axis"`` (see module docstring).
        hessian: dJ/dq, (..., 3, 4, 4) with ``hessian[..., :, :, j] = dJ/dq_j``; when given,
            the gradient dm/dq is returned too.

    Returns:
        :class:`Manipulability`.
    """
    _check_reading(reading)
    u = unit_direction(direction)
    j = np.asarray(jacobian, dtype=float)
    jtu = None
    if reading == "radius":
        jtu = np.einsum("...ia,...i->...a", j, u)  # J^T u, (..., 4)
        form = np.sum(jtu * jtu, axis=-1)  # u^T J J^T u
        near = form < SINGULAR_FLOOR
        clamped = np.maximum(form, SINGULAR_FLOOR)
        value = clamped**-0.5
        if hessian is None:
            return _result(value, None, near)
        # d(form)/dq_j = 2 (u^T dJ_j)(J^T u)
        dform = 2.0 * np.einsum("...i,...iaj,...a->...j", u, hessian, jtu)
        grad = np.where(near[..., None], 0.0, -0.5 * (clamped**-1.5)[..., None] * dform)
        return _result(value, grad, near)

    jjt = j @ np.swapaxes(j, -1, -2)
    mu, vec = np.linalg.eigh(jjt)
    align = np.abs(np.einsum("...ik,...i->...k", vec, u))
    k = np.argmax(align, axis=-1)
    mu_k = np.take_along_axis(mu, k[..., None], axis=-1)[..., 0]
    v_k = np.take_along_axis(vec, k[..., None, None], axis=-1)[..., 0]
    near = mu_k < SINGULAR_FLOOR
    clamped = np.maximum(mu_k, SINGULAR_FLOOR)
    value = clamped**-0.5
    if hessian is None:
        return _result(value, None, near)
    # Simple eigenvalue: d mu_k / dq_j = v_k^T (dJ_j J^T + J dJ_j^T) v_k = 2 (v_k^T dJ_j)(J^T v_k)
    jtv = np.einsum("...ia,...i->...a", j, v_k)
    dmu = 2.0 * np.einsum("...i,...iaj,...a->...j", v_k, hessian, jtv)
    grad = np.where(near[..., None], 0.0, -0.5 * (clamped**-1.5)[..., None] * dmu)
    return _result(value, grad, near)


def _squared_norms(w: np.ndarray) -> tuple[float, float]:
    """|w_l|^2, |w_r|^2 of a (2, 4, ...) array of 8 numbers, summed in order (as ``np.sum``)."""
    w0, w1, w2, w3, v0, v1, v2, v3 = w.reshape(8).tolist()
    return ((w0 * w0 + w1 * w1) + w2 * w2) + w3 * w3, ((v0 * v0 + v1 * v1) + v2 * v2) + v3 * v3


def radius_pair_values(w: np.ndarray) -> tuple[float, float]:
    """Both arms' ``"radius"`` manipulability m_a = |w_a|^-1 with the floor [1/m], from
    w_a = J_a^T u (2, 4, 1): ``(u^T J J^T u)^(-1/2)`` on Python floats (one posture, fast)."""
    fl, fr = _squared_norms(w)
    return max(fl, SINGULAR_FLOOR) ** -0.5, max(fr, SINGULAR_FLOOR) ** -0.5


def radius_pair_derivatives(
    w: np.ndarray, dw: np.ndarray, ddw: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """:func:`radius_pair_values` (2,), their gradients (2, 4) and, with ``ddw``, Hessians
    (2, 4, 4) in each arm's angles.

    With f = |w|^2 (w = J^T u (2, 4, 1), dw_a/dq_j (2, 4, 4), d2w_a/dq_j dq_k (2, 4, 4, 4)):
    df/dq_j = 2 w . dw/dq_j, d2f/dq_j dq_k = 2 (dw/dq_j . dw/dq_k + w . d2w/dq_j dq_k),
    dm = -1/2 f^(-3/2) df and d2m = 3/4 f^(-5/2) df df^T - 1/2 f^(-3/2) d2f; zero derivatives
    where the floor binds (as :func:`directional_manipulability`).
    """
    forms = _squared_norms(w)
    f0, f1 = (max(x, SINGULAR_FLOOR) for x in forms)
    n0, n1 = forms[0] < SINGULAR_FLOOR, forms[1] < SINGULAR_FLOOR
    factors = np.array(
        [
            f0**-0.5,
            f1**-0.5,
            0.0 if n0 else -(f0**-1.5),
            0.0 if n1 else -(f1**-1.5),
            0.0 if n0 else 3.0 * f0**-2.5,
            0.0 if n1 else 3.0 * f1**-2.5,
        ]
    )
    c1, c2 = factors[2:4].reshape(2, 1, 1), factors[4:].reshape(2, 1, 1)
    wt = w.transpose(0, 2, 1)  # (2, 1, 4)
    half_df = wt @ dw  # df/2, (2, 1, 4)
    grad = (c1 * half_df).reshape(2, 4)
    if ddw is None:
        return factors[:2], grad, None
    half_ddf = dw.transpose(0, 2, 1) @ dw + (wt @ ddw.reshape(2, 4, 16)).reshape(2, 4, 4)
    hess = c2 * (half_df.transpose(0, 2, 1) @ half_df) + c1 * half_ddf
    return factors[:2], grad, hess


class BimanualManipulability(NamedTuple):
    """m(q) = sqrt((m_l - m0)^2 + (m_r - m0)^2) of eq. 8 and its parts.

    Attributes:
        value: m(q) [1/m].
        left, right: Per-arm :class:`Manipulability`.
        gradient_left, gradient_right: dm/dq_l, dm/dq_r, (..., 4); None if not requested.
    """

    value: np.ndarray
    left: Manipulability
    right: Manipulability
    gradient_left: np.ndarray | None
    gradient_right: np.ndarray | None


def bimanual_deviation(
    left: Manipulability, right: Manipulability, m0: float
) -> BimanualManipulability:
    """Combine per-arm values into eq. 8's m(q) with its gradient (where per-arm ones exist).

    At m_l = m_r = m0 the square root is not differentiable; the gradient there is set to 0
    (the minimum).
    """
    if not np.isfinite(m0) or m0 < 0:
        raise InputError(f"reference manipulability m0 must be finite and >= 0, got {m0!r}")
    dl = left.value - m0
    dr = right.value - m0
    value = np.sqrt(dl * dl + dr * dr)
    gl = gr = None
    if left.gradient is not None and right.gradient is not None:
        safe = np.where(value > 1e-12, value, 1.0)
        scale = np.where(value > 1e-12, 1.0 / safe, 0.0)
        gl = (scale * dl)[..., None] * left.gradient
        gr = (scale * dr)[..., None] * right.gradient
    return BimanualManipulability(value, left, right, gl, gr)
