"""Read a scenario YAML file once into the frozen objects of :mod:`.schema`.

Every problem is a :class:`~ergotasks.exceptions.ScenarioError` whose message starts with the
file and line and names the key path (``object.mass``) and what would be valid::

    scenarios/x.yaml:12: object.mass: must be a number > 0 [kg], got -3

Rules (``scenarios/README.md``): unknown keys are errors (with the closest valid key as a
suggestion), duplicate keys are errors, ints are accepted where floats are expected (and
converted), booleans are never accepted as numbers, strings never as numbers, ``null`` means
"the default" for every optional key (controller bounds too: "no bound" is ``.inf``; "from the
command line" for ``subject.recording.file``). Numbers follow the YAML 1.2 core schema
(``1.5e1`` and ``.5`` are floats, ``010`` is ten, ``1:30`` is text; :data:`_FLOAT`). The name is
a plain file name (:data:`NAME_RULE`). Sizes are bounded before anything is built: the file
(:data:`MAX_FILE_BYTES`), the YAML with its aliases expanded (:data:`MAX_NODES`), and every error
message is one line of at most :data:`ergotasks.exceptions.MESSAGE_MAX` characters.

Overrides: ``load(path, overrides={"subject.recording.file": "run.c3d"})`` sets dotted keys on
top of the file before validation; intermediate mappings are created. A relative path given
as an override of ``subject.recording.file`` is relative to the current directory (where the
command ran), a relative path written in the file is relative to the file.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any, NoReturn

import numpy as np
import yaml

from ergotasks.exceptions import ScenarioError, one_line
from ergotasks.human.arm import JOINT_DESCRIPTIONS, JOINT_LIMITS, JOINT_NAMES
from ergotasks.human.torso import up_vector
from ergotasks.human.trunk import JOINT_LIMITS as BODY_LIMITS
from ergotasks.human.trunk import JOINT_NAMES as BODY_JOINTS
from ergotasks.metrics.ergonomics import VARIANTS
from ergotasks.metrics.manipulability import READINGS
from ergotasks.posture.backends import BACKENDS, DEFAULT_BACKEND
from ergotasks.posture.problem import DEFAULTS as POSTURE_DEFAULTS
from ergotasks.posture.trunk import TRUNK_DEFAULTS
from ergotasks.scenario.schema import (
    BOUND_KEYS,
    CONTROLLER_SOLVERS,
    DEFAULT_GRASP_TOLERANCE,
    DISTURBANCE_TYPES,
    GAIN_KEYS,
    JOINT_CENTRES,
    LENGTH_UNITS,
    PUSH_TARGETS,
    RECORDING_FORMATS,
    REFERENCE_TYPES,
    SHAPES,
    SIDES,
    BoundsSpec,
    ControllerSpec,
    Disturbance,
    GainsSpec,
    HeightSubject,
    JointAnglesSubject,
    LoadShareDisturbance,
    MarkersSubject,
    ObjectSpec,
    OptimizationSpec,
    OutputsSpec,
    PointPair,
    Pose,
    PosePair,
    PushDisturbance,
    QPTimeoutDisturbance,
    RecordingSubject,
    ReferenceSpec,
    RobotSpec,
    Scenario,
    SimulationSpec,
    Subject,
    quaternion_from_rotation,
    rotation_from_quaternion,
    rotation_from_rpy,
)

__all__ = [
    "KEYS",
    "NAME_MAX",
    "PATH_KEYS",
    "load",
    "loads",
    "memory_estimate",
    "parse_override",
]

#: Longest scenario name: a name is one path component (a folder run writes into ``<out>/<name>``).
NAME_MAX = 100
_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")
NAME_RULE = (
    f"a plain file name: 1 to {NAME_MAX} letters, digits, '-', '_' or '.', not starting with '.'"
)

#: Override keys whose relative string values are paths relative to the current directory.
PATH_KEYS = frozenset({"subject.recording.file"})

#: Valid keys of every mapping, by section path ("" is the top level; "pose" is any pose).
KEYS: dict[str, tuple[str, ...]] = {
    "": (
        "name",
        "description",
        "subject",
        "object",
        "robot",
        "optimization",
        "reference",
        "controller",
        "simulation",
        "outputs",
    ),
    "pose": ("position", "rpy", "quaternion_wxyz"),
    "subject": (
        "height",
        "mass",
        "shoulder_height",
        "joint_angles_deg",
        "markers",
        "recording",
        "up",
        "body_deg",
    ),
    "subject.joint_angles_deg": SIDES,
    "subject.body_deg": BODY_JOINTS,
    "subject.markers": JOINT_CENTRES,
    "subject.recording": ("file", "frame", "format", "markers", "units"),
    "subject.recording.markers": JOINT_CENTRES,
    "object": (
        "shape",
        "size",
        "mass",
        "pose",
        "human_grasps",
        "robot_grasps",
        "human_load_share",
        "grasp_tolerance",
    ),
    "object.human_grasps": SIDES,
    "object.robot_grasps": SIDES,
    "robot": ("base", "torso_length", "ee_init"),
    "robot.base": ("position", "yaw"),
    "robot.ee_init": SIDES,
    "optimization": (
        "alpha",
        "beta",
        "gamma",
        "m0",
        "eps",
        "variant",
        "reading",
        "load_direction",
        "backend",
        "trunk",
        "trunk_weight",
    ),
    "reference": ("type", "duration", "start_time", "speed_fraction"),
    "controller": (
        "horizon",
        "dt",
        "dim",
        "gains",
        "coupling",
        "force_feedback",
        "bounds",
        "solver",
        "move_blocks",
    ),
    "controller.gains": GAIN_KEYS,
    "controller.bounds": BOUND_KEYS,
    "simulation": ("enabled", "duration", "dt", "disturbances", "plant"),
    "simulation.disturbances[push]": ("type", "time", "duration", "target", "force"),
    "simulation.disturbances[load_share]": ("type", "time", "share", "duration"),
    "simulation.disturbances[qp_timeout]": ("type", "time", "duration"),
    "outputs": ("plots", "scene_html", "muscles"),
}


# ------------------------------------------------------------------------------ YAML
class _Map(dict):
    """A YAML mapping that remembers the line (1-based) of each key."""

    line: int | None = None

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.lines: dict[str, int] = {}


class _Seq(list):
    """A YAML sequence that remembers the line of each item."""

    line: int | None = None

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self.lines: list[int | None] = [None] * len(self)


class _Loader(yaml.SafeLoader):
    source = "<string>"


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> _Map:
    loader.flatten_mapping(node)
    out = _Map()
    out.line = node.start_mark.line + 1
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        if not isinstance(key, str):
            raise ScenarioError(
                f"{loader.source}:{line}: keys must be text, got {_show(key)} ({_kind(key)})"
            )
        if key in out:
            raise ScenarioError(
                one_line(
                    f"{loader.source}:{line}: duplicate key {_show(key)} "
                    f"(first on line {out.lines[key]})"
                )
            )
        out[key] = loader.construct_object(value_node, deep=True)
        out.lines[key] = line
    return out


def _construct_sequence(loader: _Loader, node: yaml.SequenceNode) -> _Seq:
    out = _Seq(loader.construct_object(child, deep=True) for child in node.value)
    out.line = node.start_mark.line + 1
    out.lines = [child.start_mark.line + 1 for child in node.value]
    return out


_INT_TAG, _FLOAT_TAG = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
#: Numbers as people write them (the YAML 1.2 core schema, plus "_" digit separators):
#: decimal ints (``010`` is ten), ``0x`` and ``0o`` ints; floats with a dot and/or an
#: exponent with or without its sign (``1.5e1``, ``1.0e12``, ``1e-3``, ``.5``, ``-2.E3``),
#: ``.inf`` and ``.nan``. YAML 1.1 (PyYAML's default) reads ``1.5e1`` as a string, ``010`` as
#: eight and ``1:30`` as ninety; here ``1:30`` is a string (refused where a number is due).
_INT = re.compile(r"^(?:[-+]?[0-9][0-9_]*|0x[0-9a-fA-F_]+|0o[0-7_]+)$")
_FLOAT = re.compile(
    r"^(?:[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
)


def _construct_int(loader: _Loader, node: yaml.ScalarNode) -> int:
    text = loader.construct_scalar(node).replace("_", "")
    if len(text) > 30:
        raise ScenarioError(
            f"{loader.source}:{node.start_mark.line + 1}: an integer of {len(text)} digits; "
            "numbers in a scenario have at most 30"
        )
    if text.startswith(("0x", "0o")):
        return int(text[2:], 16 if text[1] == "x" else 8)
    return int(text, 10)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)
_Loader.add_constructor(_INT_TAG, _construct_int)
_Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag not in (_INT_TAG, _FLOAT_TAG)]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(_INT_TAG, _INT, list("-+0123456789"))
_Loader.add_implicit_resolver(_FLOAT_TAG, _FLOAT, list("-+0123456789."))

#: Largest sizes a scenario may ask for, refused when the file is read (the MPIC and the
#: simulation allocate in proportion to them; the shipped scenarios use horizon 20, 6 s at 1 ms).
MAX_HORIZON = 200
MAX_DURATION = 600.0  # [s] simulation.duration, reference.duration and .start_time
MIN_DT = 1e-5  # [s] simulation.dt
MAX_CONTROLLER_DT = 1.0  # [s]
MAX_STEPS = 200_000  # simulation.duration / simulation.dt
MAX_DISTURBANCES = 100
#: Cap of :func:`memory_estimate` [bytes].
MAX_MEMORY = 1 << 30
#: Bytes per simulated step: 104 float64 values are recorded per step (hand poses, torques,
#: joint positions and commands, wrenches, object pose, inputs; ``ergotasks.sim.cocarry``),
#: rounded up for the per-period controller log.
SIM_BYTES_PER_STEP = 1024
#: MPIC bytes per squared QP variable, (horizon * 2 * dim)**2: about 11.5 float64 matrices of
#: that size measured with tracemalloc at horizons 25-100 (dim 6, proxsuite; condensed
#: prediction, blocking, Hessian, constraint rows), doubled for the QP solver's own copies.
MPIC_BYTES_PER_VARIABLE2 = 24 * 8

#: Largest scenario file [bytes]; the shipped ones are under 5 kB.
MAX_FILE_BYTES = 1 << 20
#: Largest number of YAML nodes a document may have with every alias expanded (the shipped
#: scenarios have under 400): aliases that refer to aliases grow exponentially ("billion
#: laughs"), so the expanded size is counted on the node graph before anything is built.
MAX_NODES = 100_000
#: Longest rendering of a value in an error message [characters].
SHOW_MAX = 80


def _expanded_size(root: yaml.Node, source: str) -> int:
    """Nodes of the document with every alias expanded; ScenarioError when above
    :data:`MAX_NODES` or when an alias refers to a node that contains it (recursive)."""
    size: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    open_: set[int] = set()
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if key in size:
            continue
        if isinstance(node, yaml.ScalarNode):
            size[key] = 1
            continue
        kids = (
            [n for pair in node.value for n in pair]
            if isinstance(node, yaml.MappingNode)
            else list(node.value)
        )
        if children_done:
            open_.discard(key)
            size[key] = 1 + sum(size[id(k)] for k in kids)
            if size[key] > MAX_NODES:
                line = node.start_mark.line + 1
                raise ScenarioError(
                    f"{source}:{line}: YAML aliases expand to more than {MAX_NODES} values; "
                    "a scenario needs a few hundred (write the values out, or alias less)"
                )
            continue
        if key in open_:
            raise ScenarioError(
                f"{source}:{node.start_mark.line + 1}: recursive YAML alias (a value that "
                "contains itself); a scenario is a tree of mappings, lists and scalars"
            )
        open_.add(key)
        stack.append((node, True))
        stack.extend((k, False) for k in kids if id(k) not in size)
    return size[id(root)]


def _parse_yaml(text: str, source: str) -> Any:
    loader = None
    try:
        loader = _Loader(text)  # its reader already refuses control characters
        loader.source = source
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded_size(node, source)
        return loader.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = exc.problem or exc.context or "malformed YAML"
        raise ScenarioError(one_line(f"{where}: YAML syntax error: {problem}")) from None
    except yaml.YAMLError as exc:
        raise ScenarioError(one_line(f"{source}: YAML error: {exc}")) from None
    except ScenarioError:
        raise
    except (ValueError, TypeError, OverflowError) as exc:  # e.g. !!float "x", 2026-13-45
        raise ScenarioError(one_line(f"{source}: a YAML value cannot be read: {exc}")) from None
    except RecursionError:
        raise ScenarioError(
            f"{source}: YAML nested too deeply; a scenario is a few levels of mappings and lists"
        ) from None
    finally:
        if loader is not None:
            loader.dispose()


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def _show(value: Any, limit: int = SHOW_MAX) -> str:
    """``value`` as written in YAML, cut to about ``limit`` characters."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        parts: list[str] = []
        used = 2
        for v in value:
            part = _show(v, limit if parts else limit // 2)
            used += len(part) + 2
            if used > limit and parts:
                parts.append(f"... ({len(value)} items)")
                break
            parts.append(part)
        return "[" + ", ".join(parts) + "]"
    text = repr(value) if isinstance(value, str) else str(value)
    if len(text) <= limit:
        return text
    more = f" ({len(value)} characters)" if isinstance(value, str) else ""
    return f"{text[: limit - 3]}...{more}"


# ------------------------------------------------------------------------------ reading
class _Section:
    """A mapping being validated: its path, its source and where its keys are."""

    def __init__(self, source: str, path: str, data: Mapping[str, Any], line: int | None) -> None:
        self.source = source
        self.path = path
        self.data = data
        self.line = line

    # -- errors and locations
    def key_path(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def line_of(self, key: str) -> int | None:
        lines = getattr(self.data, "lines", {})
        return lines.get(key, self.line)

    def fail(self, key: str | None, message: str, line: int | None = None) -> NoReturn:
        path = self.key_path(key) if key is not None else self.path
        if len(path) > SHOW_MAX:
            path = path[: SHOW_MAX - 3] + "..."
        if line is None:
            line = self.line_of(key) if key is not None else self.line
        where = f"{self.source}:{line}" if line else self.source
        raise ScenarioError(
            one_line(f"{where}: {path}: {message}" if path else f"{where}: {message}")
        )

    # -- structure
    def allow(self, keys: Iterable[str]) -> None:
        """Reject keys not in ``keys``, suggesting the closest one."""
        keys = tuple(keys)
        for key in self.data:
            if key not in keys:
                close = difflib.get_close_matches(key, keys, n=1, cutoff=0.6)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                self.fail(
                    key, f"unknown key {_show(key)}{hint}; valid keys here: {', '.join(keys)}"
                )

    def missing(self, key: str) -> NoReturn:
        """Fail for a required key that is absent or null."""
        self.fail(key, "required key missing" if key not in self.data else "must not be null")

    def has(self, key: str) -> bool:
        """Present and not null."""
        return self.data.get(key) is not None

    def raw(self, key: str) -> Any:
        return self.data.get(key)

    def section(self, key: str) -> _Section | None:
        """The mapping under ``key``; None when absent or null."""
        value = self.data.get(key)
        if value is None:
            return None
        if not isinstance(value, dict):
            self.fail(key, f"must be a mapping, got {_show(value)} ({_kind(value)})")
        return _Section(self.source, self.key_path(key), value, getattr(value, "line", None))

    def require(self, key: str) -> _Section:
        """The mapping under ``key``, which must be there."""
        sec = self.section(key)
        if sec is None:
            self.missing(key)
        return sec

    def empty_section(self, key: str) -> _Section:
        """:meth:`section`, or an empty one when the key is absent."""
        sec = self.section(key)
        return sec if sec is not None else _Section(self.source, self.key_path(key), {}, None)

    # -- scalars
    def number(
        self,
        key: str,
        default: float | None = None,
        unit: str = "",
        *,
        ge: float | None = None,
        gt: float | None = None,
        le: float | None = None,
        lt: float | None = None,
        allow_inf: bool = False,
        required: bool = False,
    ) -> float:
        value = self.data.get(key)
        if value is None:
            if required or default is None:
                self.missing(key)
            return float(default)
        return _check_number(self, key, value, unit, ge, gt, le, lt, allow_inf)

    def optional_number(self, key: str, unit: str = "", **bounds: Any) -> float | None:
        return None if self.data.get(key) is None else self.number(key, unit=unit, **bounds)

    def integer(
        self,
        key: str,
        default: int | None = None,
        *,
        ge: int | None = None,
        le: int | None = None,
        required: bool = False,
    ) -> int:
        value = self.data.get(key)
        if value is None:
            if required or default is None:
                self.missing(key)
            return int(default)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"must be an integer, got {_show(value)} ({_kind(value)})")
        if (ge is not None and value < ge) or (le is not None and value > le):
            rng = f">= {ge}" if le is None else f"<= {le}" if ge is None else f"in [{ge}, {le}]"
            self.fail(key, f"must be an integer {rng}, got {value}")
        return int(value)

    def boolean(self, key: str, default: bool) -> bool:
        value = self.data.get(key)
        if value is None:
            return default
        if not isinstance(value, bool):
            self.fail(key, f"must be true or false, got {_show(value)} ({_kind(value)})")
        return value

    def text(self, key: str, default: str | None = None) -> str:
        value = self.data.get(key)
        if value is None:
            if default is None:
                self.missing(key)
            return default
        if not isinstance(value, str):
            self.fail(key, f"must be text, got {_show(value)} ({_kind(value)})")
        return value

    def choice(self, key: str, choices: Iterable[str], default: str | None = None) -> str:
        choices = tuple(choices)
        value = self.text(key, default)
        if value not in choices:
            close = difflib.get_close_matches(value, choices, n=1, cutoff=0.5)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            self.fail(key, f"must be one of {', '.join(choices)}, got {_show(value)}{hint}")
        return value

    def vector(
        self,
        key: str,
        n: int,
        unit: str = "",
        default: tuple[float, ...] | None = None,
        **bounds: Any,
    ) -> tuple[float, ...]:
        value = self.data.get(key)
        if value is None:
            if default is None:
                self.missing(key)
            return tuple(default)
        return _check_vector(self, key, value, n, unit, **bounds)


def _check_number(
    sec: _Section,
    key: str,
    value: Any,
    unit: str,
    ge: float | None,
    gt: float | None,
    le: float | None,
    lt: float | None,
    allow_inf: bool,
    line: int | None = None,
    label: str | None = None,
) -> float:
    u = f" ({unit})" if unit else ""
    path_key = label if label is not None else key
    if isinstance(value, bool) or not isinstance(value, int | float):
        sec.fail(path_key, f"must be a number{u}, got {_show(value)} ({_kind(value)})", line)
    x = float(value)  # ints have at most 30 digits (_construct_int): no overflow
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        sec.fail(path_key, f"must be a finite number{u}, got {x}", line)
    u = f" {unit}" if unit else ""
    ok = (
        (ge is None or x >= ge)
        and (gt is None or x > gt)
        and (le is None or x <= le)
        and (lt is None or x < lt)
    )
    if not ok:
        rng = _range_text(ge, gt, le, lt)
        sec.fail(path_key, f"must be a number {rng}{u}, got {_show(value)}", line)
    return x


def _range_text(ge: float | None, gt: float | None, le: float | None, lt: float | None) -> str:
    lo = f"[{ge:g}" if ge is not None else (f"({gt:g}" if gt is not None else None)
    hi = f"{le:g}]" if le is not None else (f"{lt:g})" if lt is not None else None)
    if lo and hi:
        return f"in {lo}, {hi}"
    if lo:
        return (">= " if ge is not None else "> ") + f"{lo[1:]}"
    return ("<= " if le is not None else "< ") + f"{hi[:-1]}"


def _check_vector(
    sec: _Section, key: str, value: Any, n: int, unit: str = "", **bounds: Any
) -> tuple[float, ...]:
    u = f" ({unit})" if unit else ""
    if not isinstance(value, list) or len(value) != n:
        got = (
            f"{len(value)} items" if isinstance(value, list) else f"{_show(value)} ({_kind(value)})"
        )
        sec.fail(key, f"must be a list of {n} numbers{u}, got {got}")
    lines = getattr(value, "lines", [None] * n)
    return tuple(
        _check_number(
            sec,
            key,
            v,
            unit,
            bounds.get("ge"),
            bounds.get("gt"),
            bounds.get("le"),
            bounds.get("lt"),
            False,
            line=lines[i],
            label=f"{key}[{i}]",
        )
        for i, v in enumerate(value)
    )


def _nonzero(sec: _Section, key: str, vec: tuple[float, ...], what: str) -> tuple[float, ...]:
    norm = float(np.linalg.norm(vec))
    if norm < 1e-9:
        sec.fail(key, f"{what} must be a non-zero vector, got {list(vec)}")
    return tuple(float(v / norm) for v in vec)


# ------------------------------------------------------------------------------ sections
def _pose(sec: _Section, key: str, default_rotation: np.ndarray | None) -> Pose:
    p = sec.require(key)
    p.allow(KEYS["pose"])
    position = p.vector("position", 3, "m")
    if p.has("rpy") and p.has("quaternion_wxyz"):
        p.fail("quaternion_wxyz", "give the orientation once: rpy [rad] or quaternion_wxyz")
    if p.has("rpy"):
        rot = rotation_from_rpy(p.vector("rpy", 3, "rad"))  # type: ignore[arg-type]
    elif p.has("quaternion_wxyz"):
        quat = p.vector("quaternion_wxyz", 4)
        if np.linalg.norm(quat) < 1e-9:
            p.fail(
                "quaternion_wxyz", f"must be a non-zero quaternion (w, x, y, z), got {list(quat)}"
            )
        rot = rotation_from_quaternion(quat)  # type: ignore[arg-type]
    elif default_rotation is not None:
        rot = default_rotation
    else:
        p.fail(None, "needs an orientation: rpy [rad] or quaternion_wxyz")
    return Pose(position, quaternion_from_rotation(rot))  # type: ignore[arg-type]


def _subject(root: _Section, base_dir: Path, require_files: bool) -> Subject:
    sec = root.require("subject")
    sec.allow(KEYS["subject"])
    kinds = [k for k in ("height", "joint_angles_deg", "markers", "recording") if sec.has(k)]
    valid = "give exactly one of: height (with optional joint_angles_deg), recording, markers"
    if not kinds:
        sec.fail(None, f"no subject given; {valid}")
    if "joint_angles_deg" in kinds and "height" not in kinds:
        sec.fail("joint_angles_deg", "needs subject.height (the segment lengths come from it)")
    measured = [k for k in kinds if k in ("markers", "recording")]
    if len(measured) > 1 or (measured and len(kinds) > 1):
        sec.fail(None, f"two subject kinds at once ({' and '.join(kinds)}); {valid}")
    mass = sec.number("mass", 70.0, "kg", gt=1.0, lt=500.0)
    shoulder = sec.optional_number("shoulder_height", "m", gt=0.3, le=2.5)
    if sec.has("up") and not measured:
        sec.fail("up", "only for markers or recording subjects")
    if isinstance(sec.raw("up"), str):  # an axis name, as the command line's --up
        try:
            up = tuple(float(v) for v in up_vector(sec.raw("up")))
        except ValueError as exc:  # InputError
            sec.fail("up", f"{exc}, or a 3-vector")
    else:
        up = _nonzero(sec, "up", sec.vector("up", 3, default=(0.0, 0.0, 1.0)), "the vertical")
    if sec.has("body_deg") and measured:
        sec.fail("body_deg", "only with subject.height (a recording's body comes from its joints)")
    if not measured:
        height = sec.number("height", unit="m", ge=0.5, le=2.5)
        body = _body_deg(sec) if sec.has("body_deg") else None
        if "joint_angles_deg" not in kinds:
            return HeightSubject(height, mass, shoulder, body)
        ja = sec.require("joint_angles_deg")
        ja.allow(KEYS["subject.joint_angles_deg"])
        q = {}
        for side in SIDES:
            angles = ja.vector(side, 4, "deg")
            for i, a in enumerate(angles):
                lo, hi = np.degrees(JOINT_LIMITS[i])
                if not (lo - 1e-9 <= a <= hi + 1e-9):
                    ja.fail(
                        side,
                        f"{JOINT_NAMES[i]} = {a:g} deg is outside its joint limits "
                        f"[{lo:g}, {hi:g}] deg ({JOINT_DESCRIPTIONS[i]})",
                    )
            q[side] = angles
        return JointAnglesSubject(height, q["left"], q["right"], mass, shoulder, body)  # type: ignore[arg-type]
    if "markers" in kinds:
        mk = sec.require("markers")
        mk.allow(KEYS["subject.markers"])
        markers = {name: mk.vector(name, 3, "m") for name in JOINT_CENTRES}
        return MarkersSubject(MappingProxyType(markers), up, mass, shoulder)  # type: ignore[arg-type]
    return _recording(sec, base_dir, require_files, up, mass, shoulder)


def _body_deg(sec: _Section) -> Mapping[str, float]:
    """``subject.body_deg``: whole-body joint -> angle [deg], inside its joint limits."""
    body = sec.require("body_deg")
    body.allow(KEYS["subject.body_deg"])
    out = {}
    for name in body.data:
        lo, hi = np.degrees(BODY_LIMITS[BODY_JOINTS.index(name)])
        out[name] = body.number(name, unit="deg", ge=round(float(lo), 9), le=round(float(hi), 9))
    return MappingProxyType(out)


def _check_trunk(root: _Section, subject: Subject, opt: OptimizationSpec) -> None:
    """``optimization.trunk`` needs a whole-body subject and the radius reading; a body
    (``subject.body_deg``) needs ``optimization.trunk``. Recordings are checked in
    :func:`ergotasks.scenario.resolve_subject` (the file's columns)."""
    has_body = getattr(subject, "body_deg", None) is not None
    if not opt.trunk:
        if has_body:
            root.require("subject").fail(
                "body_deg", "a whole body is only modelled with optimization.trunk: true"
            )
        return
    sec = root.require("optimization")
    if isinstance(subject, MarkersSubject) or (
        isinstance(subject, HeightSubject | JointAnglesSubject) and not has_body
    ):
        sec.fail(
            "trunk",
            f"needs a whole-body subject: subject.body_deg (with subject.height) or a "
            f"full-body subject.recording; this {subject.kind} subject has the arms only",
        )
    if opt.reading != "radius":
        sec.fail("reading", f"optimization.trunk needs the radius reading, got {opt.reading!r}")


def _recording(
    sec: _Section,
    base_dir: Path,
    require_files: bool,
    up: tuple[float, ...],
    mass: float,
    shoulder: float | None,
) -> RecordingSubject:
    rec = sec.require("recording")
    rec.allow(KEYS["subject.recording"])
    if "file" not in rec.data:
        rec.fail("file", "required key missing (a path, or null to take it from the command line)")
    file: Path | None = None
    if rec.has("file"):
        file = Path(rec.text("file")).expanduser()
        if not file.is_absolute():
            file = base_dir / file
        file = file.resolve()
        if require_files and not file.is_file():
            rec.fail("file", f"recording file not found: {file}")
    elif require_files:
        rec.fail(
            "file",
            "is null: this scenario takes its recording from the command line; "
            "pass it as the override subject.recording.file",
        )
    frame = rec.integer("frame", required=True)
    fmt: str | None = None
    if rec.has("format"):
        fmt = rec.choice("format", RECORDING_FORMATS)
    elif file is not None:
        fmt = file.suffix.lower().lstrip(".")
        if fmt not in RECORDING_FORMATS:
            rec.fail(
                "file",
                f"cannot tell the format of {file.name!r} from its extension; "
                f"add format: {' or '.join(RECORDING_FORMATS)}",
            )
    markers: Any = None
    if rec.has("markers") and isinstance(rec.raw("markers"), str):
        markers = _marker_set(rec, base_dir, require_files)
    elif rec.has("markers"):
        if fmt == "csv":
            rec.fail("markers", "not for CSV recordings (CSV columns are named by joint centre)")
        mk = rec.require("markers")
        mk.allow(KEYS["subject.recording.markers"])
        markers = {}
        for name in mk.data:
            value = mk.raw(name)
            labels = value if isinstance(value, list) else [value]
            if not labels or not all(isinstance(v, str) and v.strip() for v in labels):
                mk.fail(
                    name,
                    f"must be a marker label or a non-empty list of labels, got {_show(value)}",
                )
            markers[name] = tuple(v.strip() for v in labels)
        markers = MappingProxyType(markers)
    units = None
    if rec.has("units"):
        units = rec.choice("units", (*LENGTH_UNITS, "auto"))
    return RecordingSubject(file, frame, fmt, markers, units, up, mass, shoulder)  # type: ignore[arg-type]


def _marker_set(rec: _Section, base_dir: Path, require_files: bool) -> str:
    """``subject.recording.markers`` given as a set name or a mapping YAML (relative to the
    scenario): the name, or the file's absolute path (read and checked)."""
    from ergotasks.exceptions import RecordingError
    from ergotasks.io.markers import BUILTIN_SETS, load_marker_set

    text = rec.text("markers")
    if Path(text).suffix.lower() not in (".yaml", ".yml"):
        try:
            return load_marker_set(text).name  # type: ignore[union-attr]
        except RecordingError as exc:
            rec.fail("markers", str(exc))
    path = Path(text).expanduser()
    path = (path if path.is_absolute() else base_dir / path).resolve()
    if require_files or path.is_file():
        try:
            load_marker_set(path)
        except RecordingError as exc:
            rec.fail("markers", f"{exc} (valid: {', '.join(BUILTIN_SETS)} or a mapping YAML)")
    return str(path)


def _name(root: _Section, default: str) -> str:
    """The scenario name, checked to be :data:`NAME_RULE` (it names an output folder)."""
    name = root.text("name", default)
    if len(name) <= NAME_MAX and _NAME.fullmatch(name):
        return name
    if root.has("name"):
        root.fail("name", f"must be {NAME_RULE}; got {_show(name)}")
    root.fail(
        "name",
        f"not given, and the file name {_show(name)} is not {NAME_RULE}; add a name: key",
    )


def _object(root: _Section) -> ObjectSpec:
    sec = root.require("object")
    sec.allow(KEYS["object"])
    shape = sec.choice("shape", SHAPES)
    size = sec.vector("size", 3, "m", gt=0.0)
    mass = sec.number("mass", unit="kg", gt=0.0)
    tol = sec.number("grasp_tolerance", DEFAULT_GRASP_TOLERANCE, "m", ge=0.0)
    share = sec.number("human_load_share", 0.5, ge=0.0, le=1.0)
    pose = _pose(sec, "pose", np.eye(3)) if sec.has("pose") else None
    spec = ObjectSpec(shape, size, mass, pose, None, None, share, tol)  # type: ignore[arg-type]
    human = None
    if sec.has("human_grasps"):
        hg = sec.require("human_grasps")
        hg.allow(KEYS["object.human_grasps"])
        pts = {side: hg.vector(side, 3, "m") for side in SIDES}
        for side in SIDES:
            _check_on_object(hg, side, spec, pts[side])
        human = PointPair(pts["left"], pts["right"])  # type: ignore[arg-type]
    robot = None
    if sec.has("robot_grasps"):
        rg = sec.require("robot_grasps")
        rg.allow(KEYS["object.robot_grasps"])
        defaults = spec.default_robot_grasps()
        poses = {side: _pose(rg, side, defaults.side(side).rotation) for side in SIDES}
        for side in SIDES:
            _check_on_object(rg, side, spec, poses[side].position)
        robot = PosePair(poses["left"], poses["right"])
    return ObjectSpec(shape, size, mass, pose, human, robot, share, tol)  # type: ignore[arg-type]


def _check_on_object(sec: _Section, key: str, spec: ObjectSpec, point: tuple[float, ...]) -> None:
    off = spec.outside_distance(point)
    if off > spec.grasp_tolerance:
        half = [0.5 * s for s in spec.size]
        sec.fail(
            key,
            f"grasp point off the object: {list(point)} m lies {off:.3f} m outside "
            f"the bounding box +-{half} m (object frame), more than the "
            f"grasp_tolerance {spec.grasp_tolerance:g} m",
        )


def _robot(root: _Section) -> RobotSpec:
    sec = root.empty_section("robot")
    sec.allow(KEYS["robot"])
    auto = sec.raw("base") == "auto"  # placed by the pipeline (ergotasks.robot.placement)
    if auto:
        position, yaw = (1.2, 0.0, 0.0), math.pi
    else:
        base = sec.empty_section("base")
        base.allow(KEYS["robot.base"])
        position = base.vector("position", 3, "m", default=(1.2, 0.0, 0.0))
        yaw = base.number("yaw", math.pi, "rad")
    torso = sec.number("torso_length", 1.0, "m", ge=0.0, le=3.0)
    ee = None
    if sec.has("ee_init"):
        e = sec.require("ee_init")
        e.allow(KEYS["robot.ee_init"])
        ee = PosePair(_pose(e, "left", None), _pose(e, "right", None))
    return RobotSpec(position, yaw, torso, ee, auto)  # type: ignore[arg-type]


def _optimization(root: _Section) -> OptimizationSpec:
    sec = root.empty_section("optimization")
    keys = ("alpha", "beta", "gamma", "m0", "eps")
    sec.allow(KEYS["optimization"])
    units = {"m0": "1/m", "eps": "m"}
    w = {k: sec.number(k, POSTURE_DEFAULTS[k], units.get(k, ""), ge=0.0) for k in keys}
    direction = _nonzero(
        sec,
        "load_direction",
        sec.vector("load_direction", 3, default=(0.0, 0.0, 1.0)),
        "the load direction",
    )
    return OptimizationSpec(
        alpha=w["alpha"],
        beta=w["beta"],
        gamma=w["gamma"],
        m0=w["m0"],
        eps=w["eps"],
        variant=sec.choice("variant", VARIANTS, POSTURE_DEFAULTS["variant"]),
        reading=sec.choice("reading", READINGS, POSTURE_DEFAULTS["reading"]),
        load_direction=direction,  # type: ignore[arg-type]
        backend=sec.choice("backend", tuple(BACKENDS), DEFAULT_BACKEND),
        trunk=sec.boolean("trunk", False),
        trunk_weight=sec.number("trunk_weight", TRUNK_DEFAULTS["trunk_weight"], ge=0.0),
    )


def _reference(root: _Section) -> ReferenceSpec:
    sec = root.empty_section("reference")
    sec.allow(KEYS["reference"])
    d = ReferenceSpec()
    return ReferenceSpec(
        sec.choice("type", REFERENCE_TYPES, d.type),
        sec.number("duration", d.duration, "s", gt=0.0, le=MAX_DURATION),
        sec.number("start_time", d.start_time, "s", ge=0.0, le=MAX_DURATION),
        sec.number("speed_fraction", d.speed_fraction, "", ge=0.0, le=1.0),
    )


def memory_estimate(controller: ControllerSpec, simulation: SimulationSpec) -> int:
    """Bytes a run of these settings allocates, roughly: the simulation's recording
    (:data:`SIM_BYTES_PER_STEP` per step) and the MPIC's dense matrices
    (:data:`MPIC_BYTES_PER_VARIABLE2` per squared QP variable); 0 without a simulation."""
    if not simulation.enabled:
        return 0
    steps = round(simulation.duration / simulation.dt)
    variables = controller.horizon * 2 * controller.dim
    return steps * SIM_BYTES_PER_STEP + MPIC_BYTES_PER_VARIABLE2 * variables**2


def _check_memory(root: _Section, controller: ControllerSpec, simulation: SimulationSpec) -> None:
    need = memory_estimate(controller, simulation)
    if need > MAX_MEMORY:
        root.fail(
            "controller.horizon",
            f"this run would allocate about {need / 2**30:.1f} GiB (simulation "
            f"{simulation.duration:g} s / {simulation.dt:g} s, controller horizon "
            f"{controller.horizon} x dim {controller.dim}); at most {MAX_MEMORY / 2**30:g} GiB: "
            "a shorter horizon, dim 3, a larger simulation.dt or a shorter duration",
            root.empty_section("controller").line_of("horizon"),
        )


def _gain(
    sec: _Section, key: str, default: float | tuple[float, ...], dim: int
) -> float | tuple[float, ...]:
    value = sec.raw(key)
    if isinstance(value, list):
        return _check_vector(sec, key, value, dim, ge=0.0)
    if value is None and isinstance(default, tuple):
        return default[:dim]  # the per-component defaults (6: linear then angular)
    gt = 0.0 if key == "mass" else None
    return sec.number(key, default, ge=None if gt is not None else 0.0, gt=gt)


def _controller(root: _Section) -> ControllerSpec:
    sec = root.empty_section("controller")
    sec.allow(KEYS["controller"])
    d = ControllerSpec()
    dim = sec.integer("dim", d.dim)
    if dim not in (3, 6):
        sec.fail("dim", f"must be 3 (position) or 6 (pose), got {dim}")
    g = sec.empty_section("gains")
    g.allow(KEYS["controller.gains"])
    dg = GainsSpec()
    gains = GainsSpec(**{k: _gain(g, k, getattr(dg, k), dim) for k in GAIN_KEYS})
    b = sec.empty_section("bounds")
    b.allow(KEYS["controller.bounds"])
    units = {
        "u_max": "m/s^2",
        "u_max_angular": "rad/s^2",
        "velocity_max": "m/s",
        "velocity_max_angular": "rad/s",
        "tube": "m",
        "tube_angular": "rad",
    }
    db = BoundsSpec()
    bounds = BoundsSpec(
        **{k: b.number(k, getattr(db, k), units[k], gt=0.0, allow_inf=True) for k in BOUND_KEYS}
    )
    move_blocks = (
        sec.integer("move_blocks", ge=1, le=MAX_HORIZON) if sec.has("move_blocks") else None
    )
    return ControllerSpec(
        horizon=sec.integer("horizon", d.horizon, ge=1, le=MAX_HORIZON),
        dt=sec.number("dt", d.dt, "s", gt=0.0, le=MAX_CONTROLLER_DT),
        dim=dim,
        gains=gains,
        coupling=sec.boolean("coupling", d.coupling),
        force_feedback=sec.boolean("force_feedback", d.force_feedback),
        bounds=bounds,
        solver=sec.choice("solver", CONTROLLER_SOLVERS, d.solver),
        move_blocks=move_blocks,
    )


def _simulation(root: _Section, controller: ControllerSpec) -> SimulationSpec:
    sec = root.empty_section("simulation")
    sec.allow(KEYS["simulation"])
    d = SimulationSpec()
    enabled = sec.boolean("enabled", d.enabled)
    duration = sec.number("duration", d.duration, "s", gt=0.0, le=MAX_DURATION)
    dt = sec.number("dt", d.dt, "s", ge=MIN_DT, le=0.1)
    steps = round(duration / dt)
    if steps > MAX_STEPS:
        sec.fail(
            "dt" if sec.has("dt") else "duration",
            f"simulation.duration / simulation.dt = {duration:g} s / {dt:g} s = {steps} steps; "
            f"at most {MAX_STEPS} (a larger dt or a shorter duration)",
        )
    if enabled and controller.dt < dt - 1e-12:
        root.fail(
            "controller.dt",
            f"{controller.dt:g} s is shorter than simulation.dt {dt:g} s: "
            "the controller cannot step faster than the simulation",
            root.empty_section("controller").line_of("dt"),
        )
    items = sec.raw("disturbances")
    out: list[Disturbance] = []
    if items is not None:
        if not isinstance(items, list):
            sec.fail("disturbances", f"must be a list, got {_show(items)} ({_kind(items)})")
        if len(items) > MAX_DISTURBANCES:
            sec.fail("disturbances", f"{len(items)} items; at most {MAX_DISTURBANCES}")
        lines = getattr(items, "lines", [None] * len(items))
        for i, item in enumerate(items):
            path = sec.key_path(f"disturbances[{i}]")
            if not isinstance(item, dict):
                _Section(sec.source, path, {}, lines[i]).fail(
                    None, f"must be a mapping with a type, got {_show(item)} ({_kind(item)})"
                )
            item_sec = _Section(sec.source, path, item, getattr(item, "line", lines[i]))
            out.append(_disturbance(item_sec, duration))
    out.sort(key=lambda x: x.time)
    plant = sec.choice("plant", ("realistic", "ideal"), d.plant)
    return SimulationSpec(enabled, duration, dt, tuple(out), plant)


def _disturbance(sec: _Section, sim_duration: float) -> Disturbance:
    kind = sec.raw("type")
    if kind not in DISTURBANCE_TYPES:
        valid = ", ".join(DISTURBANCE_TYPES)
        if kind is None:
            sec.fail("type", f"required key missing; one of {valid}")
        close = difflib.get_close_matches(str(kind), DISTURBANCE_TYPES, n=1, cutoff=0.5)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        sec.fail("type", f"unknown disturbance type {_show(kind)}{hint}; valid types: {valid}")
    sec.allow(KEYS[f"simulation.disturbances[{kind}]"])
    time = sec.number("time", unit="s", ge=0.0, required=True)
    if time >= sim_duration:
        sec.fail(
            "time",
            f"{time:g} s is not before the end of the simulation "
            f"(simulation.duration = {sim_duration:g} s)",
        )
    if kind == "push":
        return PushDisturbance(
            time,
            sec.number("duration", unit="s", gt=0.0, required=True),
            sec.choice("target", PUSH_TARGETS),
            sec.vector("force", 3, "N"),  # type: ignore[arg-type]
        )
    if kind == "load_share":
        return LoadShareDisturbance(
            time,
            sec.number("share", ge=0.0, le=1.0, required=True),
            sec.number("duration", 0.0, "s", ge=0.0),
        )
    return QPTimeoutDisturbance(time, sec.number("duration", unit="s", gt=0.0, required=True))


def _outputs(root: _Section) -> OutputsSpec:
    sec = root.empty_section("outputs")
    sec.allow(KEYS["outputs"])
    d = OutputsSpec()
    return OutputsSpec(
        sec.boolean("plots", d.plots),
        sec.boolean("scene_html", d.scene_html),
        sec.boolean("muscles", d.muscles),
    )


# ------------------------------------------------------------------------------ overrides
def _apply_overrides(data: dict, overrides: Mapping[str, Any], source: str) -> dict:
    for key, value in overrides.items():
        if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
            raise ScenarioError(
                f"{source}: override {key!r}: expected a dotted key such as "
                "'subject.recording.file'"
            )
        parts = key.split(".")
        node = data
        for i, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = _Map()
            elif not isinstance(child, dict):
                raise ScenarioError(
                    f"{source}: override {key!r}: {'.'.join(parts[: i + 1])} is "
                    f"{_kind(child)}, not a mapping"
                )
            node = child
        if isinstance(value, Path):
            value = str(value)
        if key in PATH_KEYS and isinstance(value, str):
            path = Path(value).expanduser()
            value = str(path if path.is_absolute() else (Path.cwd() / path).resolve())
        node[parts[-1]] = value
        if isinstance(node, _Map):
            node.lines[parts[-1]] = None  # type: ignore[assignment]  # no line: from the command line
    return data


def parse_override(text: str) -> tuple[str, Any]:
    """``"key.path=value"`` -> ``("key.path", value)``, the value read as YAML.

    For command lines: ``controller.horizon=10`` gives the int 10, ``simulation.enabled=false``
    a bool, ``subject.recording.file=run.c3d`` a string.
    """
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ScenarioError(f"override {text!r}: expected key.path=value")
    return key.strip(), _parse_yaml(value, f"override {key.strip()}")


# ------------------------------------------------------------------------------ entry points
def loads(
    text: str,
    source: str = "<string>",
    overrides: Mapping[str, Any] | None = None,
    base_dir: str | Path | None = None,
    require_files: bool = True,
) -> Scenario:
    """Validate scenario YAML ``text``.

    Args:
        text: The YAML document.
        source: Name used in messages (a file path).
        overrides: Dotted keys set on top of the document before validation (module
            docstring).
        base_dir: Directory that relative paths in the document are relative to (default: the
            current directory).
        require_files: When False, a missing recording file (or ``file: null``) is accepted;
            :func:`ergotasks.scenario.resolve_subject` then raises.

    Raises:
        ScenarioError: anything wrong, with file, line, key path and what would be valid.
    """
    if len(text) > MAX_FILE_BYTES:
        raise ScenarioError(
            f"{source}: {len(text)} characters; a scenario has at most {MAX_FILE_BYTES}"
        )
    data = _parse_yaml(text, source)
    if data is None:
        raise ScenarioError(
            f"{source}: empty scenario; expected a mapping with at least subject and object"
        )
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{source}: the top level must be a mapping of sections ({', '.join(KEYS[''])}), "
            f"got {_kind(data)}"
        )
    overrides = dict(overrides or {})
    data = _apply_overrides(data, overrides, source)
    base = Path.cwd() if base_dir is None else Path(base_dir)
    root = _Section(source, "", data, getattr(data, "line", None))
    root.allow(KEYS[""])
    default_name = Path(source).stem if source not in ("<string>", "") else "scenario"
    controller = _controller(root)
    simulation = _simulation(root, controller)
    _check_memory(root, controller, simulation)
    subject = _subject(root, base, require_files)
    optimization = _optimization(root)
    _check_trunk(root, subject, optimization)
    return Scenario(
        name=_name(root, default_name),
        description=root.text("description", ""),
        subject=subject,
        object=_object(root),
        robot=_robot(root),
        optimization=optimization,
        reference=_reference(root),
        controller=controller,
        simulation=simulation,
        outputs=_outputs(root),
        source=source,
        overrides=MappingProxyType(overrides),
    )


def load(
    path: str | Path,
    overrides: Mapping[str, Any] | None = None,
    require_files: bool = True,
) -> Scenario:
    """Read and validate the scenario file ``path`` (see :func:`loads`).

    Relative paths inside the file are relative to the file's directory.
    """
    path = Path(path)
    expected = "expected a scenario YAML file"
    try:
        info = path.stat()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: scenario file not found; {expected}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read scenario ({exc.strerror}); {expected}") from None
    if path.is_dir():
        raise ScenarioError(f"{path}: is a directory; {expected} (or run the folder)")
    if not path.is_file():
        raise ScenarioError(f"{path}: not a regular file; {expected}")
    if info.st_size > MAX_FILE_BYTES:
        raise ScenarioError(
            f"{path}: {info.st_size} bytes; a scenario file has at most {MAX_FILE_BYTES} "
            "(is this the right file?)"
        )
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read scenario ({exc.strerror}); {expected}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"{path}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start}); save the scenario as UTF-8"
        ) from None
    return loads(text, str(path), overrides, path.resolve().parent, require_files)
