"""The posture-optimisation problem (paper eq. 8), independent of any solver.

:class:`PostureProblem` is one human model, one initial posture and a list of tasks and
constraints: eq. 8's own (:func:`ergotasks.tasks.eq8_tasks`, the only place eq. 8 is
assembled) plus a user's. Its cost is the sum of the tasks' costs, feasibility is every
constraint within tolerance; the shoulders (the trunk) stay fixed and everything is in the
torso frame. The default weights (:data:`DEFAULTS`) make each term of order one on typical
postures (bench/README.md tells how they were chosen).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ergotasks.exceptions import InputError
from ergotasks.human.arm import SIDES
from ergotasks.human.model import HumanModel
from ergotasks.human.torso import TorsoFrame
from ergotasks.metrics.ergonomics import arm_pair_scores, worst_of_pair
from ergotasks.metrics.manipulability import force_ellipsoid, unit_direction
from ergotasks.posture.state import LEFT, RIGHT, PostureState, model_constants
from ergotasks.tasks import (
    ArmTerms,
    ErgonomicsTask,
    JointLimitConstraint,
    ManipulabilityTask,
    PostureTask,
    WristBandConstraint,
    eq8_tasks,
)
from ergotasks.tasks.base import Constraint, Task, check_weight
from ergotasks.tasks.eq8 import DEFAULTS
from ergotasks.tasks.limits import ARM_LOWER as LOWER  # noqa: F401  (for existing callers)
from ergotasks.tasks.limits import ARM_UPPER as UPPER  # noqa: F401

FEASIBILITY_TOL = 1e-9
STATE_CACHE_SIZE = 8  # states a problem keeps (the latest q evaluated), see PostureProblem.state


@dataclass(frozen=True)
class PostureProblem:
    """Eq. 8 for one human model and one initial posture.

    Attributes:
        model: Human model (torso frame).
        q_init: Initial posture [q_l; q_r] (8,) [rad], inside the joint limits.
        alpha, beta, gamma: Weights of the ergonomic, manipulability and posture terms.
        m0: Reference force manipulability [1/m].
        eps: Wrist band half-width [m].
        variant: Continuous score variant.
        reading: Manipulability reading, ``"radius"`` or ``"axis"``.
        load_direction: Load direction in the torso frame (normalised).
        wrist_distance: d0 [m]; None means the initial wrist distance.
        aggregation: Worst-arm aggregation of :class:`ErgonomicsTask`.
        temperature: Smooth-max temperature.
        tasks: A user's own :class:`~ergotasks.tasks.Task` objects, added to eq. 8's
            (:attr:`all_tasks`); every back end consumes them.
        constraints: A user's own :class:`~ergotasks.tasks.Constraint` objects (g(q) <= 0),
            added to eq. 8's joint limits and band (:attr:`all_constraints`).

    The cost is the sum of :attr:`all_tasks`' costs (each task's own fast evaluation). d0 and
    eq. 8's tasks are built once on construction, :meth:`state` keeps the last
    :data:`STATE_CACHE_SIZE` states (keyed by the bytes of q). These caches are plain
    attributes, not dataclass fields: equality, ``repr``, :func:`dataclasses.replace` and
    :func:`dataclasses.asdict` ignore them.
    """

    model: HumanModel
    q_init: np.ndarray
    alpha: float = DEFAULTS["alpha"]
    beta: float = DEFAULTS["beta"]
    gamma: float = DEFAULTS["gamma"]
    m0: float = DEFAULTS["m0"]
    eps: float = DEFAULTS["eps"]
    variant: str = DEFAULTS["variant"]
    reading: str = DEFAULTS["reading"]
    load_direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    wrist_distance: float | None = None
    aggregation: str = "epigraph"
    temperature: float = 0.05
    tasks: tuple[Task, ...] = ()
    constraints: tuple[Constraint, ...] = ()

    def __post_init__(self) -> None:
        for name, kind in (("tasks", Task), ("constraints", Constraint)):
            items = getattr(self, name)
            items = (items,) if isinstance(items, kind) else tuple(items)
            for item in items:
                if not isinstance(item, kind):
                    raise InputError(
                        f"{name} must hold {kind.__module__}.{kind.__name__} objects, "
                        f"got {type(item).__name__}"
                    )
            object.__setattr__(self, name, items)
        q = np.array(self.q_init, dtype=float).reshape(-1)  # a copy: [q_l; q_r]
        if q.size != 8:
            raise InputError(
                f"q_init must have 8 angles [q_l; q_r], got shape {np.shape(self.q_init)}"
            )
        if not np.isfinite(q).all():
            raise InputError(f"posture angles must be finite, got {q.tolist()}")
        q.flags.writeable = False  # d0 and the state cache refer to it
        object.__setattr__(self, "q_init", q)
        for name in ("alpha", "beta", "gamma", "m0", "eps"):
            object.__setattr__(self, name, check_weight(getattr(self, name), name))
        object.__setattr__(self, "load_direction", unit_direction(self.load_direction))
        if self.wrist_distance is not None:
            d = float(self.wrist_distance)
            if not (np.isfinite(d) and d > 0):
                raise InputError(f"wrist_distance must be > 0 m, got {self.wrist_distance!r}")
            object.__setattr__(self, "wrist_distance", d)
        # Caches (not dataclass fields).
        object.__setattr__(self, "_constants", model_constants(self.model))
        object.__setattr__(self, "_states", {})
        d0 = self.wrist_distance
        if d0 is None:
            d0 = self.state(self.q_init).wrist_distance
        object.__setattr__(self, "_d0", d0)
        own_tasks, own_constraints = eq8_tasks(
            self.q_init, d0, self.alpha, self.beta, self.gamma, self.m0, self.eps,
            self.variant, self.reading, self.load_direction, self.aggregation, self.temperature,
        )  # fmt: skip
        object.__setattr__(self, "_eq8", (own_tasks, own_constraints))
        object.__setattr__(self, "_all_tasks", own_tasks + self.tasks)
        object.__setattr__(self, "_all_constraints", own_constraints + self.constraints)
        boxes = [box for box in (c.bounds() for c in self._all_constraints) if box is not None]
        if len(boxes) == 1:  # eq. 8's joint limits (read-only arrays)
            object.__setattr__(self, "_bounds", boxes[0])
        else:
            lower, upper = np.full(q.size, -np.inf), np.full(q.size, np.inf)
            for box in boxes:
                lower, upper = np.maximum(lower, box[0]), np.minimum(upper, box[1])
            lower.flags.writeable = upper.flags.writeable = False
            object.__setattr__(self, "_bounds", (lower, upper))

    @classmethod
    def from_ik(
        cls,
        ik: Any,
        frame: int,
        load_direction_world: np.ndarray = (0.0, 0.0, 1.0),
        recording: Any = None,
        **params: Any,
    ) -> PostureProblem:
        """The problem for frame ``frame`` of an :class:`ergotasks.human.ik.IKResult`.

        The load direction is given in the world frame and expressed in that frame's torso
        frame; ``params`` are the other fields (alpha, beta, ...). With the ``recording`` the
        IK was solved from, the model is that frame's body (:func:`frame_model`: the frame's
        own shoulder positions, so the model's wrists at q_init are the recorded wrists and
        the wrist band holds between them); without it, the recording-wide model
        ``ik.model`` (median shoulder positions).

        Raises:
            InputError: the frame index is out of range or the frame is invalid (with reason).
        """
        n = ik.n_frames
        if not isinstance(frame, (int, np.integer)) or not -n <= frame < n:
            raise InputError(
                f"frame {frame!r} out of range: the recording has {n} frames (0..{n - 1})"
            )
        k = int(frame) % n
        if not ik.valid[k]:
            raise InputError(f"frame {k} cannot be optimised: {ik.reasons[k]}")
        u = unit_direction(load_direction_world, "load direction")
        u_torso = ik.torso.rotation[k].T @ u
        q = np.concatenate([ik.q_left[k], ik.q_right[k]])
        model = ik.model if recording is None else frame_model(ik, recording, k)
        return cls(model, q, load_direction=u_torso, **params)

    # ----------------------------------------------------------------- the tasks
    @property
    def all_tasks(self) -> tuple[Task, ...]:
        """Eq. 8's tasks (ergonomics, manipulability, posture), then the user's."""
        return self._all_tasks

    @property
    def all_constraints(self) -> tuple[Constraint, ...]:
        """Eq. 8's constraints (joint limits, wrist band), then the user's."""
        return self._all_constraints

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of q [rad]: those of the constraints with :meth:`Constraint.bounds`."""
        return self._bounds[0]

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of q [rad] (see :attr:`lower`)."""
        return self._bounds[1]

    def ergonomics_task(self) -> ErgonomicsTask:
        """alpha s(q)^2 (the problem's own task object)."""
        return self._eq8[0][0]

    def manipulability_task(self) -> ManipulabilityTask:
        """beta m(q)^2 (the problem's own task object)."""
        return self._eq8[0][1]

    def posture_task(self) -> PostureTask:
        """gamma ||q - q_init||^2 (the problem's own task object)."""
        return self._eq8[0][2]

    def joint_limits(self) -> JointLimitConstraint:
        """The joint limits (the problem's own constraint object)."""
        return self._eq8[1][0]

    def band(self) -> WristBandConstraint:
        """The wrist-distance band (the problem's own constraint object)."""
        return self._eq8[1][1]

    @property
    def target_wrist_distance(self) -> float:
        """d0 [m] (computed once, on construction)."""
        return self._d0

    def with_start(self, q_init: np.ndarray) -> PostureProblem:
        """The same problem from another initial posture (and its own wrist distance)."""
        return replace(self, q_init=np.asarray(q_init, dtype=float))

    # ----------------------------------------------------------------- exact evaluation
    def state(self, q: np.ndarray) -> PostureState:
        """Kinematic state at q (8,) [rad]; the same object for the same q (recent ones kept).

        The state is read-only (:class:`~ergotasks.posture.state.PostureState`), so sharing it
        is safe; its Hessians are computed on first use.
        """
        q = np.asarray(q, dtype=float)
        key = q.tobytes()
        states = self._states
        st = states.get(key)
        if st is None:
            st = PostureState.at(self._constants, q)
            if len(states) >= STATE_CACHE_SIZE:
                try:
                    del states[next(iter(states))]  # the oldest
                except (KeyError, RuntimeError, StopIteration):  # another thread got there
                    pass
            states[key] = st
        return st

    def arm_scores(self, q: np.ndarray, gradient: bool = True) -> ArmTerms:
        """Both arms' continuous scores s(q_l), s(q_r) and ds/dq_arm (2, 4) [1/rad]
        (:func:`~ergotasks.metrics.ergonomics.arm_pair_scores` of the problem's variant)."""
        sg = arm_pair_scores(q, self.variant, gradient)
        return ArmTerms(sg.value, sg.gradient, None)

    def worst_score(self, q: np.ndarray) -> float:
        """max(s(q_l), s(q_r)), the true max of eq. 8's ergonomic term."""
        return worst_of_pair(q, self.variant)

    def arm_manipulability(self, q: np.ndarray | PostureState, order: int = 1) -> ArmTerms:
        """Both arms' force manipulability m_l, m_r [1/m] and derivatives up to ``order``
        (:meth:`ManipulabilityTask.arm_terms <ergotasks.tasks.ManipulabilityTask.arm_terms>`)."""
        st = q if isinstance(q, PostureState) else self.state(q)
        return self.manipulability_task().arm_terms(st, order)

    def cost(self, q: np.ndarray) -> float:
        """Exact cost at q: the sum of :attr:`all_tasks`' costs (eq. 8 with the true max of
        the arm scores, plus the user's tasks)."""
        st = self.state(q)
        cost = 0.0
        for task in self._all_tasks:
            cost += task.cost(st)
        return cost

    def gradient(self, q: np.ndarray) -> np.ndarray:
        """d cost / dq (nv,): the sum of :attr:`all_tasks`' gradients (at a tie of the arm
        scores or on a kink, a subgradient)."""
        st = self.state(q)
        g = np.zeros(st.nv)
        for task in self._all_tasks:
            g += task.gradient(st)
        return g

    def limit_violation(self, q: np.ndarray) -> float:
        """How far q lies outside the joint limits [rad] (0 inside)."""
        return self.joint_limits().violation(np.asarray(q, dtype=float))

    def band_violation(self, q: np.ndarray | PostureState) -> float:
        """How far outside the wrist band the posture is [m] (0 inside)."""
        st = q if isinstance(q, PostureState) else self.state(q)
        return self.band().violation(st)

    def constraint_violation(self, q: np.ndarray | PostureState) -> float:
        """The largest violation of :attr:`all_constraints` [rad, m, or the user's units]."""
        st = q if isinstance(q, PostureState) else self.state(q)
        worst = 0.0
        for constraint in self._all_constraints:
            worst = max(worst, constraint.violation(st))
        return worst

    def is_feasible(self, q: np.ndarray, tol: float = FEASIBILITY_TOL) -> bool:
        """True when q satisfies every constraint within ``tol``."""
        return self.constraint_violation(q) <= tol

    def evaluate(self, q: np.ndarray) -> dict[str, Any]:
        """Scores, manipulability, wrist distance and ellipsoids at q (JSON-ready)."""
        st = self.state(q)
        ergo = self.ergonomics_task()
        manip = self.manipulability_task()
        rows = ergo.arm_rows(st)
        out: dict[str, Any] = {
            "score": float(np.max(rows.values)),
            "score_left": float(rows.values[0]),
            "score_right": float(rows.values[1]),
            # ||(m_l - m0, m_r - m0)||: the deviation from m0, not a manipulability [1/m]
            "manipulability_deviation": float(np.linalg.norm(manip.compute_error(st))),
            "wrist_distance_m": st.wrist_distance,
            "cost": self.cost(q),
        }
        for name, arm_state in (("left", st.left), ("right", st.right)):
            mv = manip.arm_values(arm_state, gradient=False)
            ell = force_ellipsoid(arm_state.jacobian)
            out[f"manipulability_{name}"] = float(mv.value)
            out[f"near_singular_{name}"] = bool(mv.near_singular)
            out[f"ellipsoid_{name}"] = {
                "semi_axes": ell.semi_axes.tolist(),
                "directions": ell.directions.T.tolist(),  # one row per semi-axis
            }
        return out


STATUSES = (
    "converged",  # a stationary point within tolerance
    "max_iterations",  # stopped at the iteration limit; the result is feasible and no worse
    "infeasible_start",  # the initial posture violates the band or the limits: q_init returned
    "solver_failure",  # the back end failed; the best feasible iterate is returned
)


@dataclass(frozen=True)
class PostureResult:
    """Outcome of a posture optimisation.

    Attributes:
        problem: The problem solved.
        q_opt: Optimised posture (8,) [rad] (q_init when nothing better was found).
        status: One of :data:`STATUSES`.
        message: Human-readable detail of the status.
        iterations: Outer iterations (accepted or rejected steps).
        solve_time_s: Wall time [s].
        backend: Name of the back end.
        cost_history: Exact cost after each accepted step, starting with the initial cost.
    """

    problem: PostureProblem
    q_opt: np.ndarray
    status: str
    message: str
    iterations: int
    solve_time_s: float
    backend: str
    cost_history: tuple[float, ...] = ()

    @property
    def q_init(self) -> np.ndarray:
        """Initial posture (8,)."""
        return self.problem.q_init

    @property
    def ok(self) -> bool:
        """True for ``converged`` or ``max_iterations`` (q_opt is feasible and no worse)."""
        return self.status in ("converged", "max_iterations")

    @property
    def cost_init(self) -> float:
        """Exact cost at q_init."""
        return self.problem.cost(self.q_init)

    @property
    def cost_opt(self) -> float:
        """Exact cost at q_opt."""
        return self.problem.cost(self.q_opt)

    def to_dict(self, torso: TorsoFrame | None = None) -> dict[str, Any]:
        """JSON-ready summary; with ``torso`` the elbow and wrist positions are in the world."""
        torso = torso or TorsoFrame.identity()
        before = self.problem.evaluate(self.q_init)
        after = self.problem.evaluate(self.q_opt)

        def points(q: np.ndarray) -> dict[str, dict[str, list[float]]]:
            st = self.problem.state(q)
            return {
                side: {
                    "elbow": torso.to_world(arm.elbow).tolist(),
                    "wrist": torso.to_world(arm.wrist).tolist(),
                    "shoulder": torso.to_world(self.problem.model.arm(side).shoulder).tolist(),
                }
                for side, arm in (("left", st.left), ("right", st.right))
            }

        from ergotasks.posture.summary import posture_summary

        p = self.problem
        q = [
            {"left": x[LEFT].tolist(), "right": x[RIGHT].tolist()}
            for x in (self.q_init, self.q_opt)
        ]
        parameters = {
            "alpha": p.alpha,
            "beta": p.beta,
            "gamma": p.gamma,
            "m0": p.m0,
            "eps": p.eps,
            "variant": p.variant,
            "reading": p.reading,
            "aggregation": p.aggregation,
            "load_direction_torso": p.load_direction.tolist(),
            "wrist_distance_m": p.target_wrist_distance,
        }
        pts = (points(self.q_init), points(self.q_opt))
        return posture_summary(self, (q[0], q[1]), pts, (before, after), parameters)

    def to_json(self, torso: TorsoFrame | None = None) -> str:
        """:meth:`to_dict` as JSON text."""
        return json.dumps(self.to_dict(torso), indent=1)


def frame_model(ik: Any, recording: Any, frame: int) -> HumanModel:
    """The body of one frame: ``ik.model`` with that frame's shoulder markers as shoulders.

    The shoulders are the recording's markers in the frame's torso frame (``ik.torso``); the
    segment lengths stay the model's. IK places each arm at the frame's own shoulder, so at
    the frame's angles this model's elbows and wrists are the recorded ones (to the IK
    residual). A frame whose shoulders are not finite keeps the recording-wide model.
    """
    k = int(frame)
    rot, origin = ik.torso.rotation[k], ik.torso.origin[k]
    shoulders = [rot.T @ (np.asarray(recording.marker(s, "shoulder")[k]) - origin) for s in SIDES]
    if not all(np.all(np.isfinite(x)) for x in shoulders):
        return ik.model
    model = ik.model
    return replace(
        model,
        left=replace(model.left, shoulder=shoulders[0]),
        right=replace(model.right, shoulder=shoulders[1]),
        source=f"{model.source}, frame {k}",
    )


def valid_frames(ik: Any, frames: Any = None) -> list[int]:
    """The frames of ``ik`` (all, or the indices ``frames``) that IK marked valid, in order."""
    n = ik.n_frames
    chosen = range(n) if frames is None else [int(k) % n for k in np.atleast_1d(frames)]
    return [k for k in chosen if ik.valid[k]]


def frame_problems(
    ik: Any,
    recording: Any = None,
    frames: Any = None,
    load_direction_world: np.ndarray = (0.0, 0.0, 1.0),
    **params: Any,
):
    """``(frame, PostureProblem)`` for every valid frame (:func:`valid_frames`), skipping the
    frames IK marked invalid; ``recording`` gives each frame its own body
    (:meth:`PostureProblem.from_ik`)."""
    for k in valid_frames(ik, frames):
        yield k, PostureProblem.from_ik(ik, k, load_direction_world, recording, **params)


def problem_parameters(problem: PostureProblem) -> dict[str, Any]:
    """The scalar parameters of ``problem`` (for logs)."""
    d = asdict(replace(problem, tasks=(), constraints=()))
    d.pop("model")
    d["tasks"] = [repr(t) for t in problem.tasks]
    d["constraints"] = [repr(c) for c in problem.constraints]
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}
