"""Scenario files: schema validation, shipped scenarios, subject and scene resolution."""

from __future__ import annotations

import copy
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from ergotasks.exceptions import ScenarioError
from ergotasks.human.arm import JOINT_LIMITS
from ergotasks.io.recording import write_csv
from ergotasks.io.synthetic import synthetic_cocarry
from ergotasks.posture.problem import DEFAULTS, PostureProblem
from ergotasks.scenario import (
    DEFAULT_POSTURE_DEG,
    HeightSubject,
    JointAnglesSubject,
    MarkersSubject,
    Pose,
    RecordingSubject,
    load,
    loads,
    parse_override,
    resolve,
    resolve_subject,
)
from ergotasks.scenario.loader import KEYS
from ergotasks.scenario.schema import (
    HUMAN_GRASP_MISMATCH,
    quaternion_from_rotation,
    rotation_from_quaternion,
    rotation_from_rpy,
)
from tests.conftest import DEMO_CSV, REPO, require_shared

SCENARIOS = REPO / "scenarios"
SHIPPED = sorted(SCENARIOS.glob("*.yaml"))
RECORDING_KEY = "subject.recording.file"

BASE = {
    "subject": {"height": 1.74},
    "object": {
        "shape": "box",
        "size": [0.6, 0.4, 0.3],
        "mass": 3.0,
        "human_grasps": {"left": [-0.22, 0.25, -0.05], "right": [-0.22, -0.25, -0.05]},
    },
}
DELETE = object()


def scenario_text(updates: dict | None = None) -> str:
    """BASE with dotted-key updates (DELETE removes a key), as YAML."""
    data = copy.deepcopy(BASE)
    for key, value in (updates or {}).items():
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        if value is DELETE:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = value
    return yaml.safe_dump(data, sort_keys=False)


