"""Force manipulability: ellipsoid vs pycapacity, both readings' gradients, singular arms."""

from __future__ import annotations

import numpy as np
import pytest

from ergotasks.exceptions import InputError
from ergotasks.human import JOINT_LIMITS, HumanModel
from ergotasks.metrics.manipulability import (
    READINGS,
    SINGULAR_FLOOR,
    bimanual_deviation,
    directional_manipulability,
    force_ellipsoid,
    unit_direction,
)

EPS = 1e-6
DIRECTIONS = {
    "vertical": np.array([0.0, 0.0, 1.0]),
    "forward": np.array([1.0, 0.0, 0.0]),
    "oblique": np.array([0.3, -0.5, 0.8]),
}


def random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], (n, 4))
    q[:, 3] = np.clip(q[:, 3], -1.3, None)  # stay away from the straight-elbow singularity
    return q


def test_ellipsoid_matches_pycapacity(rng: np.random.Generator) -> None:
    pycapacity = pytest.importorskip("pycapacity.robot")
    geom = HumanModel.from_height(1.74).right
    for q in random_q(rng, 50):
        jac = geom.wrist_jacobian(q)
        ours = force_ellipsoid(jac)
        ref = pycapacity.force_ellipsoid(jac, np.ones(4))
        order = np.argsort(ref.radii)[::-1]
        np.testing.assert_allclose(ours.semi_axes, ref.radii[order], rtol=1e-9)  # descending
        # Directions agree up to sign.
        for k in range(3):
            ours_dir = ours.directions[:, k]
            ref_dir = ref.rotation[:, order[k]]
            assert abs(abs(ours_dir @ ref_dir) - 1.0) < 1e-8


def test_semi_axes_are_inverse_singular_values(rng: np.random.Generator) -> None:
    geom = HumanModel.from_height(1.74).left
    jac = geom.wrist_jacobian(random_q(rng, 100))
    ell = force_ellipsoid(jac)
    sv = np.linalg.svd(jac, compute_uv=False)
    np.testing.assert_allclose(
        np.sort(ell.semi_axes, axis=-1), np.sort(1.0 / sv, axis=-1), rtol=1e-10
    )


@pytest.mark.parametrize("reading", READINGS)
@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_gradients_match_finite_differences(
    reading: str, side: str, direction: str, rng: np.random.Generator
) -> None:
    geom = HumanModel.from_height(1.74).arm(side)
    u = DIRECTIONS[direction]
    q = random_q(rng, 200)

    def value(x: np.ndarray) -> np.ndarray:
        return directional_manipulability(geom.wrist_jacobian(x), u, reading).value

    res = directional_manipulability(geom.wrist_jacobian(q), u, reading, geom.wrist_hessian(q))
    fd = np.stack([(value(q + EPS * e) - value(q - EPS * e)) / (2 * EPS) for e in np.eye(4)], -1)
    keep = ~res.near_singular
    if reading == "axis":
        # The axis reading jumps where the most aligned eigenvector switches: skip those samples.
        jac = geom.wrist_jacobian(q)
        _, vec = np.linalg.eigh(jac @ np.swapaxes(jac, -1, -2))
        align = np.sort(np.abs(np.einsum("nik,i->nk", vec, u / np.linalg.norm(u))), axis=-1)
        keep &= (align[:, -1] - align[:, -2]) > 1e-3
        mu = np.linalg.eigvalsh(jac @ np.swapaxes(jac, -1, -2))
        keep &= np.min(np.diff(mu, axis=-1), axis=-1) > 1e-4  # simple eigenvalues
    assert keep.sum() > 100
    scale = np.maximum(1.0, np.abs(res.value[keep]))[:, None]
    np.testing.assert_allclose(res.gradient[keep] / scale, fd[keep] / scale, atol=1e-5)


def test_radius_is_ellipsoid_radius_along_direction(rng: np.random.Generator) -> None:
    geom = HumanModel.from_height(1.74).left
    q = random_q(rng, 20)
    u = DIRECTIONS["oblique"] / np.linalg.norm(DIRECTIONS["oblique"])
    res = directional_manipulability(geom.wrist_jacobian(q), u, "radius")
    # The point r u lies on the ellipsoid {f : f^T J J^T f = 1}.
    jac = geom.wrist_jacobian(q)
    f = res.value[:, None] * u
    np.testing.assert_allclose(np.einsum("ni,nia,nja,nj->n", f, jac, jac, f), 1.0, rtol=1e-12)


