"""The trunk in the posture problem (ergotasks.posture.trunk, ergotasks.tasks.trunk)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ergotasks.cli import main
from ergotasks.exceptions import InputError
from ergotasks.human import trunk as tr
from ergotasks.human.torso import TorsoFrame
from ergotasks.posture import trunk as pt
from ergotasks.posture.problem import PostureProblem, PostureResult
from ergotasks.tasks.trunk import TRUNK_COLUMNS, TrunkManipulabilityTask, TrunkScoreTask
from tests.conftest import BODY_GEOMETRY, DEMO_CSV, FULLBODY_CSV, require_shared

GEOMETRY = BODY_GEOMETRY
Q_ARMS = np.array([0.5, 0.3, 0.2, -1.1, 0.6, 0.25, -0.1, -1.2])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_problem(
    theta_deg=(36.0, 11.0, 4.0), load=(0.0, 0.0, 1.0), q_arms=Q_ARMS, **kwargs
) -> pt.TrunkPostureProblem:
    """A synthetic frame: the geometry above, knees bent, pelvis turned, arm frame offset."""
    q = np.zeros(tr.NQ)
    q[tr.JOINT_NAMES.index("pelvis_tilt")] = 0.05
    for side in ("left", "right"):
        q[tr.JOINT_NAMES.index(f"{side}_knee_flexion")] = 0.4
    q[[tr.JOINT_NAMES.index(n) for n in tr.TRUNK_JOINTS]] = np.radians(theta_deg)
    base = TorsoFrame(np.array([0.2, -0.1, 0.95]), _rz(0.3))
    offset = TorsoFrame(np.array([0.01, 0.0, -0.02]), _rz(0.08))
    body = pt.TrunkBody(GEOMETRY, q, base, offset)
    model = GEOMETRY.human_model(0.3, 0.27)
    r_a, _ = body.arm_rotation_and_axes(body.theta_init)
    u_torso = r_a.T @ base.rotation.T @ np.asarray(load, dtype=float)
    arms = PostureProblem(model, q_arms, load_direction=u_torso)
    return pt.TrunkPostureProblem(arms, body, np.asarray(load, dtype=float), **kwargs)


def _fd(fun, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = h
        cols.append((np.asarray(fun(x + dx)) - np.asarray(fun(x - dx))) / (2 * h))
    return np.stack(cols, axis=-1)


POSTURES = [
    (36.0, 11.0, 4.0),
    (-12.0, -17.0, 25.0),
    (62.0, 3.0, -14.0),
]


@pytest.mark.parametrize("theta_deg", POSTURES)
@pytest.mark.parametrize("load", [(0.0, 0.0, 1.0), (0.3, -0.5, 0.8)])
def test_manipulability_jacobian_matches_finite_differences(theta_deg, load) -> None:
    p = make_problem(theta_deg, load)
    task = TrunkManipulabilityTask(1.0, 5.0)
    x = p.q_init
    analytic = task.compute_jacobian(p.state(x))
    numeric = _fd(lambda y: task.compute_error(pt.TrunkState(p, y)), x)
    assert np.abs(analytic[:, TRUNK_COLUMNS]).max() > 1e-2  # the coupling is there
    np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("theta_deg", POSTURES)
@pytest.mark.parametrize(
    ("value", "derivative", "atol"),
    [
        ("load_direction", "load_derivatives", 1e-8),
        ("load_derivatives", "load_second_derivatives", 1e-7),
    ],
)
def test_load_direction_derivatives_match_finite_differences(
    theta_deg, value: str, derivative: str, atol: float
) -> None:
    p = make_problem(theta_deg, (0.3, -0.5, 0.8))
    x = p.q_init

    def at(theta):
        y = x.copy()
        y[TRUNK_COLUMNS] = theta
        return getattr(pt.TrunkState(p, y), value)

    numeric = _fd(at, x[TRUNK_COLUMNS])
    np.testing.assert_allclose(getattr(p.state(x), derivative), numeric, atol=atol)


@pytest.mark.parametrize("theta_deg", [(36.0, 14.0, 4.0), (-12.0, -17.0, 13.0), (45.0, 3.0, -16.0)])
def test_trunk_score_jacobian_matches_finite_differences(theta_deg) -> None:
    p = make_problem(theta_deg)
    task = TrunkScoreTask(1.0)
    x = p.q_init
    analytic = task.compute_jacobian(p.state(x))
    numeric = _fd(lambda y: task.compute_error(pt.TrunkState(p, y)), x)
    assert np.abs(analytic[0, :8]).max() == 0.0
    np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("theta_deg", POSTURES)
def test_load_direction_at_theta_init_is_the_arms_problem_s(theta_deg) -> None:
    p = make_problem(theta_deg, (0.3, -0.5, 0.8))
    st = p.state(p.q_init)
    np.testing.assert_allclose(st.load_direction, p.arms.load_direction, atol=1e-12)


@pytest.mark.parametrize("dtheta_deg", [(-30.0, 0.0, 0.0), (0.0, -9.0, 0.0), (5.0, 4.0, -20.0)])
def test_a_rigid_shoulder_girdle_leaves_band_and_arm_scores_unchanged(dtheta_deg) -> None:
    p = make_problem()
    x0 = p.q_init
    x1 = x0.copy()
    x1[TRUNK_COLUMNS] += np.radians(dtheta_deg)
    s0, s1 = p.state(x0), p.state(x1)
    assert s0.wrist_distance == s1.wrist_distance
    assert np.all(s1.wrist_distance_gradient()[TRUNK_COLUMNS] == 0.0)
    ergo = p.ergonomics_task()
    assert ergo.compute_error(s0) == ergo.compute_error(s1)
    assert np.all(ergo.compute_jacobian(s1)[:, TRUNK_COLUMNS] == 0.0)
    # ... but the shoulders, elbows and wrists move in the world, rigidly with the thorax
    f0, f1 = p.body.arm_frame(x0[TRUNK_COLUMNS]), p.body.arm_frame(x1[TRUNK_COLUMNS])
    w0 = f0.to_world(s0.arms.wrists)
    w1 = f1.to_world(s1.arms.wrists)
    assert np.linalg.norm(w1 - w0, axis=1).min() > 1e-3
    np.testing.assert_allclose(
        np.linalg.norm(w1[0] - w1[1]), np.linalg.norm(w0[0] - w0[1]), atol=1e-12
    )


def test_arm_frame_is_the_torso_link_with_the_constant_offset() -> None:
    p = make_problem()
    theta = np.radians([10.0, -5.0, 20.0])
    torso = p.body.torso_world(theta)
    frame = p.body.arm_frame(theta)
    off = p.body.arm_offset
    np.testing.assert_allclose(frame.rotation, torso.rotation @ off.rotation, atol=1e-12)
    np.testing.assert_allclose(frame.origin, torso.to_world(off.origin), atol=1e-12)
    # from_fit: at theta_init the arm frame is the given (IK) frame
    fit = tr.BodyFit(
        GEOMETRY,
        TorsoFrame(p.body.base.origin[None], p.body.base.rotation[None]),
        p.body.q_body[None],
        np.zeros(1),
    )
    ik_frame = TorsoFrame(np.array([0.3, 0.1, 1.4]), _rz(-0.2))
    body = pt.TrunkBody.from_fit(fit, ik_frame, 0)
    at_init = body.arm_frame(body.theta_init)
    np.testing.assert_allclose(at_init.origin, ik_frame.origin, atol=1e-12)
    np.testing.assert_allclose(at_init.rotation, ik_frame.rotation, atol=1e-12)


@pytest.mark.parametrize("shift", [0.0, 0.1, -0.2])
def test_at_theta_init_the_cost_is_eq8_plus_the_trunk_score(shift) -> None:
    p = make_problem(trunk_weight=0.7)
    x = p.q_init.copy()
    x[:8] = np.clip(x[:8] + shift, p.lower[:8], p.upper[:8])
    s_t = p.state(x).trunk_score.value
    assert p.cost(x) == pytest.approx(p.arms.cost(x[:8]) + 0.7 * s_t**2, rel=1e-12)


def test_trunk_limits_are_the_aaos_ranges() -> None:
    np.testing.assert_allclose(np.degrees(pt.TRUNK_LOWER), [-25.0, -35.0, -45.0])
    np.testing.assert_allclose(np.degrees(pt.TRUNK_UPPER), [80.0, 35.0, 45.0])
    c = make_problem().trunk_limits()
    x = make_problem().q_init.copy()
    x[8] = math.radians(85.0)
    assert c.violation(pt.TrunkState(make_problem(), x)) == pytest.approx(math.radians(5.0))


def test_axis_reading_is_refused() -> None:
    p = make_problem()
    with pytest.raises(InputError, match="radius"):
        pt.TrunkPostureProblem(
            PostureProblem(p.arms.model, Q_ARMS, reading="axis"), p.body, (0.0, 0.0, 1.0)
        )


@pytest.mark.parametrize("radius", [0.05, 0.3])
@pytest.mark.parametrize("theta_deg", POSTURES)
def test_placo_and_mink_solve_the_same_step_qp(radius, theta_deg) -> None:
    pytest.importorskip("placo")
    pytest.importorskip("mink")
    p = make_problem(theta_deg)
    st = p.state(p.q_init)
    a = pt.PlacoTrunkStep(p)(st, radius)
    b = pt.MinkTrunkStep(p)(st, radius)
    assert np.abs(a).max() > 1e-3
    np.testing.assert_allclose(a, b, atol=1e-6)
    qp = pt.trunk_qp(p, st, radius)
    z = np.append(a, 0.0)
    assert np.all(qp.G[:, :11] @ a <= qp.h + 1e-8 + np.abs(qp.G[:, 11:]).sum(1) * 1e3)
    assert np.all(np.abs(z[:11]) <= radius + 1e-9)


# ----------------------------------------------------------------------------- full solves


@pytest.fixture(scope="module")
def solved() -> dict:
    """placo and mink from x_init; SLSQP (reference) from placo's optimum (from x_init it
    stops in another local minimum: the kinks of the scores)."""
    pytest.importorskip("placo")
    pytest.importorskip("mink")
    p = make_problem()
    out = {b: pt.solve_trunk(p, b) for b in ("placo", "mink")}
    out["reference"] = pt.solve_reference(p, x_start=out["placo"].q_opt)
    return out


@pytest.mark.parametrize("backend", pt.BACKENDS)
def test_each_back_end_result_is_feasible_better_and_stationary(solved, backend) -> None:
    res = solved[backend]
    p = res.problem
    assert res.ok, res.message
    assert p.is_feasible(res.q_opt, 1e-7)
    assert res.cost_opt < res.cost_init
    rate = pt.trunk_descent_rate(p, res.q_opt)
    assert rate.rate >= -1e-3 * rate.gradient_norm, (rate.rate, rate.gradient_norm)


def test_the_start_is_not_stationary() -> None:
    p = make_problem()
    rate = pt.trunk_descent_rate(p, p.q_init)
    assert rate.rate < -0.05 * rate.gradient_norm
    assert rate.direction[8] < 0  # straighten the back


def test_back_ends_agree(solved) -> None:
    """placo and mink take the same steps (the same QP, two solvers); SLSQP started at their
    optimum finds nothing lower beyond its tolerance."""
    costs = {b: r.cost_opt for b, r in solved.items()}
    assert costs["mink"] == pytest.approx(costs["placo"], rel=1e-6)
    np.testing.assert_allclose(solved["placo"].q_opt, solved["mink"].q_opt, atol=1e-5)
    assert costs["reference"] >= costs["placo"] * (1 - 1e-4), costs
    np.testing.assert_allclose(solved["reference"].q_opt, solved["placo"].q_opt, atol=1e-2)


def test_the_optimum_straightens_the_trunk(solved) -> None:
    res = solved["placo"]
    theta0, theta1 = res.problem.q_init[TRUNK_COLUMNS], res.q_opt[TRUNK_COLUMNS]
    assert theta1[0] < theta0[0] - math.radians(10.0)
    assert np.all(res.q_opt >= res.problem.lower) and np.all(res.q_opt <= res.problem.upper)
    data = pt.trunk_result_dict(res)
    assert data["reba_opt"]["reba_trunk"] < data["reba_init"]["reba_trunk"]
    assert set(data["q_opt"]["trunk"]) == {"flexion", "lateral_bending", "axial_rotation"}
    json.dumps(data)


# ----------------------------------------------------------------------------- the CLI


def test_trunk_on_an_arms_only_recording_is_a_clear_error(tmp_path, capsys) -> None:
    csv = require_shared(DEMO_CSV)
    code = main(["optimize", str(csv), "--frame", "960", "--trunk", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert "--trunk needs a full-body recording" in err and "Traceback" not in err
    assert not (tmp_path / "o" / "posture.json").exists()


@pytest.fixture(scope="module")
def frame_960(tmp_path_factory) -> dict:
    csv = require_shared(FULLBODY_CSV)
    out = tmp_path_factory.mktemp("trunk960")
    code = main(["optimize", str(csv), "--frame", "960", "--trunk", "--out", str(out)])
    assert code == 0
    assert (out / "posture.png").is_file()
    return json.loads((out / "posture.json").read_text())


def test_frame_960_lowers_the_trunk_and_full_reba_scores(frame_960) -> None:
    d = frame_960
    r0, r1 = d["reba_init"], d["reba_opt"]
    assert r0["trunk_flexion_deg"] == pytest.approx(36.0, abs=1.5)  # the frame
    assert r1["reba_trunk"] < r0["reba_trunk"]
    assert d["reba_score_opt"] < d["reba_score_init"]
    assert r1["trunk_flexion_deg"] < r0["trunk_flexion_deg"]


def test_frame_960_keeps_the_wrist_band_and_the_limits(frame_960) -> None:
    d = frame_960
    d0, eps = d["parameters"]["wrist_distance_m"], d["parameters"]["eps"]
    assert abs(d["after"]["wrist_distance_m"] - d0) <= eps + 1e-9
    w = d["wrist_opt"]
    assert abs(np.linalg.norm(np.subtract(w["left"], w["right"])) - d0) <= eps + 1e-9
    trunk = d["q_opt"]["trunk"]
    for name, (lo, hi) in d["parameters"]["trunk_limits_deg"].items():
        assert lo - 1e-9 <= math.degrees(trunk[name]) <= hi + 1e-9


def test_frame_960_wrists_follow_the_trunk(frame_960) -> None:
    d = frame_960
    # the initial wrists are the recorded ones (the arm frame at theta_init is IK's)
    from ergotasks.io.recording import read_recording

    rec = read_recording(str(FULLBODY_CSV))
    for side in ("left", "right"):
        np.testing.assert_allclose(d["wrist_init"][side], rec.marker(side, "wrist")[960], atol=0.02)
    moved = np.linalg.norm(
        np.subtract(d["points_opt"]["left"]["shoulder"], d["points_init"]["left"]["shoulder"])
    )
    assert moved > 0.02  # the shoulders moved with the straightened trunk


@pytest.mark.parametrize("theta_deg", POSTURES)
@pytest.mark.parametrize("load", [(0.0, 0.0, 1.0), (0.3, -0.5, 0.8)])
def test_manipulability_hessians_match_finite_differences(theta_deg, load) -> None:
    p = make_problem(theta_deg, load)
    task = TrunkManipulabilityTask(1.0, 5.0)
    x = p.q_init
    analytic = task.hessians(p.state(x))
    numeric = _fd(lambda y: task.compute_jacobian(pt.TrunkState(p, y)), x)  # (2, 11, 11)
    np.testing.assert_allclose(analytic, numeric, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(analytic, analytic.transpose(0, 2, 1), atol=1e-9)


# ----------------------------------------------------------------------------- the neck


def _neck_problem(neck_deg: tuple[float, float], theta_deg=(36.0, 11.0, 4.0)):
    """The synthetic frame of make_problem with the recorded neck at ``neck_deg``."""
    p = make_problem(theta_deg)
    q = p.body.q_body.copy()
    q[[tr.JOINT_NAMES.index(n) for n in ("neck_flexion", "neck_lateral_bending")]] = np.radians(
        neck_deg
    )
    body = pt.TrunkBody(p.body.geometry, q, p.body.base, p.body.arm_offset)
    return pt.TrunkPostureProblem(p.arms, body, p.load_direction_world)


def _head_angles(points: dict) -> np.ndarray:
    """The head axis' REBA angles (neck + trunk) [deg] of a whole body's points."""
    from ergotasks.human.wholebody import body_angles

    a = body_angles(points)
    return np.array([a.trunk_flexion + a.neck_flexion, a.trunk_side_bending + a.neck_side_bending])


@pytest.mark.parametrize("neck_deg", [(0.0, 0.0), (-10.0, -3.0)])
def test_the_reposed_neck_at_the_recorded_trunk_is_the_recording_s(neck_deg) -> None:
    p = _neck_problem(neck_deg)
    r0 = pt.whole_body_reba(p, p.q_init)  # inside the band (1 deg margin): nothing to do
    assert -4.0 < r0["neck_flexion_deg"] < 19.0 and r0["reba_neck"] == 1
    np.testing.assert_allclose(p.neck(p.q_init, optimised=True), np.radians(neck_deg), atol=1e-9)


@pytest.mark.parametrize("neck_deg", [(0.0, 0.0), (-30.0, 0.0), (30.0, -20.0), (-10.0, 15.0)])
@pytest.mark.parametrize("dtheta_deg", [(-30.0, -10.0, -4.0), (-20.0, 0.0, 0.0), (0.0, 0.0, 0.0)])
def test_the_reposed_neck_keeps_the_head_in_the_reba_band(neck_deg, dtheta_deg) -> None:
    from ergotasks.human.wholebody import NECK_EXTENSION_TOLERANCE_DEG as TOL

    p = _neck_problem(neck_deg)
    x = p.q_init.copy()
    x[TRUNK_COLUMNS] += np.radians(dtheta_deg)
    r0, r1 = pt.whole_body_reba(p, p.q_init), pt.whole_body_reba(p, x, optimised=True)
    assert r1["reba_neck"] == 1 and r1["reba_neck"] <= r0["reba_neck"]
    assert -TOL + 1.0 - 1e-9 <= r1["neck_flexion_deg"] <= 19.0 + 1e-9
    # the head keeps its world orientation unless the band stops it
    want = _head_angles(p.body_points(p.q_init, False))
    got = _head_angles(p.body_points(x, True))
    trunk = np.array([r1["trunk_flexion_deg"], r1["trunk_side_bending_deg"]])
    inside = (want - trunk >= [-TOL + 1.0, -9.0]) & (want - trunk <= [19.0, 9.0])
    np.testing.assert_allclose(got[inside], want[inside], atol=1e-9)
    # the neck does not move anything the cost sees
    pts0, pts1 = p.body.points_world(x[TRUNK_COLUMNS]), p.body_points(x, True)
    for name in ("pelvis", "spine", "neck", "left_shoulder", "left_knee"):
        np.testing.assert_allclose(pts1[name], pts0[name], atol=1e-12)


def test_posture_json_gives_both_necks(solved) -> None:
    data = pt.trunk_result_dict(solved["placo"])
    assert data["q_init"]["neck"] == {"flexion": 0.0, "lateral_bending": 0.0}
    neck = data["q_opt"]["neck"]
    assert set(neck) == {"flexion", "lateral_bending"}
    assert data["reba_opt"]["reba_neck"] <= data["reba_init"]["reba_neck"]


# ----------------------------------------------------------------------------- SLSQP starts


def test_the_arms_start_is_feasible_and_no_worse_for_the_arms() -> None:
    p = make_problem()
    x = pt.arms_start(p)
    np.testing.assert_array_equal(x[TRUNK_COLUMNS], p.q_init[TRUNK_COLUMNS])
    assert p.is_feasible(x, 1e-7)
    assert p.arms.cost(x[:8]) <= p.arms.cost(p.q_init[:8])


def test_reference_multistart_keeps_the_lower_cost_start(monkeypatch) -> None:
    """The selection, without running SLSQP (its path depends on the BLAS and the CPU):
    stand-in results at x_init and at a straightened trunk."""
    p = make_problem()
    upright = p.q_init.copy()
    upright[TRUNK_COLUMNS] = 0.0
    assert p.cost(upright) < p.cost(p.q_init)
    seen = []

    def fake(problem, max_iterations=500, tol=1e-12, x_start=None):
        seen.append(x_start)
        x, status = (p.q_init, "converged") if x_start is None else (upright, "max_iterations")
        return PostureResult(problem, x, status, "stand-in", 3, 0.0, "reference")

    monkeypatch.setattr(pt, "solve_reference", fake)
    monkeypatch.setattr(pt, "arms_start", lambda problem: upright)
    res = pt.reference_multistart(p)
    assert len(seen) == 2 and seen[0] is None and seen[1] is upright
    np.testing.assert_array_equal(res.q_opt, upright)
    assert pt.reference_multistart(p, arms_optimum=False).q_opt is p.q_init
    # a failed start is never chosen, however low its cost
    monkeypatch.setattr(
        pt, "solve_reference",
        lambda problem, x_start=None, **kw: PostureResult(
            problem, p.q_init if x_start is None else upright,
            "converged" if x_start is None else "solver_failure", "", 1, 0.0, "reference",
        ),
    )  # fmt: skip
    np.testing.assert_array_equal(pt.reference_multistart(p).q_opt, p.q_init)