@pytest.fixture(scope="module")
def synthetic_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 720-frame synthetic recording (6 s at 120 Hz) written as CSV."""
    rec, _, _ = synthetic_cocarry(height=1.74)
    return write_csv(rec, tmp_path_factory.mktemp("rec") / "synthetic.csv")


def load_shipped(path: Path, csv: Path):
    overrides = {RECORDING_KEY: str(csv)} if path.name == "recording_frame.yaml" else None
    return load(path, overrides)


# ------------------------------------------------------------------------------ shipped files
def test_every_expected_scenario_is_shipped() -> None:
    names = {p.stem for p in SHIPPED}
    expected = {
        "default",
        "recording_frame",
        "hhc_side_table_a",
        "hhc_side_table_b",
        "hhc_side_table_c",
        "hhc_wooden_screen",
        "hhc_logistics_box_15kg",
        "hrc_box_I_A",
        "hrc_box_II_A",
        "hrc_box_III_A",
        "hrc_side_table",
        "hrc_corner_table",
    }
    assert expected <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_scenario_starts_with_a_comment(path: Path) -> None:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# ") and len(first) > 20


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_scenario_resolves_consistently(path: Path, synthetic_csv: Path) -> None:
    scenario = load_shipped(path, synthetic_csv)
    assert scenario.name == path.stem
    scene = resolve(scenario)
    q = scene.subject.q
    lo = np.tile(JOINT_LIMITS[:, 0], 2)
    hi = np.tile(JOINT_LIMITS[:, 1], 2)
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    assert scene.subject.ik_residual < 1e-6
    # The human grasps, placed by the object pose, sit on the wrists.
    gaps = np.linalg.norm(scene.human_grasps_world() - scene.wrists, axis=1)
    assert np.all(gaps <= HUMAN_GRASP_MISMATCH + 1e-9)
    # Every grasp lies on the object within the tolerance.
    obj = scenario.object
    for side in ("left", "right"):
        assert obj.outside_distance(scene.human_grasps.side(side)) <= obj.grasp_tolerance
        assert obj.outside_distance(scene.robot_grasps.side(side).position) <= obj.grasp_tolerance
    # Robot hands are the object pose times the robot grasps.
    for i, side in enumerate(("left", "right")):
        np.testing.assert_allclose(
            scene.robot_ee_init[i],
            scene.object_pose @ scene.robot_grasps.side(side).matrix,
            atol=1e-12,
        )
    # The object is above the floor and in front of the human, the robot beyond it.
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    world = (0.5 * corners * obj.size) @ scene.object_pose[:3, :3].T + scene.object_pose[:3, 3]
    assert world[:, 2].min() > 0.1
    assert world[:, 0].min() > 0.1
    assert world[:, 0].max() < scenario.robot.base_position[0]
    # The initial posture satisfies eq. 8's constraints.
    problem = PostureProblem(scene.subject.model, q, **scenario.optimization.problem_kwargs())
    assert problem.is_feasible(q)


@pytest.fixture(scope="module")
def curi():
    """The default CURI model (base at the origin, yaw 0, torso 1 m)."""
    from ergotasks.robot.model import CuriModel

    return CuriModel()


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_scenario_robot_hands_are_reachable(path: Path, synthetic_csv: Path, curi) -> None:
    from ergotasks.robot.ik import solve_ik as robot_ik

    scene = resolve(load_shipped(path, synthetic_csv))
    if scene.scenario.robot.torso_length == 1.0:  # the default CURI model, in its base frame
        left, right = scene.robot_ee_in_base()
        model = curi
    else:  # this scenario's own CURI, placed in the scene frame
        from ergotasks.robot import CuriModel, CuriParams

        params = CuriParams.default().replace(**scene.scenario.robot.curi_params_kwargs())
        model = CuriModel(params)
        left, right = scene.robot_ee_init
    result = robot_ik(model, {"left": left, "right": right}, restarts=2)
    assert result.reachable, result.describe()


def test_shipped_subject_heights_span_the_paper_subjects(synthetic_csv: Path) -> None:
    heights = {}
    for path in SHIPPED:
        s = load_shipped(path, synthetic_csv).subject
        if isinstance(s, HeightSubject | JointAnglesSubject):
            heights[path.stem] = s.height
    assert {1.60, 1.74, 1.88} <= set(heights.values())
    hrc = {heights[k] for k in heights if k.startswith("hrc_")}
    assert hrc == {1.60, 1.74, 1.88}


def test_hhc_scenarios_do_not_simulate(synthetic_csv: Path) -> None:
    for path in SHIPPED:
        scenario = load_shipped(path, synthetic_csv)
        assert scenario.simulation.enabled == (not path.stem.startswith("hhc_"))


def test_recording_frame_on_the_shared_demo_recording() -> None:
    csv = require_shared(DEMO_CSV)
    scene = resolve(load(SCENARIOS / "recording_frame.yaml", {RECORDING_KEY: str(csv)}))
    assert scene.subject.kind == "recording"
    # Segment lengths of the demo skeleton (shared/data/README.md).
    assert scene.subject.model.left.upper_arm == pytest.approx(0.2748, abs=1e-3)
    assert scene.subject.model.left.forearm == pytest.approx(0.2589, abs=1e-3)
    assert scene.subject.ik_residual < 1e-9


def test_markers_subject_maps_back_to_its_markers() -> None:
    scenario = load(SCENARIOS / "hhc_side_table_b.yaml")
    assert isinstance(scenario.subject, MarkersSubject)
    subj = resolve_subject(scenario)
    pts = subj.points()
    for side in ("left", "right"):
        np.testing.assert_allclose(
            subj.to_capture(pts[side].wrist),
            scenario.subject.markers[f"{side}_wrist"],
            atol=1e-4,
        )
        np.testing.assert_allclose(
            subj.to_capture(pts[side].elbow),
            scenario.subject.markers[f"{side}_elbow"],
            atol=1e-4,
        )
    # The markers were made from a 1.88 m model: its lengths and shoulder height come back.
    assert subj.height == pytest.approx(1.88, abs=2e-3)
    assert subj.shoulder_height == pytest.approx(0.818 * 1.88, abs=2e-3)
    np.testing.assert_allclose(np.degrees(subj.q_left), [15, 45, 0, 25], atol=0.05)
    np.testing.assert_allclose(np.degrees(subj.q_right), [10, 10, 0, -20], atol=0.05)


# ------------------------------------------------------------------------------ round trips
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_to_dict_round_trips(path: Path, synthetic_csv: Path) -> None:
    scenario = load_shipped(path, synthetic_csv)
    text = yaml.safe_dump(scenario.to_dict())
    again = loads(text, str(path))
    assert again == scenario
    json.dumps(scenario.to_dict(), allow_nan=False)  # strict JSON for reports
    json.dumps(resolve(scenario).to_dict(), allow_nan=False)


def test_to_dict_keeps_every_controller_gain_and_bound() -> None:
    """Non-default values of every gain and bound survive the round trip (and reach reports)."""
    bounds = {k: 2.0 + i for i, k in enumerate(KEYS["controller.bounds"])}
    gains = {k: 3.0 + i for i, k in enumerate(KEYS["controller.gains"])}
    s = loads(scenario_text({"controller.bounds": bounds, "controller.gains": gains}))
    out = s.to_dict()["controller"]
    assert out["bounds"] == bounds and out["gains"] == gains
    assert loads(yaml.safe_dump(s.to_dict())) == s


def test_readme_documents_every_key() -> None:
    readme = (SCENARIOS / "README.md").read_text()
    for section, keys in KEYS.items():
        if section in ("subject.markers", "subject.recording.markers"):
            continue  # the six joint-centre names, listed once
        for key in keys:
            assert f"`{key}" in readme or f".{key}`" in readme, (section, key)


def test_readme_lists_the_current_posture_defaults() -> None:
    readme = (SCENARIOS / "README.md").read_text()
    for key in ("alpha", "beta", "gamma", "m0", "eps", "variant", "reading"):
        m = re.search(rf'`DEFAULTS\["{key}"\]` \(([^)]+)\)', readme)
        assert m, key
        assert m.group(1) == str(DEFAULTS[key]), (key, m.group(1), DEFAULTS[key])


# ------------------------------------------------------------------------------ defaults, types
def test_defaults_of_a_minimal_scenario() -> None:
    s = loads(scenario_text(), "minimal.yaml")
    assert s.name == "minimal"
    assert isinstance(s.subject, HeightSubject)
    assert s.subject.q_left_deg == DEFAULT_POSTURE_DEG
    assert s.robot.base_position == (1.2, 0.0, 0.0) and s.robot.base_yaw == pytest.approx(math.pi)
    assert s.optimization.alpha == DEFAULTS["alpha"]
    assert s.optimization.variant == DEFAULTS["variant"]
    assert s.optimization.load_direction == (0.0, 0.0, 1.0)
    assert s.object.human_load_share == 0.5
    assert s.controller.bounds.u_max == 60.0
    assert s.controller.mpic_params_kwargs()["input_limit"] == (60.0,) * 3 + (600.0,) * 3
    assert s.simulation.disturbances == ()


def test_ints_become_floats_and_exponents_are_numbers() -> None:
    s = loads(
        scenario_text({"object.mass": 3, "controller.dt": "PLACEHOLDER"}).replace(
            "PLACEHOLDER", "1e-2"
        )
    )
    assert isinstance(s.object.mass, float) and s.object.mass == 3.0
    assert s.controller.dt == pytest.approx(0.01)
    assert all(isinstance(v, float) for v in s.object.size)


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("1.5e1", 15.0),
        ("1.0e12", 1e12),
        ("1e-3", 1e-3),
        ("1E3", 1e3),
        (".5", 0.5),
        ("-.5", -0.5),
        ("-2.E3", -2e3),
        ("+1.5E+1", 15.0),
        ("3.", 3.0),
        ("1_000.5", 1000.5),
        ("-.inf", -math.inf),
        ("7", 7),
        ("-7", -7),
        ("010", 10),
        ("1_000", 1000),
        ("0x1F", 31),
        ("0o17", 15),
        ("1:30", "1:30"),
        ("1e", "1e"),
        ("e3", "e3"),
        ("1.2.3", "1.2.3"),
    ],
)
def test_numbers_in_every_ordinary_form(text: str, value: object) -> None:
    key, got = parse_override(f"x={text}")
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize("text", ["1.5e1", "1.0e1", ".5e2", "15."])
def test_float_forms_are_accepted_where_a_number_is_expected(text: str) -> None:
    yaml_text = scenario_text({"object.mass": "PLACEHOLDER"}).replace("PLACEHOLDER", text)
    assert loads(yaml_text).object.mass == float(text)


def test_sexagesimal_is_not_a_number() -> None:
    yaml_text = scenario_text({"object.mass": "PLACEHOLDER"}).replace("PLACEHOLDER", "1:30")
    with pytest.raises(ScenarioError, match=r"object\.mass: must be a number \(kg\), got '1:30'"):
        loads(yaml_text, "bad.yaml")


def _bomb(levels: int, width: int = 9) -> str:
    """A YAML list under ``name`` whose aliases expand to width**levels strings."""
    inner = "&a0 [" + ", ".join(['"x"'] * width) + "]"
    for k in range(1, levels):
        inner = f"&a{k} [{inner}, " + ", ".join([f"*a{k - 1}"] * (width - 1)) + "]"
    return scenario_text().replace("subject:", f"name: {inner}\nsubject:", 1)


@pytest.mark.parametrize("levels", [6, 9])
def test_alias_bomb_is_refused_before_it_is_expanded(levels: int) -> None:
    text = _bomb(levels)  # 9**9: the expanded value would not fit in memory
    assert len(text) < 1000
    with pytest.raises(ScenarioError) as err:
        loads(text, "bad.yaml")
    msg = str(err.value)
    assert msg.startswith("bad.yaml:1: YAML aliases expand to more than 100000 values")
    assert len(msg) < 300 and "\n" not in msg


def test_a_few_aliases_and_merge_keys_are_fine() -> None:
    text = scenario_text() + (
        "controller: {gains: {stiffness: &k 300, coupling_stiffness: *k}}\n"
        "robot: {base: {<<: &b {position: [1.3, 0.0, 0.0]}, yaw: 3.0}}\n"
    )
    s = loads(text, "ok.yaml")
    assert s.controller.gains.stiffness == s.controller.gains.coupling_stiffness == 300.0
    assert s.robot.base_position == (1.3, 0.0, 0.0) and s.robot.base_yaw == 3.0
    text = _bomb(2).replace("name: &a1", "description: &a1")
    with pytest.raises(ScenarioError, match=r"^bad\.yaml:1: description: must be text, got \[\["):
        loads(text, "bad.yaml")


def test_recursive_alias_is_refused() -> None:
    text = scenario_text().replace("subject:", "name: &r [*r]\nsubject:", 1)
    with pytest.raises(ScenarioError, match=r"^bad\.yaml:1: recursive YAML alias"):
        loads(text, "bad.yaml")


def test_deep_nesting_is_refused() -> None:
    text = scenario_text().replace("subject:", "name: " + "[" * 5000 + "]" * 5000 + "\nsubject:")
    with pytest.raises(ScenarioError, match=r"^bad\.yaml: YAML nested too deeply"):
        loads(text, "bad.yaml")


@pytest.mark.parametrize(
    ("update", "fragment"),
    [
        ({"name": "x" * 100_000}, "name: must be a plain file name"),
        ({"name": ["y" * 1000] * 1000}, "name: must be text, got ['yyyy"),
        ({"object.shape": "z" * 100_000}, "object.shape: must be one of box, table"),
        ({"object.m" + "a" * 100_000: 1}, "unknown key 'maaaa"),
        ({"description": {"k" * 100_000: 1}}, "description: must be text, got a mapping"),
    ],
)
def test_error_messages_are_one_short_line(update: dict, fragment: str) -> None:
    with pytest.raises(ScenarioError) as err:
        loads(scenario_text(update), "bad.yaml")
    msg = str(err.value)
    assert fragment in msg and len(msg) <= 600 and "\n" not in msg


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        ("1" * 400, "an integer of 400 digits; numbers in a scenario have at most 30"),
        ("2026-13-45", "a YAML value cannot be read: month must be in 1..12"),
        ('!!float "x"', "a YAML value cannot be read: could not convert string to float"),
        ("!!python/object:os.system {}", "YAML syntax error: could not determine a constructor"),
        ("1e400", "object.mass: must be a finite number (kg), got inf"),
    ],
)
def test_unreadable_values_are_scenario_errors(value: str, fragment: str) -> None:
    text = scenario_text({"object.mass": "PLACEHOLDER"}).replace("PLACEHOLDER", value)
    with pytest.raises(ScenarioError) as err:
        loads(text, "bad.yaml")
    assert fragment in str(err.value) and str(err.value).startswith("bad.yaml")


def test_null_means_default() -> None:
    s = loads(scenario_text({"object.human_load_share": None, "controller.bounds": {"tube": None}}))
    assert s.object.human_load_share == 0.5 and s.controller.bounds.tube == 0.05
    s = loads(scenario_text({"controller.bounds": {"tube": float("inf")}}))
    assert math.isinf(s.controller.bounds.tube)


def test_load_direction_is_normalised() -> None:
    s = loads(scenario_text({"optimization.load_direction": [0, 0, -2]}))
    assert s.optimization.load_direction == (0.0, 0.0, -1.0)


def test_disturbances_are_typed_and_sorted() -> None:
    s = loads(
        scenario_text(
            {
                "simulation.disturbances": [
                    {"type": "qp_timeout", "time": 3.0, "duration": 0.1},
                    {
                        "type": "push",
                        "time": 1,
                        "duration": 0.2,
                        "target": "object",
                        "force": [0, 0, -5],
                    },
                    {"type": "load_share", "time": 2.0, "share": 0.8},
                ]
            }
        )
    )
    types = [d.type for d in s.simulation.disturbances]
    assert types == ["push", "load_share", "qp_timeout"]
    assert s.simulation.disturbances[0].force == (0.0, 0.0, -5.0)
    assert s.simulation.disturbances[1].duration == 0.0


def test_parameter_helpers_build_the_library_objects() -> None:
    s = loads(
        scenario_text(
            {
                "controller.gains": {"stiffness": [100, 100, 100, 10, 10, 10]},
                "controller.bounds": {"u_max": 50},
            }
        )
    )
    from robots.curi.build import CuriParams

    params = CuriParams(**s.robot.curi_params_kwargs())
    assert params.torso_position == pytest.approx((1.2, 0.0, 0.0))
    from ergotasks.control import mpic

    kwargs = s.controller.mpic_params_kwargs()
    mp = mpic.MPICParams(**kwargs)
    assert mp.horizon == 20
    np.testing.assert_allclose(mp.input_limit, [50.0] * 3 + [600.0] * 3)
    np.testing.assert_allclose(kwargs["stiffness"], [100, 100, 100, 10, 10, 10])


# ------------------------------------------------------------------------------ malformed files
MALFORMED = [
    (
        "unknown_key_suggestion",
        scenario_text({"object.mas": 3}),
        "object.mas: unknown key 'mas' (did you mean 'mass'?)",
    ),
    (
        "unknown_section_suggestion",
        scenario_text({"optimisation": {}}),
        "did you mean 'optimization'?",
    ),
    (
        "wrong_type",
        scenario_text({"object.mass": "heavy"}),
        "object.mass: must be a number (kg), got 'heavy' (a string)",
    ),
    ("negative_mass", scenario_text({"object.mass": -3}), "object.mass: must be a number > 0 kg"),
    (
        "height_zero",
        scenario_text({"subject.height": 0}),
        "subject.height: must be a number in [0.5, 2.5] m, got 0",
    ),
    (
        "eps_negative",
        scenario_text({"optimization.eps": -0.01}),
        "optimization.eps: must be a number >= 0 m, got -0.01",
    ),
    (
        "robot_grasp_off_object",
        scenario_text(
            {
                "object.robot_grasps": {
                    "left": {"position": [0.5, -0.2, 0.0]},
                    "right": {"position": [0.2, 0.2, 0.0]},
                }
            }
        ),
        "object.robot_grasps.left: grasp point off the object",
    ),
    (
        "human_grasp_off_object",
        scenario_text({"object.human_grasps.left": [-0.22, 0.4, 0.0]}),
        "object.human_grasps.left: grasp point off the object",
    ),
    (
        "bad_variant",
        scenario_text({"optimization.variant": "papr"}),
        "optimization.variant: must be one of paper, linear, banded, got 'papr' (did you mean",
    ),
    (
        "two_subject_kinds",
        scenario_text({"subject.markers": {"left_wrist": [0, 0, 0]}}),
        "subject: two subject kinds at once (height and markers)",
    ),
    (
        "missing_file",
        scenario_text({"subject": {"recording": {"file": "nope.csv", "frame": 0}}}),
        "subject.recording.file: recording file not found",
    ),
    (
        "yaml_syntax_line",
        "subject:\n  height: 1.74\n object: [\n",
        "bad.yaml:3:2: YAML syntax error",
    ),
    ("top_level_list", "- subject\n- object\n", "the top level must be a mapping of sections"),
    ("nul_character", "\x00name: x\n", "YAML error: unacceptable character #x0000"),
    ("bom_then_tab", "\ufeffsubject:\n\theight: 1\n", "YAML syntax error"),
    ("empty_file", "", "empty scenario"),
    (
        "horizon_zero",
        scenario_text({"controller.horizon": 0}),
        "controller.horizon: must be an integer in [1, 200], got 0",
    ),
    (
        "horizon_huge",
        scenario_text({"controller.horizon": 100000}),
        "controller.horizon: must be an integer in [1, 200], got 100000",
    ),
    (
        "horizon_memory",
        scenario_text({"controller.horizon": 199}),
        "controller.horizon: this run would allocate about 1.0 GiB (simulation 6 s / 0.001 s, "
        "controller horizon 199 x dim 6); at most 1 GiB",
    ),
    (
        "move_blocks_huge",
        scenario_text({"controller.move_blocks": 10**9}),
        "controller.move_blocks: must be an integer in [1, 200], got 1000000000",
    ),
    (
        "controller_dt_huge",
        scenario_text({"controller.dt": 5.0}),
        "controller.dt: must be a number in (0, 1] s, got 5.0",
    ),
    (
        "sim_dt_tiny",
        scenario_text({"simulation.dt": 1.0e-9}),
        "simulation.dt: must be a number in [1e-05, 0.1] s, got 1e-09",
    ),
    (
        "sim_duration_huge",
        scenario_text({"simulation.duration": 1.0e9}),
        "simulation.duration: must be a number in (0, 600] s, got 1000000000.0",
    ),
    (
        "sim_steps",
        scenario_text({"simulation.duration": 300.0, "simulation.dt": 1e-4, "controller.dt": 1e-3}),
        "simulation.dt: simulation.duration / simulation.dt = 300 s / 0.0001 s = 3000000 steps; "
        "at most 200000",
    ),
    (
        "reference_duration_huge",
        scenario_text({"reference.duration": 1e7}),
        "reference.duration: must be a number in (0, 600] s",
    ),
    (
        "too_many_disturbances",
        scenario_text(
            {
                "simulation.disturbances": [{"type": "qp_timeout", "time": 1.0, "duration": 0.1}]
                * 101
            }
        ),
        "simulation.disturbances: 101 items; at most 100",
    ),
    (
        "horizon_float",
        scenario_text({"controller.horizon": 2.5}),
        "controller.horizon: must be an integer, got 2.5",
    ),
    (
        "bool_as_number",
        scenario_text({"object.mass": True}),
        "object.mass: must be a number (kg), got true (a boolean)",
    ),
    (
        "zero_load_direction",
        scenario_text({"optimization.load_direction": [0, 0, 0]}),
        "optimization.load_direction: the load direction must be a non-zero vector",
    ),
    (
        "unknown_disturbance",
        scenario_text({"simulation.disturbances": [{"type": "shove", "time": 1.0}]}),
        "simulation.disturbances[0].type: unknown disturbance type 'shove'; valid types: push",
    ),
    (
        "disturbance_after_end",
        scenario_text(
            {
                "simulation.duration": 2.0,
                "simulation.disturbances": [{"type": "qp_timeout", "time": 3.0, "duration": 0.1}],
            }
        ),
        "simulation.disturbances[0].time: 3 s is not before the end of the simulation",
    ),
    (
        "duplicate_key",
        "subject:\n  height: 1.74\n  height: 1.80\n",
        "bad.yaml:3: duplicate key 'height' (first on line 2)",
    ),
    (
        "joint_angle_out_of_limits",
        scenario_text({"subject.joint_angles_deg": {"left": [0, 0, 0, 80], "right": [0, 0, 0, 0]}}),
        "subject.joint_angles_deg.left: q4 = 80 deg is outside its joint limits [-90, 60] deg",
    ),
    (
        "joint_angles_without_height",
        scenario_text(
            {"subject": {"joint_angles_deg": {"left": [0, 0, 0, 0], "right": [0, 0, 0, 0]}}}
        ),
        "needs subject.height",
    ),
    (
        "size_two_numbers",
        scenario_text({"object.size": [0.6, 0.4]}),
        "object.size: must be a list of 3 numbers (m), got 2 items",
    ),
    (
        "size_zero_edge",
        scenario_text({"object.size": [0.6, 0.4, 0]}),
        "object.size[2]: must be a number > 0 m, got 0",
    ),
    (
        "load_share_above_one",
        scenario_text({"object.human_load_share": 1.5}),
        "object.human_load_share: must be a number in [0, 1], got 1.5",
    ),
    ("missing_subject", scenario_text({"subject": DELETE}), "subject: required key missing"),
    (
        "null_file_without_override",
        scenario_text({"subject": {"recording": {"file": None, "frame": 0}}}),
        "takes its recording from the command line",
    ),
    (
        "controller_faster_than_sim",
        scenario_text({"controller.dt": 0.0001}),
        "controller.dt: 0.0001 s is shorter than simulation.dt 0.001 s",
    ),
    (
        "two_orientations",
        scenario_text(
            {
                "object.pose": {
                    "position": [0.5, 0, 1.2],
                    "rpy": [0, 0, 0],
                    "quaternion_wxyz": [1, 0, 0, 0],
                }
            }
        ),
        "object.pose.quaternion_wxyz: give the orientation once",
    ),
    (
        "zero_quaternion",
        scenario_text(
            {"object.pose": {"position": [0.5, 0, 1.2], "quaternion_wxyz": [0, 0, 0, 0]}}
        ),
        "must be a non-zero quaternion",
    ),
    (
        "bad_shape",
        scenario_text({"object.shape": "sphere"}),
        "object.shape: must be one of box, table, corner_table, screen, got 'sphere'",
    ),
    (
        "bad_backend",
        scenario_text({"optimization.backend": "ipopt"}),
        "optimization.backend: must be one of placo, mink, reference",
    ),
    (
        "up_with_height",
        scenario_text({"subject.up": [0, 1, 0]}),
        "subject.up: only for markers or recording subjects",
    ),
    (
        "name_parent_traversal",
        scenario_text({"name": "../../x"}),
        "name: must be a plain file name: 1 to 100 letters, digits, '-', '_' or '.', not "
        "starting with '.'; got '../../x'",
    ),
    ("name_absolute", scenario_text({"name": "/abs/x"}), "name: must be a plain file name"),
    ("name_backslash", scenario_text({"name": "a\\b"}), "name: must be a plain file name"),
    ("name_dot", scenario_text({"name": "."}), "name: must be a plain file name"),
    ("name_dotdot", scenario_text({"name": ".."}), "name: must be a plain file name"),
    ("name_hidden", scenario_text({"name": ".x"}), "name: must be a plain file name"),
    ("name_space", scenario_text({"name": "a b"}), "name: must be a plain file name"),
    ("name_empty", scenario_text({"name": ""}), "name: must be a plain file name"),
    ("name_nul", scenario_text({"name": "a\0b"}), "name: must be a plain file name"),
    ("name_too_long", scenario_text({"name": "x" * 101}), "name: must be a plain file name"),
    ("name_number", scenario_text({"name": 5}), "name: must be text, got 5 (a number)"),
    (
        "ee_init_without_orientation",
        scenario_text(
            {
                "robot.ee_init": {
                    "left": {"position": [0.8, -0.2, 1.3]},
                    "right": {"position": [0.8, 0.2, 1.3]},
                }
            }
        ),
        "robot.ee_init.left: needs an orientation",
    ),
]


@pytest.mark.parametrize(
    ("text", "fragment"), [c[1:] for c in MALFORMED], ids=[c[0] for c in MALFORMED]
)
def test_malformed_scenario_is_rejected(
    text: str, fragment: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError) as err:
        loads(text, "bad.yaml")
    assert fragment in str(err.value)
    assert str(err.value).startswith("bad.yaml")


@pytest.mark.parametrize("name", ["a", "default", "hrc_box_I_A", "v1.2-b_3", "x" * 100])
def test_plain_names_are_accepted(name: str) -> None:
    assert loads(scenario_text({"name": name}), "bad.yaml").name == name


def test_default_name_from_a_file_name_that_is_not_plain() -> None:
    with pytest.raises(ScenarioError, match=r"^my scenario\.yaml:1: name: not given, and the file"):
        loads(scenario_text(), "my scenario.yaml")
    assert loads(scenario_text(), "dir with space/ok.yaml").name == "ok"


def test_memory_estimate_of_the_shipped_scenarios_is_far_below_the_cap(synthetic_csv) -> None:
    from ergotasks.scenario.loader import MAX_MEMORY, memory_estimate

    for path in SHIPPED:
        s = load_shipped(path, synthetic_csv)
        assert memory_estimate(s.controller, s.simulation) < MAX_MEMORY / 10


def test_the_largest_accepted_sizes_load() -> None:
    s = loads(
        scenario_text(
            {
                "controller.horizon": 200,
                "controller.dim": 3,
                "simulation.duration": 200.0,
                "simulation.dt": 1e-3,
            }
        )
    )
    assert s.controller.horizon == 200 and s.simulation.duration == 200.0
    s = loads(scenario_text({"controller.horizon": 200, "simulation.enabled": False}))
    assert s.controller.horizon == 200


def test_malformed_table_is_large_enough() -> None:
    assert len(MALFORMED) >= 15


def test_error_names_the_line_of_the_key() -> None:
    text = scenario_text({"object.mass": -3})
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.strip().startswith("mass:"))
    with pytest.raises(ScenarioError, match=rf"^bad\.yaml:{line}: object\.mass:"):
        loads(text, "bad.yaml")


def _csv_scenario(csv: Path, **recording) -> str:
    return scenario_text(
        {
            "subject": {"recording": {"file": str(csv), **recording}},
            "object.human_grasps": DELETE,
            "object.size": [0.8, 0.9, 0.8],
        }
    )


RESOLVE_ERRORS = [
    ("frame_out_of_range", {"frame": 5000}, "subject.recording.frame: frame 5000 out of range"),
    ("negative_frame_out_of_range", {"frame": -721}, "frame -721 out of range: "),
]


@pytest.mark.parametrize(
    ("recording", "fragment"), [c[1:] for c in RESOLVE_ERRORS], ids=[c[0] for c in RESOLVE_ERRORS]
)
def test_recording_frame_errors_at_resolve(
    recording: dict, fragment: str, synthetic_csv: Path
) -> None:
    scenario = loads(_csv_scenario(synthetic_csv, **recording), "bad.yaml")
    with pytest.raises(ScenarioError, match=re.escape(fragment)):
        resolve(scenario)


def test_millimetre_recording_names_the_file(synthetic_csv: Path, tmp_path: Path) -> None:
    from ergotasks.io.recording import Recording, read_csv

    rec = read_csv(synthetic_csv)
    mm = write_csv(
        Recording(rec.time, {k: 1000.0 * v for k, v in rec.markers.items()}, "mm"),
        tmp_path / "mm.csv",
    )
    with pytest.raises(ScenarioError) as err:
        resolve(loads(_csv_scenario(mm, frame=0), "bad.yaml"))
    msg = str(err.value)
    assert msg.startswith(f"bad.yaml: subject.recording: {mm}: ") and msg.count(str(mm)) == 1
    assert "looks like millimetres" in msg, msg


def test_negative_frame_counts_from_the_end(synthetic_csv: Path) -> None:
    a = resolve_subject(loads(_csv_scenario(synthetic_csv, frame=-1)))
    b = resolve_subject(loads(_csv_scenario(synthetic_csv, frame=719)))
    np.testing.assert_array_equal(a.q, b.q)


def test_recording_subject_reproduces_the_generating_angles(synthetic_csv: Path) -> None:
    rec, q_l, q_r = synthetic_cocarry(height=1.74)
    subj = resolve_subject(loads(_csv_scenario(synthetic_csv, frame=300)))
    np.testing.assert_allclose(subj.q_left, q_l[300], atol=1e-6)
    np.testing.assert_allclose(subj.q_right, q_r[300], atol=1e-6)
    assert subj.height == pytest.approx(1.74, abs=1e-3)


def test_human_grasps_that_do_not_fit_the_wrists() -> None:
    s = loads(
        scenario_text(
            {"object.human_grasps": {"left": [-0.2, 0.2, 0.0], "right": [-0.2, -0.2, 0.0]}}
        ),
        "bad.yaml",
    )
    with pytest.raises(
        ScenarioError,
        match="grasp points are 0.400 m apart but the initial wrists are 0.502 m apart",
    ):
        resolve(s)


def test_given_pose_far_from_the_wrists() -> None:
    s = loads(scenario_text({"object.pose": {"position": [0.8, 0.0, 1.3]}}), "bad.yaml")
    with pytest.raises(
        ScenarioError,
        match=r"object\.human_grasps\.left: the grasp point, placed "
        "by the object pose, is",
    ):
        resolve(s)


def test_unreachable_markers() -> None:
    # Elbow bent backwards: the wrist behind the upper arm needs q4 < -90 deg.
    markers = {
        "left_shoulder": [0, 0.2, 1.4],
        "left_elbow": [0, 0.2, 1.1],
        "left_wrist": [-0.25, 0.2, 1.0],
        "right_shoulder": [0, -0.2, 1.4],
        "right_elbow": [0, -0.2, 1.1],
        "right_wrist": [0.25, -0.2, 1.1],
    }
    s = loads(scenario_text({"subject": {"markers": markers}}), "bad.yaml")
    with pytest.raises(ScenarioError, match="from the closest posture inside the joint limits"):
        resolve_subject(s)


def test_robot_hands_and_grasps_that_disagree() -> None:
    hand = {"position": [2.0, 0.0, 1.3], "rpy": [0, 0, 0]}
    s = loads(
        scenario_text(
            {
                "object.robot_grasps": {
                    "left": {"position": [0.2, -0.2, 0.0]},
                    "right": {"position": [0.2, 0.2, 0.0]},
                },
                "robot.ee_init": {"left": hand, "right": hand},
            }
        ),
        "bad.yaml",
    )
    with pytest.raises(ScenarioError, match=r"robot\.ee_init\.left: disagrees with"):
        resolve(s)


# ------------------------------------------------------------------------------ derivations
def test_object_centred_between_the_wrists_without_grasps() -> None:
    scene = resolve(loads(scenario_text({"object.human_grasps": DELETE})))
    np.testing.assert_allclose(scene.object_pose[:3, 3], scene.wrists.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(scene.object_pose[:3, :3], np.eye(3))
    np.testing.assert_allclose(scene.human_grasps_world(), scene.wrists, atol=1e-12)


def test_given_pose_gives_human_grasps_at_the_wrists() -> None:
    base = resolve(loads(scenario_text()))
    pose = {"position": base.object_pose[:3, 3].tolist(), "rpy": [0.0, 0.0, 0.0]}
    scene = resolve(loads(scenario_text({"object.pose": pose, "object.human_grasps": DELETE})))
    np.testing.assert_allclose(scene.human_grasps_world(), scene.wrists, atol=1e-12)
    np.testing.assert_allclose(
        scene.human_grasps.as_array(), base.human_grasps.as_array(), atol=2 * HUMAN_GRASP_MISMATCH
    )


def test_derived_pose_turns_the_grasp_vector_onto_the_wrists() -> None:
    scene = resolve(load(SCENARIOS / "hrc_box_II_A.yaml"))
    g = scene.human_grasps.as_array()
    v_obj = scene.object_pose[:3, :3] @ (g[0] - g[1])
    v_w = scene.wrists[0] - scene.wrists[1]
    cos = v_obj @ v_w / np.linalg.norm(v_obj) / np.linalg.norm(v_w)
    assert cos == pytest.approx(1.0, abs=1e-12)
    assert np.linalg.det(scene.object_pose[:3, :3]) == pytest.approx(1.0)


def test_robot_grasps_derived_from_given_hands() -> None:
    base = resolve(loads(scenario_text()))
    hands = {
        side: {
            "position": ee[:3, 3].tolist(),
            "quaternion_wxyz": list(quaternion_from_rotation(ee[:3, :3])),
        }
        for side, ee in zip(("left", "right"), base.robot_ee_init, strict=True)
    }
    scene = resolve(loads(scenario_text({"robot.ee_init": hands})))
    for side in ("left", "right"):
        np.testing.assert_allclose(
            scene.robot_grasps.side(side).matrix, base.robot_grasps.side(side).matrix, atol=1e-9
        )


def test_default_robot_grasps_face_into_the_object() -> None:
    s = loads(scenario_text())
    grasps = s.object.default_robot_grasps()
    # Robot left hand on the -y face (the robot faces the human), approach axes inward.
    assert grasps.left.position[1] == pytest.approx(-0.2)
    np.testing.assert_allclose(grasps.left.rotation[:, 2], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(grasps.right.rotation[:, 2], [0, -1, 0], atol=1e-12)
    for g in (grasps.left, grasps.right):
        np.testing.assert_allclose(g.rotation[:, 0], [-1, 0, 0], atol=1e-12)
        assert np.linalg.det(g.rotation) == pytest.approx(1.0)


def test_tables_are_held_at_the_top() -> None:
    s = loads(scenario_text({"object.shape": "table", "object.size": [0.5, 0.5, 0.55]}))
    assert s.object.default_robot_grasps().left.position[2] == pytest.approx(0.255)


# ------------------------------------------------------------------------------ overrides
def test_override_relative_path_is_relative_to_cwd(
    synthetic_csv: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(synthetic_csv.parent)
    s = load(SCENARIOS / "recording_frame.yaml", {RECORDING_KEY: synthetic_csv.name})
    assert isinstance(s.subject, RecordingSubject)
    assert s.subject.file == synthetic_csv.resolve()
    assert s.subject.format == "csv" and s.subject.frame == 300
    assert dict(s.overrides) == {RECORDING_KEY: synthetic_csv.name}


def test_file_path_is_relative_to_the_scenario_file(
    synthetic_csv: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "data").mkdir()
    (tmp_path / "scn").mkdir()
    shutil.copy(synthetic_csv, tmp_path / "data" / "rec.csv")
    (tmp_path / "scn" / "s.yaml").write_text(
        scenario_text(
            {
                "subject": {"recording": {"file": "../data/rec.csv", "frame": 1}},
                "object.human_grasps": DELETE,
            }
        )
    )
    monkeypatch.chdir(synthetic_csv.parent)  # not where the file is
    s = load(tmp_path / "scn" / "s.yaml")
    assert s.subject.file == (tmp_path / "data" / "rec.csv").resolve()


def test_recording_frame_without_file_loads_when_files_are_not_required() -> None:
    s = load(SCENARIOS / "recording_frame.yaml", require_files=False)
    assert s.subject.file is None and s.subject.format is None
    with pytest.raises(ScenarioError, match="pass the recording file as the override"):
        resolve_subject(s)


def test_override_of_another_kind_is_two_kinds() -> None:
    with pytest.raises(ScenarioError, match="two subject kinds at once"):
        load(SCENARIOS / "default.yaml", {RECORDING_KEY: "x.csv"})


def test_override_with_unknown_key_is_rejected() -> None:
    with pytest.raises(
        ScenarioError,
        match=r"controller\.horizn: unknown key 'horizn' \(did "
        r"you mean 'horizon'\?\)",
    ):
        load(SCENARIOS / "default.yaml", {"controller.horizn": 5})


def test_override_through_a_scalar_is_rejected() -> None:
    with pytest.raises(ScenarioError, match="name is a string, not a mapping"):
        load(SCENARIOS / "default.yaml", {"name.x": 5})


@pytest.mark.parametrize(
    ("text", "key", "value"),
    [
        ("controller.horizon=10", "controller.horizon", 10),
        ("simulation.enabled=false", "simulation.enabled", False),
        ("controller.dt=1e-3", "controller.dt", 1e-3),
        ("subject.recording.file=run.c3d", "subject.recording.file", "run.c3d"),
        ("optimization.load_direction=[0, 0, -1]", "optimization.load_direction", [0, 0, -1]),
    ],
)
def test_parse_override(text: str, key: str, value: object) -> None:
    assert parse_override(text) == (key, value)


def test_parse_override_needs_an_equal_sign() -> None:
    with pytest.raises(ScenarioError, match="expected key.path=value"):
        parse_override("controller.horizon")


def test_missing_scenario_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="none.yaml: scenario file not found; expected a"):
        load(tmp_path / "none.yaml")


def test_a_directory_is_not_called_not_found(tmp_path: Path) -> None:
    (tmp_path / "d.yaml").mkdir()
    with pytest.raises(ScenarioError, match=r"d\.yaml: is a directory; expected a scenario YAML"):
        load(tmp_path / "d.yaml")


def test_not_a_regular_file() -> None:
    with pytest.raises(ScenarioError, match=r"^/dev/null: not a regular file; expected a scenario"):
        load("/dev/null")


def test_non_utf8_scenario_names_file_line_and_byte(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(
        scenario_text({"description": "PLACEHOLDER"})
        .encode()
        .replace(b"PLACEHOLDER", "caf\u00e9".encode("latin-1"))
    )
    line = next(i for i, t in enumerate(path.read_bytes().splitlines(), 1) if b"caf" in t)
    with pytest.raises(ScenarioError, match=rf"latin1\.yaml:{line}: not UTF-8 text \(byte 0xe9"):
        load(path)


def test_a_huge_file_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    with path.open("wb") as fh:
        fh.truncate(2 << 20)  # sparse: 2 MiB of zero bytes
    with pytest.raises(ScenarioError, match=r"big\.yaml: 2097152 bytes; a scenario file has at"):
        load(path)
    with pytest.raises(ScenarioError, match=r"^x: 2097152 characters; a scenario has at most"):
        loads(" " * (2 << 20), "x")


# ------------------------------------------------------------------------------ rotations
def test_rpy_is_the_urdf_convention(rng: np.random.Generator) -> None:
    for rpy in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        expected = Rotation.from_euler("xyz", rpy).as_matrix()  # extrinsic x, y, z
        np.testing.assert_allclose(rotation_from_rpy(tuple(rpy)), expected, atol=1e-12)


def test_quaternion_round_trip(rng: np.random.Generator) -> None:
    for rot in Rotation.random(50, random_state=1).as_matrix():
        q = quaternion_from_rotation(rot)
        assert q[0] >= 0 and np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(rotation_from_quaternion(q), rot, atol=1e-12)
        x, y, z, w = Rotation.from_matrix(rot).as_quat()
        assert abs(np.dot(q, [w, x, y, z])) == pytest.approx(1.0, abs=1e-12)
    # Near 180 degrees (trace -1) the other branches of the method are used.
    for axis in np.eye(3):
        rot = Rotation.from_rotvec(np.pi * axis).as_matrix()
        np.testing.assert_allclose(
            rotation_from_quaternion(quaternion_from_rotation(rot)), rot, atol=1e-12
        )


def test_pose_matrix_round_trip() -> None:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 2.0]).as_matrix()
    m[:3, 3] = [0.1, 0.2, 0.3]
    np.testing.assert_allclose(Pose.from_matrix(m).matrix, m, atol=1e-12)


def test_quaternion_is_normalised_on_reading() -> None:
    s = loads(
        scenario_text(
            {"object.pose": {"position": [0.5649, 0, 1.328], "quaternion_wxyz": [2, 0, 0, 0]}}
        )
    )
    assert s.object.pose.quaternion_wxyz == (1.0, 0.0, 0.0, 0.0)


# ------------------------------------------------------------------------------ whole body
BODY = {"trunk_flexion": 40.0, "trunk_lateral_bending": -9.0, "left_knee_flexion": 25.0}


def _body_scenario(**updates) -> str:
    return scenario_text({"subject.body_deg": dict(BODY), "optimization.trunk": True, **updates})


def test_body_subject_loads_and_round_trips() -> None:
    s = loads(_body_scenario())
    assert s.optimization.trunk is True and s.optimization.trunk_weight == 10.0
    assert dict(s.subject.body_deg) == BODY
    assert loads(yaml.safe_dump(s.to_dict())) == s
    assert loads(scenario_text()).optimization.trunk is False


TRUNK_ERRORS = [
    ("arms_only_height", {"subject.body_deg": DELETE}, "optimization.trunk: needs a whole-body"),
    ("axis_reading", {"optimization.reading": "axis"}, "optimization.reading: optimization.trunk"),
    ("without_trunk", {"optimization.trunk": DELETE}, "subject.body_deg: a whole body is only"),
    (
        "unknown_joint",
        {"subject.body_deg": {"trunk_flex": 10}},
        "subject.body_deg.trunk_flex: unknown key 'trunk_flex' (did you mean 'trunk_flexion'?)",
    ),
    (
        "outside_limits",
        {"subject.body_deg": {"trunk_flexion": 85}},
        "subject.body_deg.trunk_flexion: must be",
    ),
    ("not_bool", {"optimization.trunk": "yes"}, "optimization.trunk: must be true or false"),
    ("negative_weight", {"optimization.trunk_weight": -1}, "optimization.trunk_weight: must be"),
]


@pytest.mark.parametrize(
    ("updates", "fragment"), [c[1:] for c in TRUNK_ERRORS], ids=[c[0] for c in TRUNK_ERRORS]
)
def test_bad_trunk_combinations_name_the_key(updates: dict, fragment: str) -> None:
    with pytest.raises(ScenarioError) as err:
        loads(_body_scenario(**updates), "bad.yaml")
    msg = str(err.value)
    assert fragment in msg and "\n" not in msg and msg.startswith("bad.yaml"), msg


def test_trunk_on_a_markers_subject_is_refused() -> None:
    markers = {
        "left_shoulder": [0, 0.2, 1.4], "left_elbow": [0.05, 0.25, 1.12],
        "left_wrist": [0.3, 0.25, 1.05], "right_shoulder": [0, -0.2, 1.4],
        "right_elbow": [0.05, -0.25, 1.12], "right_wrist": [0.3, -0.25, 1.05],
    }  # fmt: skip
    text = scenario_text({"subject": {"markers": markers}, "optimization.trunk": True})
    with pytest.raises(ScenarioError, match=r"optimization\.trunk: needs a whole-body subject"):
        loads(text, "bad.yaml")
    with pytest.raises(ScenarioError, match=r"subject\.body_deg: only with subject\.height"):
        loads(text.replace("subject:\n", f"subject:\n  body_deg: {BODY}\n"), "bad.yaml")


@pytest.fixture(scope="module")
def body_subject():
    return resolve_subject(loads(_body_scenario(), "body.yaml"))


def test_body_subject_stands_on_the_floor_below_its_shoulders(body_subject) -> None:
    from ergotasks.human.trunk import ANKLE_HEIGHT_FRACTION

    s, body = body_subject, body_subject.body
    pts = body.points_world(body.theta_init)
    assert min(pts["left_ankle"][2], pts["right_ankle"][2]) == pytest.approx(
        ANKLE_HEIGHT_FRACTION * 1.74, abs=1e-12
    )
    mid = 0.5 * (pts["left_shoulder"] + pts["right_shoulder"])
    np.testing.assert_allclose(mid, [0.0, 0.0, s.shoulder_height], atol=1e-12)
    assert s.shoulder_height < 0.818 * 1.74 - 0.05  # bent over: lower than standing
    # the model's shoulders are the body's, in the level torso frame at the initial trunk
    np.testing.assert_allclose(
        s.shoulders(), [pts["left_shoulder"], pts["right_shoulder"]], atol=1e-12
    )
    frame = body.arm_frame(body.theta_init)
    np.testing.assert_allclose(frame.origin, s.torso.origin, atol=1e-12)
    np.testing.assert_allclose(frame.rotation, np.eye(3), atol=1e-12)
    # the arm lengths are the height's, the posture the default one
    assert s.model.left.upper_arm == pytest.approx(0.186 * 1.74)
    np.testing.assert_allclose(np.degrees(s.q_left), DEFAULT_POSTURE_DEG)


def test_body_subject_has_the_given_angles(body_subject) -> None:
    from ergotasks.human.trunk import JOINT_NAMES

    q = body_subject.body.q_body
    for name in JOINT_NAMES:
        assert math.degrees(q[JOINT_NAMES.index(name)]) == pytest.approx(BODY.get(name, 0.0))


def _body_recording(subject, rotation: np.ndarray, offset: np.ndarray, frames: int = 3):
    """The whole body and arms of ``subject`` as a recording of ``frames`` equal frames, every
    point mapped by ``p -> rotation p + offset``."""
    from ergotasks.io.recording import Recording

    body = subject.body
    pts = dict(body.points_world(body.theta_init))
    arm = subject.points()
    for side in ("left", "right"):
        pts[f"{side}_elbow"], pts[f"{side}_wrist"] = arm[side].elbow, arm[side].wrist
    mapped = {k: np.tile(rotation @ v + offset, (frames, 1)) for k, v in pts.items()}
    arms = ("shoulder", "elbow", "wrist")
    markers = {f"{s}_{j}": mapped.pop(f"{s}_{j}") for s in ("left", "right") for j in arms}
    return Recording(np.arange(frames) / 100.0, markers, "body", mapped)


@pytest.mark.parametrize("up", ["z", "y"])
def test_full_body_recording_subject_is_the_body_it_was_recorded_from(
    body_subject, tmp_path: Path, up: str
) -> None:
    rot = Rotation.from_euler("z", 70, degrees=True).as_matrix()
    if up == "y":  # y up: z of the scene becomes y of the capture
        rot = Rotation.from_euler("x", -90, degrees=True).as_matrix() @ rot
    csv = write_csv(
        _body_recording(body_subject, rot, np.array([2.0, -1.0, 0.3])), tmp_path / "b.csv"
    )
    text = _csv_scenario(csv, frame=1).replace("subject:\n", f"subject:\n  up: {up}\n")
    s = resolve_subject(loads(text + "optimization: {trunk: true}\n"))
    assert s.ik_residual < 1e-6
    np.testing.assert_allclose(s.q, body_subject.q, atol=1e-6)
    np.testing.assert_allclose(s.body.theta_init, body_subject.body.theta_init, atol=1e-9)
    a = s.body.points_world(s.body.theta_init)
    b = body_subject.body.points_world(body_subject.body.theta_init)
    for name in a:
        np.testing.assert_allclose(a[name], b[name], atol=1e-6, err_msg=name)
    assert s.shoulder_height == pytest.approx(body_subject.shoulder_height, abs=1e-6)


def test_trunk_on_an_arms_only_recording_names_the_file(synthetic_csv: Path) -> None:
    text = _csv_scenario(synthetic_csv, frame=3) + "optimization: {trunk: true}\n"
    with pytest.raises(ScenarioError) as err:
        resolve(loads(text, "bad.yaml"))
    msg = str(err.value)
    assert msg.startswith("bad.yaml: subject.recording: ") and str(synthetic_csv) in msg
    assert "optimization.trunk needs a full-body recording" in msg and "\n" not in msg