def test_direction_is_normalised() -> None:
    geom = HumanModel.from_height(1.74).left
    jac = geom.wrist_jacobian(np.array([0.2, 0.3, 0.1, -0.6]))
    a = directional_manipulability(jac, [0.0, 0.0, 5.0]).value
    b = directional_manipulability(jac, [0.0, 0.0, 1.0]).value
    assert a == pytest.approx(b)


@pytest.mark.parametrize("reading", READINGS)
def test_straight_arm_is_flagged_not_crashing(reading: str) -> None:
    geom = HumanModel.from_height(1.74).left
    q = np.array([0.0, 0.0, 0.0, -np.pi / 2])  # arm hanging straight down
    res = directional_manipulability(
        geom.wrist_jacobian(q), [0, 0, 1], reading, geom.wrist_hessian(q)
    )
    assert res.near_singular
    assert res.value == pytest.approx(SINGULAR_FLOOR**-0.5)
    assert np.all(res.gradient == 0.0)
    assert force_ellipsoid(geom.wrist_jacobian(q)).near_singular


def test_bad_inputs_raise_input_error() -> None:
    jac = np.eye(3, 4)
    with pytest.raises(InputError, match="reading"):
        directional_manipulability(jac, [0, 0, 1], "largest")
    with pytest.raises(InputError, match="non-zero"):
        directional_manipulability(jac, [0, 0, 0])
    with pytest.raises(InputError, match="finite"):
        directional_manipulability(jac, [0, np.nan, 1])
    with pytest.raises(InputError, match="m0"):
        m = directional_manipulability(jac, [0, 0, 1])
        bimanual_deviation(m, m, -1.0)


def test_bimanual_deviation_gradient(rng: np.random.Generator) -> None:
    model = HumanModel.from_height(1.74)
    u = DIRECTIONS["vertical"]
    m0 = 6.0

    def parts(ql, qr, grad=True):
        def args(g, q):
            return (g.wrist_jacobian(q), u, "radius", g.wrist_hessian(q) if grad else None)

        return bimanual_deviation(
            directional_manipulability(*args(model.left, ql)),
            directional_manipulability(*args(model.right, qr)),
            m0,
        )

    ql, qr = random_q(rng, 100), random_q(rng, 100)
    res = parts(ql, qr)
    fd_l = np.stack(
        [
            (parts(ql + EPS * e, qr, False).value - parts(ql - EPS * e, qr, False).value)
            / (2 * EPS)
            for e in np.eye(4)
        ],
        -1,
    )
    np.testing.assert_allclose(res.gradient_left, fd_l, atol=1e-5)
    expected = np.hypot(res.left.value - m0, res.right.value - m0)
    np.testing.assert_allclose(res.value, expected)


# --------------------------------------------------------------------------- one posture
def test_one_arm_gives_python_numbers(rng) -> None:
    jac = HumanModel.from_height(1.75).left.wrist_jacobian(random_q(rng, 1)[0])
    for reading in READINGS:
        m = directional_manipulability(jac, DIRECTIONS["oblique"], reading)
        assert type(m.value) is float and type(m.near_singular) is bool
    batch = directional_manipulability(np.stack([jac, jac]), DIRECTIONS["vertical"])
    assert batch.value.shape == (2,)


def test_unit_direction_of_one_vector_equals_the_batched_one(rng) -> None:
    """The one-vector float path rounds as the batched numpy path, bit for bit."""
    v = rng.normal(size=(500, 3)) * 10.0 ** rng.uniform(-6, 6, (500, 1))
    batched = unit_direction(v)
    for k in range(v.shape[0]):
        assert np.array_equal(unit_direction(v[k]), batched[k])


@pytest.mark.parametrize(
    ("bad", "why"),
    [((0.0, 0.0, 0.0), "non-zero"), ((np.nan, 0.0, 1.0), "finite"), ((np.inf, 0, 1), "finite")],
)
def test_unit_direction_refuses_zero_and_non_finite(bad, why) -> None:
    for v in (np.array(bad, dtype=float), np.array([bad], dtype=float)):
        with pytest.raises(InputError, match=why):
            unit_direction(v)
