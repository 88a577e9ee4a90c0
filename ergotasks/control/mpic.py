"""Bimanual model-predictive impedance controller (MPIC), paper eq. cost_function.

Model. Each arm is a mass-normalised Cartesian double integrator in its error coordinates
with respect to a time-parametrised reference: per arm ``X = [e, e_dot]`` with ``e`` the
position error [m] (and, for ``dim = 6``, the rotation-vector error [rad], small-angle
linearised over the horizon, so e_dot is the velocity error in the same world frame), and::

    e_ddot = u - a_ref + f_e

with u the commanded Cartesian acceleration (force per unit mass) [m/s^2, rad/s^2], a_ref
the reference acceleration and f_e the measured external wrench per unit mass (held over the
horizon). Exact zero-order-hold discretisation at dt, stacked over both arms::

    X_{k+1} = A X_k + B (u_k - a_ref,k + f_e,k),  A = [[I, dt I], [0, I]],
    B = [[dt^2/2 I], [dt I]]

(the paper's interaction model X_{k+1} = A_k X_k + B_k u_k with constant matrices).

Cost. The four-term cost collapses (:mod:`ergotasks.control.tasks`) to
``sum_k ||u_k - u*_k(X_k)||^2_Qeq`` with u* the bimanual impedance law. The controller writes
``u_k = u*_k(X_k) + delta_k`` (pre-stabilised variables), so the prediction runs on the closed
loop ``A_cl = A - B G`` and the cost is the diagonal ``sum_k delta_k^T Qeq delta_k``
(condition number 1 for scalar weights; ``shared/design/mpic.md``). Bounds (paper:
||u|| <= u_max, ||X|| <= X_max), per component:

* ``|u_0| <= input_limit``: a hard box on delta_0 (always feasible);
* ``|u_k| <= input_limit`` for predicted k >= 1, ``|e_dot_k + v_ref,k| <= velocity_limit``
  (absolute velocity), ``|e_k| <= tube`` (tube around the reference), k = 1..N: linear rows in
  delta, each scaled by its limit and normalised. ``constraint_mode="soft"`` (default) relaxes
  them with one shared slack eps >= 0 (largest violation as a fraction of the limit),
  penalised by ``soft_penalty * eps + eps^2 / 2``. It is an exact penalty (same solution as
  the hard problem) when the hard problem is feasible and ``soft_penalty`` exceeds the sum of
  the multipliers; measured at N = 20, dt = 1 ms on the benchmark scenario: sum median 2.7,
  p99 21, max 141 against the default 100. The soft QP is never infeasible, which matters:
  in the same scenario with hard rows, 83 % of the QPs were infeasible (once the push has
  moved an arm out of its tube, 20 ms of bounded input cannot bring it back). ``"hard"``
  keeps the rows hard (an infeasible step falls back).

Finding (mpic.md): for any positive weights, as long as no bound binds, the optimum is
delta = 0, i.e. the MPC reproduces the impedance law exactly, for any N. The MPC only changes
the command where a bound binds. The controller uses this: when delta = 0 is feasible it skips
the QP (status UNCONSTRAINED); likewise when the clipped law (u_0 on its box, delta_k = 0
for k >= 1) satisfies every row (status SATURATED). Both are optima of relaxations that are
feasible for the full QP, hence its optimum. ``fast_paths=False`` always solves the QP.

Problem size (measured on the 2-core machine, ``bench/mpic.py``):

* ``move_blocks`` (default 5 geometric blocks) holds delta constant over blocks: 61 QP
  variables for full poses at any N instead of 12 N + 1.
* ``state_check="blocks"`` (default) checks the predicted bounds at the block boundaries
  only, and ``min_sensitivity`` drops the rows that the command can hardly move (the tube
  one step ahead at dt = 1 ms): 240 rows at N = 20 instead of 1416.
* The QP back end (:class:`ergotasks.control.qp.ProxsuiteSolver`) first certifies the
  previous step's active set at the new bounds (KKT system; in the benchmark's closed loop
  the active set is unchanged on most QP steps), then tries a few active-set changes from it
  (``QPSettings.active_set_changes``), and calls ProxSuite only when neither gives a
  certified optimum; a certified solution is exact, so it agrees with DAQP to ~1e-10. The QP
  settings' ``working_set`` (default off) hands ProxSuite only the rows that can bind (row
  generation, :class:`ergotasks.control.qp.WorkingSetSolver`).

One product per unconstrained step. When every task's offset is affine in its inputs
(:meth:`ergotasks.control.tasks.MPCTask.offset_coefficients`; the paper's tasks are), u*_0,
every predicted row at delta = 0 and the box on u_0 are one linear map of the step's inputs,
composed at construction (``_build_fast_check``): a step on which no bound binds is one
product and a comparison (status UNCONSTRAINED, the QP's vectors computed only when asked
for, e.g. by :meth:`MPIC.predict`); any other step, and tasks with a general offset, take the
full step. The 1 kHz :meth:`MPIC.servo_law` is likewise one product.

Figures (ProxSuite and DAQP medians, p99, ratio): ``bench/README.md``.

Real time. ``time_budget_s`` (default: none, so simulations are deterministic) turns a slow
solve into a fallback. The budget is checked against the solver's own time: the thread CPU time
of the QP update and solve (``QPResult.cpu_time_s``), not the wall time, which also counts
the time the process was preempted (measured under load: wall p99 4.5 ms against CPU p99
0.84 ms, issue 13): a solution that was computed within the budget is used; one whose solver
needed longer is discarded, as it would be late on a dedicated core too. In a real-time
process limit BLAS/OpenMP to one thread
(``OMP_NUM_THREADS=1``, ``OPENBLAS_NUM_THREADS=1``; with two, steps stalled for one scheduler
tick, ~4.3 ms) and keep the garbage collector out of the loop (``gc.disable()``/``gc.freeze()``).

Faults. A failed QP (iteration limit, infeasible, numerical error), one over the time budget or
an injected failure (``step(fail=...)``) returns ``fallback=True`` with the best command
available, never ``u = 0``: the *shifted previous plan* (the impedance law at the current state
plus the last solution's correction delta_k for the step k that is now current, while
k < N) or, without a usable plan, the *clipped impedance law* clip(u*_0) (the QP's optimum
when only the input box binds). Both are recomputed at the current state, so the loop stays
closed. Every fallback is counted with its cause (``stats.fallback_causes``) and the command
used (``stats.fallback_commands``).

Output. ``u`` per arm, ``(2, dim)``, rows left/right. The robot torque is
``tau = J^T Lambda(q) u + g(q) + C(q, qd) qd`` (Lambda the Cartesian inertia keeps the model
constant; with a constant nominal mass ``mass * u`` is the Cartesian wrench [N, N m]).
Between MPC ticks (e.g. MPC at 100-250 Hz with dt = 10 ms) the caller can run
:meth:`MPIC.impedance_law` at the servo rate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ergotasks.control.constraints import ConstraintContext, JointTerms, MPCConstraint
from ergotasks.control.qp import (
    SOLVERS,
    QPProblem,
    QPSettings,
    SolveStatus,
    make_solver,
)
from ergotasks.control.tasks import (
    MPCTask,
    OffsetCoefficients,
    StackLayout,
    TaskContext,
    arm_vector,
    equivalent_weight,
    paper_tasks,
)
from ergotasks.exceptions import InputError

__all__ = [
    "COCARRY_GAINS",
    "MPIC",
    "ActiveBounds",
    "ControlResult",
    "MPICParams",
    "MPICStats",
    "Prediction",
    "ReferenceWindow",
    "StepRecord",
    "block_lengths",
    "double_integrator",
    "pose_error",
]

#: Gains of the co-carrying MPIC (pose, per component x, y, z, rx, ry, rz; the simulation's and the
#: scenario schema's defaults). A co-carrying partner leads horizontally and shares the load
#: vertically: in x and y the hands yield to the measured wrench (K_F = 1) as an impedance of
#: apparent mass 6 kg, stiffness 6 * 200 = 1200 N/m and damping 6 * 28.3 = 170 N s/m per hand
#: (critically damped, 2.3 Hz; with 100 1/s^2 the human's lag in the default scenario cost 5.8 mm
#: of tracking, 3.5 mm with 200); vertically and in rotation they reject it (K_F = 0) and hold the
#: reference with 400 1/s^2 and 40 1/s. Why 6 kg: the measured wrench is fed back, delayed and
#: noisy. The part of the hand inside the sensor (0.76 kg) puts its own inertial force in the
#: reading, a loop gain K_F m_tool / m that must stay below 1 (``tests/test_mpic.py``: a single
#: hand, 1 ms delay, 0.1 N noise, is stable at 6 kg for Lambda 6-12 kg and diverges at 0.5 kg); and
#: in MuJoCo, with both hands feeding back the same squeeze and the arm's own Cartesian inertia 6-9
#: kg along x, y, the default task on the realistic plant tracked to 4.0 mm at m = 6 kg but 78 mm
#: (torque ratio 4) at 1 kg and 19 mm at 3 kg (K_p 200): an apparent inertia near the arm's own
#: keeps the loop gain K_F Lambda / m - 1 small.
COCARRY_GAINS: dict[str, Any] = {
    "stiffness": (200.0, 200.0, 400.0, 400.0, 400.0, 400.0),
    "damping": (28.3, 28.3, 40.0, 40.0, 40.0, 40.0),
    "coupling_stiffness": 800.0,
    "coupling_damping": 40.0,
    "force_gain": (1.0, 1.0, 0.0, 0.0, 0.0, 0.0),
    "mass": (6.0, 6.0, 6.0, 0.1, 0.1, 0.1),
}

_ACTIVE_TOL = 1e-6  # normalised row slack below which a bound counts as active
_FAST_TOL = 1e-12  # row tolerance of the closed-form paths (normalised units)


def block_lengths(horizon: int, n_blocks: int) -> tuple[int, ...]:
    """Move-blocking lengths: ``n_blocks`` blocks growing geometrically, first of length 1.

    Returns:
        Tuple of positive ints summing to ``horizon`` (``(1,) * horizon`` if
        ``n_blocks >= horizon``).
    """
    if n_blocks < 1:
        raise InputError(f"move_blocks must be >= 1, got {n_blocks}")
    if n_blocks >= horizon:
        return (1,) * horizon
    raw = np.geomspace(1.0, horizon + 1.0, n_blocks + 1) - 1.0
    edges = [0]
    for i in range(1, n_blocks):
        e = int(round(raw[i]))
        edges.append(max(edges[-1] + 1, min(e, horizon - (n_blocks - i))))
    edges.append(horizon)
    return tuple(int(b - a) for a, b in zip(edges[:-1], edges[1:], strict=True))


def double_integrator(dim_total: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of ``dim_total`` decoupled double integrators (one arm).

    State ``[e, e_dot]``, input acceleration: A = [[I, dt I], [0, I]],
    B = [[dt^2/2 I], [dt I]].
    """
    eye = np.eye(dim_total)
    a = np.block([[eye, dt * eye], [np.zeros_like(eye), eye]])
    b = np.vstack([0.5 * dt * dt * eye, dt * eye])
    return a, b


def pose_error(position, rotation, position_ref, rotation_ref) -> np.ndarray:
    """6-D pose error of one arm: ``[p - p_ref, log(R R_ref^T)]``, [m] and [rad] (world frame).

    The rotation part is the rotation vector of R R_ref^T; for small errors its rate is
    omega - omega_ref (world-frame angular velocities), which is the MPIC's linearisation.
    """
    from scipy.spatial.transform import Rotation

    p = np.asarray(position, float) - np.asarray(position_ref, float)
    r = np.asarray(rotation, float) @ np.asarray(rotation_ref, float).T
    if p.shape != (3,) or r.shape != (3, 3):
        raise InputError("pose_error expects positions (3,) and rotation matrices (3, 3)")
    return np.concatenate([p, Rotation.from_matrix(r).as_rotvec()])


@dataclass(frozen=True)
class MPICParams:
    """Parameters of :class:`MPIC` (validated on construction).

    Per-arm values accept a scalar, a ``(dim,)`` or a ``(2, dim)`` array (rows left, right;
    for dim = 6 the columns are x, y, z [linear] then rx, ry, rz [angular]).

    Attributes:
        dim: 3 (position only) or 6 (position + orientation) error components per arm.
        horizon: Prediction steps N.
        dt: Prediction step [s].
        move_blocks: ``None`` (delta free at every step), a number of geometric blocks
            (:func:`block_lengths`) or explicit block lengths summing to N.
        stiffness, damping: K_I = [K_p, K_d] per unit mass [1/s^2], [1/s].
        coupling: Use the dual-arm coupling task.
        coupling_stiffness, coupling_damping: K_C on C e and C e_dot [1/s^2], [1/s]; scalar or
            ``(r,)`` with r the rows of the collaborative matrix.
        collaborative_matrix: C, ``(r, 2 dim)``; ``None`` for [I, -I].
        force_feedback: Use the force task (with it, u* cancels the measured wrench and
            re-applies K_F times the force error).
        force_gain: K_F (dimensionless).
        mass: Apparent mass / inertia [kg, kg m^2] that turns measured wrenches into
            accelerations (f = F / mass).
        weight_impedance, weight_coupling, weight_force, weight_split: Diagonals of Q_I, Q_C,
            Q_F, Q_u (> 0).
        input_limit: |u| bound per component [m/s^2, rad/s^2] (``inf``: none).
        velocity_limit: |absolute velocity| bound [m/s, rad/s] (``inf``: none).
        tube: |error| bound around the reference [m, rad] (``inf``: none).
        constraint_mode: ``"soft"`` or ``"hard"`` predicted bounds (module docstring).
        soft_penalty: Linear penalty on the shared slack eps (fraction of the limit). The QP
            cost is normalised: delta is measured in units of ``input_limit`` and the
            largest diagonal weight is 1. Exact when it exceeds the multipliers' sum.
        state_check: ``"all"`` steps or only block ``"blocks"`` boundaries for the predicted
            bounds.
        min_sensitivity: Keep a predicted-bound row only if a full-scale delta (every
            component at ``input_limit``, or 1 where unbounded) can move it by at least this
            fraction of its limit (1-norm of its row); rows the command can hardly move cannot
            be enforced anyway. 0 keeps every row.
        solver: ``"proxsuite"``, ``"daqp"`` or ``"closed_form"`` (impedance law, no bounds).
        time_budget_s: Solve-time budget [s]; a slower QP solve falls back. ``None`` (default)
            means no budget, so that simulations do not depend on wall-clock time; a
            real-time loop sets it (e.g. to its period). 0 makes every QP solve fall back.
        qp: :class:`ergotasks.control.qp.QPSettings`.
        fast_paths: Skip the QP when delta = 0 (status UNCONSTRAINED) or the clipped law
            (status SATURATED) satisfies every bound: each is then the QP's optimum.
    """

    dim: int = 6
    horizon: int = 20
    dt: float = 1e-3
    move_blocks: int | tuple[int, ...] | None = 5
    stiffness: Any = 400.0
    damping: Any = 40.0
    coupling: bool = True
    coupling_stiffness: Any = 800.0
    coupling_damping: Any = 40.0
    collaborative_matrix: Any = None
    force_feedback: bool = True
    force_gain: Any = 0.0
    mass: Any = 1.0
    weight_impedance: Any = 1.0
    weight_coupling: Any = 1.0
    weight_force: Any = 1.0
    weight_split: Any = 1.0
    input_limit: Any = math.inf
    velocity_limit: Any = math.inf
    tube: Any = math.inf
    constraint_mode: str = "soft"
    soft_penalty: float = 100.0
    state_check: str = "blocks"
    min_sensitivity: float = 0.05
    solver: str = "proxsuite"
    time_budget_s: float | None = None
    qp: QPSettings = field(default_factory=QPSettings)
    fast_paths: bool = True

    def __post_init__(self) -> None:
        if self.dim not in (3, 6):
            raise InputError(f"MPICParams.dim must be 3 or 6, got {self.dim!r}")
        if int(self.horizon) != self.horizon or self.horizon < 1:
            raise InputError(f"MPICParams.horizon must be an integer >= 1, got {self.horizon}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise InputError(f"MPICParams.dt must be > 0 [s], got {self.dt}")
        self.blocks  # validates move_blocks  # noqa: B018
        for name in ("stiffness", "damping", "force_gain"):
            arm_vector(getattr(self, name), self.dim, f"MPICParams.{name}")
        for name in ("mass", "weight_impedance", "weight_coupling", "weight_force", "weight_split"):
            arm_vector(getattr(self, name), self.dim, f"MPICParams.{name}", positive=True)
        for name in ("input_limit", "velocity_limit", "tube"):
            lim = arm_vector(getattr(self, name), self.dim, f"MPICParams.{name}", nonneg=True)
            if np.any(lim == 0):
                raise InputError(f"MPICParams.{name} must be > 0 (inf for none), got {lim}")
        if self.constraint_mode not in ("soft", "hard"):
            raise InputError(
                f"MPICParams.constraint_mode={self.constraint_mode!r}; valid: 'soft', 'hard'"
            )
        if self.state_check not in ("all", "blocks"):
            raise InputError(f"MPICParams.state_check={self.state_check!r}; valid: 'all', 'blocks'")
        if self.solver not in SOLVERS:
            raise InputError(f"MPICParams.solver={self.solver!r}; valid: {sorted(SOLVERS)}")
        if not (self.min_sensitivity >= 0 and math.isfinite(self.min_sensitivity)):
            raise InputError(f"MPICParams.min_sensitivity must be >= 0, got {self.min_sensitivity}")
        if not (self.soft_penalty > 0 and math.isfinite(self.soft_penalty)):
            raise InputError(f"MPICParams.soft_penalty must be > 0, got {self.soft_penalty}")
        if self.time_budget_s is not None and not self.time_budget_s >= 0:
            raise InputError(
                f"MPICParams.time_budget_s must be >= 0 [s] or None, got {self.time_budget_s}"
            )

    @property
    def blocks(self) -> tuple[int, ...]:
        """Move-blocking lengths (sum N)."""
        mb = self.move_blocks
        if mb is None:
            return (1,) * int(self.horizon)
        if isinstance(mb, int | np.integer):
            return block_lengths(int(self.horizon), int(mb))
        lengths = tuple(int(b) for b in mb)
        if any(b < 1 for b in lengths) or sum(lengths) != self.horizon:
            raise InputError(
                f"MPICParams.move_blocks={mb!r} must be positive lengths summing to "
                f"horizon={self.horizon}"
            )
        return lengths

    @property
    def budget_s(self) -> float:
        """Effective solve-time budget [s]."""
        return math.inf if self.time_budget_s is None else float(self.time_budget_s)

    def arm(self, name: str) -> np.ndarray:
        """A per-arm parameter broadcast to ``(2, dim)``."""
        return arm_vector(getattr(self, name), self.dim, f"MPICParams.{name}", nonneg=True)


class ReferenceWindow(NamedTuple):
    """Reference over the horizon, per arm (rows left, right).

    Attributes:
        velocity: v_ref at t + k dt, k = 0..N, shape ``(N + 1, 2, dim)`` [m/s, rad/s].
        acceleration: a_ref at t + k dt, k = 0..N-1 (a longer array is cut), shape
            ``(N, 2, dim)`` [m/s^2, rad/s^2].
    """

    velocity: np.ndarray
    acceleration: np.ndarray


class Prediction(NamedTuple):
    """Predicted closed loop of one MPC step.

    Attributes:
        inputs: u_k, k = 0..N-1, shape ``(N, 2, dim)``.
        states: X_k = [e, e_dot] per arm, k = 0..N, shape ``(N + 1, 2, 2 dim)``.
    """

    inputs: np.ndarray
    states: np.ndarray


class ActiveBounds(NamedTuple):
    """Bounds that bind at the solution.

    Attributes:
        input_now: Per component of u_0, shape ``(2, dim)``: -1 at the lower limit, +1 at the
            upper, 0 free.
        predicted_input: Number of active predicted-input rows (k >= 1).
        velocity: Number of active velocity rows.
        tube: Number of active tube rows.
        violation: Soft slack eps (largest violation of the predicted bounds as a fraction of
            the limit); 0 in hard mode.
        constraint: Number of active rows of the user's constraints (``MPIC(constraints=)``).
    """

    input_now: np.ndarray
    predicted_input: int
    velocity: int
    tube: int
    violation: float
    constraint: int = 0

    @property
    def any(self) -> bool:
        """True if any bound binds."""
        return bool(
            np.any(self.input_now)
            or self.predicted_input
            or self.velocity
            or self.tube
            or self.constraint
        )


class ControlResult(NamedTuple):
    """Output of :meth:`MPIC.step`.

    Attributes:
        u: Command per arm, shape ``(2, dim)`` [m/s^2, rad/s^2]; on a fallback the fallback
            command (``fallback_command``), never zero by default.
        status: :class:`ergotasks.control.qp.SolveStatus`.
        solve_time_s: QP update + solve wall time [s] (0 when the QP was skipped).
        iterations: Solver iterations.
        active_bounds: :class:`ActiveBounds`.
        fallback: True when the QP failed (``status``) and ``u`` is the fallback command.
        u_impedance: The impedance law u*_0, shape ``(2, dim)`` (for logging).
        plan: :class:`Prediction` when ``step(..., with_plan=True)``, else None.
        step_time_s: Wall time of the whole step [s] (vectors, fast paths, QP).
        fallback_command: ``""``, ``"shifted_plan"`` or ``"clipped_law"`` (see
            :meth:`MPIC.step`).
    """

    u: np.ndarray
    status: SolveStatus
    solve_time_s: float
    iterations: int
    active_bounds: ActiveBounds
    fallback: bool
    u_impedance: np.ndarray
    plan: Prediction | None = None
    step_time_s: float = 0.0
    fallback_command: str = ""


class StepRecord(NamedTuple):
    """Per-step log entry of :class:`MPIC`: time [s], status, QP solve time [us], iterations,
    fallback, whole-step time [us]."""

    t: float
    status: SolveStatus
    solve_time_us: float
    iterations: int
    fallback: bool
    step_time_us: float


@dataclass
class MPICStats:
    """Counters over the controller's life.

    ``fallback_causes``: fallbacks per failure status (``SolveStatus`` value);
    ``fallback_commands``: per command applied instead (``"shifted_plan"``, ``"clipped_law"``).
    """

    steps: int = 0
    qp_solves: int = 0
    unconstrained: int = 0
    saturated: int = 0
    fallbacks: int = 0
    over_time: int = 0
    cold_retries: int = 0
    fallback_causes: dict[str, int] = field(default_factory=dict)
    fallback_commands: dict[str, int] = field(default_factory=dict)


class _Rows(NamedTuple):
    """Candidate predicted-bound rows: index into Y, limits, scale, reference-velocity index."""

    index: np.ndarray  # into Y = [X_1..X_N, U_0..U_{N-1}]
    limit: np.ndarray  # symmetric limit (lower = -limit, upper = +limit), physical units
    vref: np.ndarray  # index into the flattened v_ref[1..N] or -1
    group: np.ndarray  # 0 predicted input, 1 velocity, 2 tube


class MPIC:
    """Bimanual model-predictive impedance controller.

    Build once from :class:`MPICParams` and a task list (default :func:`paper_tasks`, the
    paper's cost; any :class:`MPCTask` of dim ``params.dim`` may be added); call :meth:`step`
    every control period. All matrices (condensed prediction, constraint rows, Hessian) are
    built here and the QP solver is set up once; a step only computes the changing vectors and
    updates the solver.
    """

    def __init__(
        self,
        params: MPICParams | None = None,
        tasks: list[MPCTask] | None = None,
        constraints: list[MPCConstraint] | None = None,
    ) -> None:
        self.params = p = params or MPICParams()
        self.layout = lay = StackLayout(p.dim)
        m, n_u, n_x, n = p.dim, lay.n_u, lay.n_x, int(p.horizon)
        self.horizon = n
        self.tasks: list[MPCTask] = paper_tasks(p) if tasks is None else list(tasks)
        for t in self.tasks:
            if not isinstance(t, MPCTask) or t.layout.dim != m:
                raise InputError(f"MPIC tasks must be MPCTask instances with dim={m}, got {t!r}")
        if not self.tasks:
            raise InputError("MPIC needs at least one task")
        self.constraints: list[MPCConstraint] = list(constraints or ())
        for c in self.constraints:
            if not isinstance(c, MPCConstraint) or int(c.n_rows) < 1:
                raise InputError(
                    f"MPIC constraints must be MPCConstraint instances with n_rows >= 1, got {c!r}"
                )
        self._n_user = sum(int(c.n_rows) for c in self.constraints)
        self.gain = sum(t.gain() for t in self.tasks)
        # the summed offset when every task's is affine (OffsetCoefficients), else None; then
        # also the servo law as one product u*_0 = S [X, a_ref, f_e, F/m, F_d/m] + c
        coefs = [t.offset_coefficients() for t in self.tasks]
        self._offset_coef = self._servo = None
        if None not in coefs:
            summed = []
            for i, name in enumerate(OffsetCoefficients._fields):
                v = sum(np.asarray(c[i], dtype=float) for c in coefs)
                if np.shape(v) not in ((), (n_u,)) or not np.all(np.isfinite(v)):
                    raise InputError(
                        f"offset_coefficients().{name} of the MPIC tasks must be finite, "
                        f"shape ({n_u},); got {np.shape(v)}"
                    )
                summed.append(np.broadcast_to(v, (n_u,)).copy())
            self._offset_coef = oc = OffsetCoefficients(*summed)
            self._servo = (
                np.hstack([-self.gain, *(np.diag(oc[i]) for i in (0, 1, 3, 2))]),
                oc.constant,
            )
        self.qeq = equivalent_weight(self.tasks, p.arm("weight_split").reshape(-1))
        self._inv_mass = 1.0 / p.arm("mass").reshape(-1)
        self._ulim = p.arm("input_limit").reshape(-1)
        self._uscale = np.where(np.isfinite(self._ulim), self._ulim, 1.0)

        a1, b1 = double_integrator(m, p.dt)
        self.A = np.kron(np.eye(2), a1)
        self.B = np.kron(np.eye(2), b1)
        self.A_cl = self.A - self.B @ self.gain
        rho = float(np.max(np.abs(np.linalg.eigvals(self.A_cl))))
        if rho > 1.0 + 1e-9:
            raise InputError(
                f"the impedance law is unstable at dt={p.dt} s (spectral radius {rho:.4f} of "
                "the discrete closed loop): lower the stiffness/damping/coupling gains or dt"
            )
        self._build_prediction(n, n_u, n_x)
        self._build_qp(n, n_u, n_x)
        self._build_fast_check()
        self.stats = MPICStats()
        self.log: list[StepRecord] = []
        self._last = None
        self._pending = None  # input vector v of the last step if it took the one-product path
        self.last_solution: np.ndarray | None = None  # QP variables of the last step
        self._plan: tuple[float, np.ndarray] | None = None  # (time, delta_0..N-1) last success

    # ------------------------------------------------------------------ construction
    def _build_prediction(self, n: int, n_u: int, n_x: int) -> None:
        """Condensed closed-loop prediction Y = Psi_x X0 + Psi_z z + [0; h] + M delta."""
        powers = [np.eye(n_x)]
        for _ in range(n):
            powers.append(self.A_cl @ powers[-1])
        pst = np.vstack(powers)  # X_0..X_N
        gam = np.zeros(((n + 1) * n_x, n * n_u))
        pb = [pw @ self.B for pw in powers]
        for k in range(1, n + 1):
            for j in range(k):
                gam[k * n_x : (k + 1) * n_x, j * n_u : (j + 1) * n_u] = pb[k - 1 - j]
        gbig = np.kron(np.eye(n), self.gain)
        psi_x = np.vstack([pst[n_x:], -gbig @ pst[:-n_x]])
        psi_z = np.vstack([gam[n_x:], -gbig @ gam[:-n_x]])
        m_full = psi_z.copy()
        m_full[n * n_x :] += np.eye(n * n_u)
        blocks = self.params.blocks
        starts = np.concatenate([[0], np.cumsum(blocks)[:-1]])
        t_blk = np.zeros((n * n_u, len(blocks) * n_u))
        for b, (s0, length) in enumerate(zip(starts, blocks, strict=True)):
            for k in range(s0, s0 + length):
                t_blk[k * n_u : (k + 1) * n_u, b * n_u : (b + 1) * n_u] = np.diag(self._uscale)
        self._psi_x, self._psi_z, self._m = psi_x, psi_z, m_full @ t_blk
        self._t_blk_steps = t_blk  # QP block variables -> delta_k, k = 0..N-1 (physical)
        self._blocks, self._starts = blocks, starts
        self._n_delta = len(blocks) * n_u

    def _candidate_rows(self, n: int, n_u: int, n_x: int) -> _Rows:
        p, m = self.params, self.params.dim
        if p.state_check == "all":
            state_steps = list(range(1, n + 1))
            input_steps = list(range(1, n))
        else:
            ends = np.cumsum(self._blocks)
            state_steps = sorted({1, *ends.tolist()})
            input_steps = [int(s) for s in self._starts[1:]]
        vlim, tube = p.arm("velocity_limit").reshape(-1), p.arm("tube").reshape(-1)
        idx, lim, vref, grp = [], [], [], []
        for k in input_steps:
            for c in range(n_u):
                if np.isfinite(self._ulim[c]):
                    idx.append(n * n_x + k * n_u + c)
                    lim.append(self._ulim[c])
                    vref.append(-1)
                    grp.append(0)
        for k in state_steps:
            for a in range(2):
                for i in range(m):
                    c = a * m + i
                    base = (k - 1) * n_x + 2 * a * m
                    if np.isfinite(vlim[c]):
                        idx.append(base + m + i)
                        lim.append(vlim[c])
                        vref.append((k - 1) * n_u + c)
                        grp.append(1)
                    if np.isfinite(tube[c]):
                        idx.append(base + i)
                        lim.append(tube[c])
                        vref.append(-1)
                        grp.append(2)
        as_int = lambda v: np.array(v, dtype=int)  # noqa: E731
        return _Rows(as_int(idx), np.array(lim, float), as_int(vref), as_int(grp))

    def _build_qp(self, n: int, n_u: int, n_x: int) -> None:
        p = self.params
        rows = self._candidate_rows(n, n_u, n_x)
        # Drop rows the command can hardly move: a full-scale delta (|delta| = input_limit)
        # changes them by less than min_sensitivity of their limit (e.g. the tube one step
        # ahead at dt = 1 ms). They cannot be enforced, only relaxed, and their nearly
        # parallel rows slow the solvers down.
        sens = np.abs(self._m[rows.index]).sum(axis=1) / rows.limit
        keep = sens >= p.min_sensitivity
        rows = _Rows(*(v[keep] for v in rows))
        self._rows = rows
        n_user = self._n_user
        self._soft = p.constraint_mode == "soft" and (rows.index.size > 0 or n_user > 0)
        off = 1 if self._soft else 0  # variables [eps (soft only), delta_hat blocks]
        self._off = off
        nv = off + self._n_delta
        # Hessian: block length * D Qeq D, normalised to max 1.
        hd = np.concatenate([length * self._uscale**2 * self.qeq for length in self._blocks])
        self._hscale = float(hd.max())
        h = np.zeros(nv)
        h[off:] = hd / self._hscale
        g = np.zeros(nv)
        if self._soft:
            h[0] = 1.0
            g[0] = p.soft_penalty
        a = self._m[rows.index] / rows.limit[:, None]  # rows of Y in units of the limit
        self._a = a
        self._a0 = np.ascontiguousarray(a[:, :n_u])  # their first-block columns
        self._psi_x_r = self._psi_x[rows.index]
        self._psi_z_r = self._psi_z[rows.index]
        self._psi_z_r_sum = self._psi_z_r.reshape(len(rows.index), n, n_u).sum(axis=1)
        is_u = rows.index >= n * n_x
        self._h_index = np.where(is_u, rows.index - n * n_x, 0)
        self._is_u = is_u
        if self._soft:
            upper = np.hstack([-np.ones((a.shape[0], 1)), a])
            lower = np.hstack([-np.ones((a.shape[0], 1)), -a])
            c = np.vstack([upper, lower])
        else:
            c = a
        norm = np.linalg.norm(c, axis=1) if c.size else np.zeros(0)
        if np.any(norm == 0):
            raise InputError("a predicted bound does not depend on the command (degenerate)")
        self._row_norm = norm
        c = c / norm[:, None] if c.size else np.zeros((0, nv))
        # the user's constraint rows (filled in every step; until then free): soft
        # [-1, G] <= hi and [-1, -G] <= -lo, hard lo <= G <= hi, G on the first block
        self._c_fixed = c.shape[0]
        if n_user:
            cu = np.zeros(((2 if self._soft else 1) * n_user, nv))
            cu[:, off] = 1.0
            if self._soft:
                cu[:, 0] = -1.0
            c = np.vstack([c, cu])
        lb = np.full(nv, -np.inf)
        ub = np.full(nv, np.inf)
        if self._soft:
            lb[0] = 0.0
        self.problem = QPProblem(
            np.diag(h), g, c, np.full(c.shape[0], -np.inf), np.full(c.shape[0], np.inf), lb, ub
        )
        self._box_finite = np.isfinite(self._ulim)
        self.solver = (
            make_solver(p.solver, self.problem, p.qp) if p.solver != "closed_form" else None
        )

    # ------------------------------------------------------------------ helpers
    def reference_times(self, t: float) -> np.ndarray:
        """Times t + k dt, k = 0..N, at which :meth:`step` samples a callable reference [s]."""
        return t + self.params.dt * np.arange(self.horizon + 1)

    def _reference(self, reference) -> tuple[np.ndarray, np.ndarray]:
        n, m = self.horizon, self.params.dim
        if reference is None:
            return np.zeros((n + 1, 2, m)), np.zeros((n, 2, m))
        vel = np.asarray(reference.velocity, dtype=float)
        acc = np.asarray(reference.acceleration, dtype=float)
        if (
            vel.shape != (n + 1, 2, m)
            or acc.ndim != 3
            or acc.shape[0] < n
            or acc.shape[1:] != (2, m)
        ):
            raise InputError(
                f"reference velocity {vel.shape} / acceleration {acc.shape}; expected "
                f"({n + 1}, 2, {m}) and ({n}, 2, {m}) (or longer) for horizon N={n}"
            )
        if not (np.all(np.isfinite(vel)) and np.all(np.isfinite(acc[:n]))):
            raise InputError("reference velocity/acceleration must be finite")
        return vel, acc[:n]

    def _acceleration(self, value) -> np.ndarray:
        m = self.params.dim
        a = np.asarray(value, dtype=float)
        if a.shape != (2, m) or not np.all(np.isfinite(a)):
            raise InputError(
                f"force_acceleration has shape {a.shape}; expected finite (2, {m}) "
                "[m/s^2, rad/s^2], rows left/right"
            )
        return a.reshape(-1)

    def _wrench(self, value, name: str) -> np.ndarray:
        m = self.params.dim
        if value is None:
            return np.zeros(2 * m)
        w = np.asarray(value, dtype=float)
        if w.shape != (2, m) or not np.all(np.isfinite(w)):
            raise InputError(
                f"{name} has shape {w.shape}; expected finite (2, {m}) [N, N m], rows left/right"
            )
        return w.reshape(-1) * self._inv_mass

    def impedance_law(
        self,
        state,
        force=None,
        acceleration_ref=None,
        desired_force=None,
        force_acceleration=None,
    ) -> np.ndarray:
        """The impedance law u*_0 = sum of the task targets (for the paper's tasks
        u* = a_ref - (K_I + C^T K_C C) X - f_e + K_F (F_e - F_d) / m).

        Args:
            state: ``(2, 2 dim)`` per-arm ``[e, e_dot]``.
            force, desired_force: ``(2, dim)`` external wrenches [N, N m] or None.
            acceleration_ref: ``(2, dim)`` reference acceleration or None.
            force_acceleration: ``(2, dim)`` f_e [m/s^2, rad/s^2] or None (see :meth:`step`).

        Returns:
            ``(2, dim)`` command (ignores every bound).
        """
        m = self.params.dim
        x0 = self.layout.stack_state(state)
        acc = (
            np.zeros(2 * m)
            if acceleration_ref is None
            else np.asarray(acceleration_ref, float).reshape(-1)
        )
        if acc.shape != (2 * m,):
            raise InputError(f"acceleration_ref must have shape (2, {m})")
        wr = self._wrench(force, "force")
        f = wr if force_acceleration is None else self._acceleration(force_acceleration)
        fd = self._wrench(desired_force, "desired_force")
        return self.servo_law(x0, acc, f, wr, fd).reshape(2, m)

    @property
    def servo_map(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The servo law as one affine map ``u*_0 = S [X, a_ref, f_e, F/m, F_d/m] + c``:
        ``(S (n_u, n_x + 4 n_u), c (n_u,))`` when every task gives
        :meth:`~ergotasks.control.tasks.MPCTask.offset_coefficients`, else None."""
        return self._servo

    def servo_law(
        self, x: np.ndarray, a_ref: np.ndarray, f: np.ndarray, wrench: np.ndarray, fd: np.ndarray
    ) -> np.ndarray:
        """:meth:`impedance_law` on stacked, unchecked vectors (for a servo loop).

        Args:
            x: Stacked state ``(n_x,)``. a_ref: ``(n_u,)``. f: f_e ``(n_u,)`` [m/s^2].
            wrench, fd: measured and desired wrench per unit mass (``F / mass``), ``(n_u,)``.

        Returns:
            u*_0, ``(n_u,)``.
        """
        if self._servo is not None:
            matrix, const = self._servo
            return matrix @ np.concatenate((x, a_ref, f, wrench, fd)) + const
        ctx = TaskContext(a_ref[None], f[None], fd[None], wrench[None])
        return self._offset(ctx)[0] - self.gain @ x

    def _offset(self, context: TaskContext) -> np.ndarray:
        """The summed task offsets h over the horizon, ``(N, n_u)``."""
        if self._offset_coef is not None:
            return self._offset_coef.apply(context)
        return sum(t.offset(context) for t in self.tasks)

    def per_mass(self, wrench: np.ndarray) -> np.ndarray:
        """A stacked wrench ``(n_u,)`` [N, N m] divided by the nominal mass (``F / mass``)."""
        return wrench * self._inv_mass

    # ------------------------------------------------------------------ step
    def step(
        self,
        t: float,
        state,
        force=None,
        reference: ReferenceWindow | Callable | None = None,
        desired_force=None,
        with_plan: bool = False,
        force_acceleration=None,
        fail: SolveStatus | None = None,
        joints: JointTerms | None = None,
    ) -> ControlResult:
        """One MPC step.

        Args:
            t: Current time [s] (a callable reference is sampled at :meth:`reference_times`).
            state: ``(2, 2 dim)`` per-arm ``[e, e_dot]``: pose error w.r.t. the reference
                [m, rad] (see :func:`pose_error`) and velocity error [m/s, rad/s].
            force: Measured external wrench on each end effector, ``(2, dim)`` [N, N m], held
                over the horizon; None for zero.
            reference: :class:`ReferenceWindow`, a callable ``times -> object with .velocity
                (T, 2, dim) and .acceleration (T, 2, dim)``, or None (reference at rest).
            desired_force: Desired external wrench, ``(2, dim)`` [N, N m]; None for zero.
            with_plan: Also return the predicted closed loop.
            force_acceleration: f_e, the acceleration ``(2, dim)`` [m/s^2, rad/s^2] the
                measured wrench causes at the hands (``Lambda^-1 F`` on a robot); None:
                ``force / mass`` (a plant whose inertia is the nominal mass).
            fail: A failure status to impose instead of solving (fault injection, e.g.
                ``SolveStatus.INJECTED_TIMEOUT``); the step then returns the fallback command.
            joints: The robot at the current state (:class:`ergotasks.control.JointTerms`),
                for constraints that need it (``MPCJointLimits``).

        Returns:
            :class:`ControlResult`.
        """
        t_start = time.perf_counter()
        p = self.params
        if callable(reference) and not isinstance(reference, ReferenceWindow):
            reference = reference(self.reference_times(t))
        inputs = (state, force, reference, desired_force, force_acceleration, joints)
        if self._w_fast is not None and fail is None:
            res = self._unconstrained_step(t, inputs, with_plan, t_start)
            if res is not None:
                return res
        self.stats.steps += 1
        self._pending = None
        self._last, u_star0 = self._vectors(*inputs)
        *_, lo, hi, blo, bhi, user = self._last
        n_u = self.layout.n_u

        # Closed-form paths: delta = 0 (the impedance law) and the clipped law (delta_0 on the
        # box, the rest 0) are the optima of relaxations (no bound / box only) of this QP;
        # if one satisfies every row it is the optimum of the QP itself.
        x = np.zeros(self.problem.n)
        off = self._off
        if fail is not None:
            if fail.ok:
                raise InputError(f"step(fail=...) needs a failure status, got {fail}")
            return self._finish(t, x, u_star0, fail, 0.0, 0, with_plan, lo, hi, t_start)
        if p.solver == "closed_form":
            return self._finish(
                t, x, u_star0, SolveStatus.SOLVED, 0.0, 0, with_plan, lo, hi, t_start
            )
        if p.fast_paths:
            gu, ulo, uhi = user
            if (
                np.all(lo <= 0.0)
                and np.all(hi >= 0.0)
                and np.all(blo <= 0.0)
                and np.all(bhi >= 0.0)
                and np.all(ulo <= _FAST_TOL)
                and np.all(uhi >= -_FAST_TOL)
            ):
                self.stats.unconstrained += 1
                return self._finish(
                    t, x, u_star0, SolveStatus.UNCONSTRAINED, 0.0, 0, with_plan, lo, hi, t_start
                )
            d0 = np.clip(0.0, blo, bhi)
            val = self._a0 @ d0 if lo.size else lo
            uval = gu @ d0
            if (
                np.all(val >= lo - _FAST_TOL)
                and np.all(val <= hi + _FAST_TOL)
                and np.all(uval >= ulo - _FAST_TOL)
                and np.all(uval <= uhi + _FAST_TOL)
            ):
                self.stats.saturated += 1
                x[off : off + n_u] = d0
                return self._finish(
                    t, x, u_star0, SolveStatus.SATURATED, 0.0, 0, with_plan, lo, hi, t_start
                )

        l_vec, u_vec = self._row_bounds(lo, hi)
        lb, ub = self.problem.lb.copy(), self.problem.ub.copy()
        lb[off : off + n_u] = blo
        ub[off : off + n_u] = bhi
        if self._n_user:
            c_mat, l_vec, u_vec = self._with_user_rows(self.solver.data["C"], l_vec, u_vec, user)
            res = self.solver.solve(C=c_mat, l=l_vec, u=u_vec, lb=lb, ub=ub)
        else:
            res = self.solver.solve(l=l_vec, u=u_vec, lb=lb, ub=ub)
        self.stats.qp_solves += 1
        self.stats.cold_retries += int(res.cold_retry)
        status = res.status
        # The budget is on the solver's own (thread CPU) time: wall time also counts the
        # time the process was preempted, which says nothing about the solution.
        if status.ok and not res.cpu_time_s < p.budget_s:
            status = SolveStatus.OVER_TIME
            self.stats.over_time += 1
        return self._finish(
            t, res.x, u_star0, status, res.solve_time_s, res.iterations, with_plan, lo, hi, t_start
        )

    def _vectors(self, state, force, reference, desired_force, force_acceleration, joints):
        """The step's vectors from its (validated) inputs: ``(x0, h, z, vel, lo, hi, blo, bhi,
        user)`` with h the summed task offsets ``(N, n_u)``, z the closed loop's known input,
        lo/hi the normalised row limits, blo/bhi the box on delta_0 and the user's rows."""
        n, n_u = self.horizon, self.layout.n_u
        x0 = self.layout.stack_state(state)
        vel, acc = self._reference(reference)
        wr = self._wrench(force, "force")
        f = wr if force_acceleration is None else self._acceleration(force_acceleration)
        fd = self._wrench(desired_force, "desired_force")
        a_ref = acc.reshape(n, n_u)
        ctx = TaskContext(
            a_ref,
            np.broadcast_to(f, (n, n_u)),
            np.broadcast_to(fd, (n, n_u)),
            np.broadcast_to(wr, (n, n_u)),
        )
        h = self._offset(ctx)
        u_star0 = h[0] - self.gain @ x0
        z = h + f - a_ref  # the closed loop's known input besides delta
        rows = self._rows
        if rows.index.size:
            if np.max(np.abs(z - z[0])) <= 1e-12 * (1.0 + np.max(np.abs(z[0]))):
                c0 = self._psi_x_r @ x0 + self._psi_z_r_sum @ z[0]
            else:
                c0 = self._psi_x_r @ x0 + self._psi_z_r @ z.reshape(-1)
            c0 = c0 + np.where(self._is_u, h.reshape(-1)[self._h_index], 0.0)
            vflat = vel[1:].reshape(-1)
            vr = np.where(rows.vref >= 0, vflat[np.maximum(rows.vref, 0)], 0.0)
            # row value (physical) = c0 + M delta must lie in [-lim - vr, lim - vr]
            hi = (rows.limit - vr - c0) / rows.limit
            lo = (-rows.limit - vr - c0) / rows.limit
        else:
            hi = lo = np.zeros(0)
        with np.errstate(invalid="ignore"):
            blo = np.where(self._box_finite, (-self._ulim - u_star0) / self._uscale, -np.inf)
            bhi = np.where(self._box_finite, (self._ulim - u_star0) / self._uscale, np.inf)
        user = self._user_rows(x0, f - a_ref[0], u_star0, joints)
        return (x0, h, z, vel, lo, hi, blo, bhi, user), u_star0

    def _last_vectors(self, caller: str) -> tuple:
        """The last step's vectors; after an unconstrained step computed now from its input
        vector v (a copy, so later changes to the caller's arrays do not enter)."""
        if self._last is None:
            if self._pending is None:
                raise InputError(f"{caller} needs a previous step()")
            n, m, n_x, n_u = self.horizon, self.params.dim, self.layout.n_x, self.layout.n_u
            parts = np.split(self._pending[:-1], np.cumsum([n_x, n_u, n_u, n_u, n * n_u]))
            x, wrench, fd, fe, acc, vel = parts
            arm = (2, m)
            # v_ref,0 enters no row (v holds v_ref,1..N): zero here
            vel = np.concatenate([np.zeros(n_u), vel]).reshape(n + 1, *arm)
            window = ReferenceWindow(vel, acc.reshape(n, *arm))
            args = (x.reshape(2, 2 * m), wrench.reshape(arm), window, fd.reshape(arm))
            self._last = self._vectors(*args, fe.reshape(arm), None)[0]
        return self._last

    def _build_fast_check(self) -> None:
        """The unconstrained step as one product ``y = W v`` (module docstring, Finding).

        With every task's offset affine in the context (:meth:`MPCTask.offset_coefficients`),
        the impedance law u*_0, the predicted rows at delta = 0 (each plus its reference
        velocity, divided by its limit) and u*_0 / input_limit are linear in the inputs
        ``v = [X0, F, F_d, f_e, a_ref,0..N-1, v_ref,1..N, 1]``, so ``W`` is composed here once.
        delta = 0 is the QP's optimum when every scaled row lies in [-1, 1]. Only the columns
        of the inputs W uses are kept (``self._w_cols``: most reference samples enter no row).
        ``self._w_fast`` is None when a task has a general offset, with user constraints, with
        ``fast_paths=False`` or the closed-form solver.
        """
        p, lay = self.params, self.layout
        n, n_u, n_x = self.horizon, lay.n_u, lay.n_x
        self._w_fast = None
        if not p.fast_paths or p.solver == "closed_form" or self._n_user or self._servo is None:
            return
        ca, cf, cd, cw, c1 = self._offset_coef
        inv_m = self._inv_mass
        # column blocks of v
        sizes = [n_x, n_u, n_u, n_u, n * n_u, n * n_u, 1]
        edges = np.concatenate([[0], np.cumsum(sizes)])
        cols = {
            k: slice(int(a), int(b))
            for k, a, b in zip(
                ("x", "F", "Fd", "fe", "a", "v", "1"), edges[:-1], edges[1:], strict=True
            )
        }
        nv = int(edges[-1])

        def block(k: str, mat: np.ndarray) -> np.ndarray:
            out = np.zeros((mat.shape[0], nv))
            out[:, cols[k]] = mat
            return out

        tile = lambda d: np.tile(np.diag(d), (n, 1))  # noqa: E731  (N n_u, n_u)
        # h (N n_u) = Ca a + Cf f_e + Cd F_d / m + Cw F / m + c; z = h + f_e - a
        dh = (
            block("a", np.kron(np.eye(n), np.diag(ca)))
            + block("fe", tile(cf))
            + block("Fd", tile(cd * inv_m))
            + block("F", tile(cw * inv_m))
            + block("1", np.tile(c1, n)[:, None])
        )
        dz = dh + block("fe", tile(np.ones(n_u))) - block("a", np.eye(n * n_u))
        u0 = dh[:n_u] - block("x", self.gain)
        rows = self._rows
        sel_u = np.zeros((rows.index.size, n * n_u))
        sel_u[np.flatnonzero(self._is_u), self._h_index[self._is_u]] = 1.0
        sel_v = np.zeros((rows.index.size, n * n_u))
        has_v = rows.vref >= 0
        sel_v[np.flatnonzero(has_v), rows.vref[has_v]] = 1.0
        val = (
            self._psi_x_r @ block("x", np.eye(n_x))
            + self._psi_z_r @ dz
            + sel_u @ dh
            + block("v", sel_v)
        ) / rows.limit[:, None]
        box = u0[self._box_finite] / self._ulim[self._box_finite, None]
        w = np.vstack([u0, val, box])
        self._w_cols = np.flatnonzero(np.any(w != 0.0, axis=0))  # the inputs W uses
        self._w_fast = np.ascontiguousarray(w[:, self._w_cols])
        self._n_check = val.shape[0] + box.shape[0]
        self._zeros_arm = np.zeros((2, p.dim))
        self._inv_mass_arm = self._inv_mass.reshape(2, p.dim)
        self._one = np.ones(1)
        self._no_bounds = np.zeros((2, p.dim), dtype=np.int8)
        self._no_bounds.flags.writeable = False
        self._zero_plan = np.zeros(n * n_u)
        self._zero_plan.flags.writeable = False

    def _unconstrained_step(self, t, inputs, with_plan, t_start) -> ControlResult | None:
        """The step when delta = 0 is feasible (status UNCONSTRAINED), from one product
        (:meth:`_build_fast_check`); None when a bound binds or an input is malformed (the
        full step then solves the QP or raises the input error)."""
        state, force, reference, desired_force, force_acceleration, _ = inputs
        n, m = self.horizon, self.params.dim
        arm = (2, m)
        x = np.asarray(state, dtype=float)
        if x.shape != (2, 2 * m):
            return None
        if reference is None:
            vel = acc = None
        else:
            vel = np.asarray(reference.velocity, dtype=float)
            acc = np.asarray(reference.acceleration, dtype=float)
            if vel.shape != (n + 1, *arm) or acc.ndim != 3 or acc.shape[0] < n:
                return None
            if acc.shape[1:] != arm:
                return None
            vel, acc = vel[1:], acc[:n]
        zeros = self._zeros_arm
        wrench = zeros if force is None else np.asarray(force, dtype=float)
        fd = zeros if desired_force is None else np.asarray(desired_force, dtype=float)
        fe = zeros if force_acceleration is None else np.asarray(force_acceleration, dtype=float)
        if wrench.shape != arm or fd.shape != arm or fe.shape != arm:
            return None
        if force_acceleration is None and force is not None:
            fe = wrench * self._inv_mass_arm
        if acc is None:
            acc = vel = np.zeros(n * 2 * m)
        v = np.concatenate(
            (x.ravel(), wrench.ravel(), fd.ravel(), fe.ravel(), acc.ravel(), vel.ravel(), self._one)
        )
        # v . v is finite iff every input is (short of |v| > 1e154, which takes the full step)
        if not math.isfinite(v.dot(v)):
            return None
        y = self._w_fast @ v.take(self._w_cols)
        n_u = 2 * m
        if self._n_check and not abs(y[n_u:]).max() <= 1.0:
            return None
        self.stats.steps += 1
        self.stats.unconstrained += 1
        u_star0 = y[:n_u].reshape(arm)
        self._pending = v
        self._last = None
        self.last_solution = np.zeros(self.problem.n)
        self._plan = (t, self._zero_plan)
        active = ActiveBounds(self._no_bounds, 0, 0, 0, 0.0, 0)
        plan = self.predict() if with_plan else None
        step_time = time.perf_counter() - t_start
        status = SolveStatus.UNCONSTRAINED
        self.log.append(StepRecord(t, status, 0.0, 0, False, step_time * 1e6))
        return ControlResult(
            u_star0.copy(), status, 0.0, 0, active, False, u_star0, plan, step_time, ""
        )

    def _user_rows(
        self, x0: np.ndarray, drift: np.ndarray, u_star0: np.ndarray, joints
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The user's constraints in the QP's first-block variables: ``lo <= G d <= hi`` with
        u_0 = u*_0 + input_limit * d, each row scaled to unit norm (rows the command cannot
        move are dropped: their bounds become infinite)."""
        n_u = self.layout.n_u
        if not self._n_user:
            return np.zeros((0, n_u)), np.zeros(0), np.zeros(0)
        ctx = ConstraintContext(x0, drift, self.layout, self.params.dt, joints)
        gs, los, his = [], [], []
        for c in self.constraints:
            g, lo, hi = c.rows(ctx)
            g = np.asarray(g, dtype=float)
            lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
            k = int(c.n_rows)
            if g.shape != (k, n_u) or lo.shape != (k,) or hi.shape != (k,):
                raise InputError(
                    f"constraint {c.name!r}.rows() returned G {g.shape}, lo {lo.shape}, "
                    f"hi {hi.shape}; expected ({k}, {n_u}), ({k},), ({k},)"
                )
            if not (np.all(np.isfinite(g)) and not np.any(np.isnan(lo) | np.isnan(hi))):
                raise InputError(f"constraint {c.name!r}.rows() returned non-finite values")
            gs.append(g)
            los.append(lo)
            his.append(hi)
        g = np.vstack(gs)
        gu0 = g @ u_star0
        g = g * self._uscale
        norm = np.linalg.norm(g, axis=1)
        movable = norm > 1e-12 * (1.0 + np.abs(gu0))
        scale = np.where(movable, norm, 1.0)
        with np.errstate(invalid="ignore"):
            lo = np.where(movable, (np.concatenate(los) - gu0) / scale, -np.inf)
            hi = np.where(movable, (np.concatenate(his) - gu0) / scale, np.inf)
        return g / scale[:, None], lo, hi

    def _with_user_rows(self, c_mat, l_vec, u_vec, user):
        """The QP's rows with the user's constraint rows of this step (see _build_qp)."""
        g, lo, hi = user
        c_mat = np.array(c_mat)
        off, n_u, r0, k = self._off, self.layout.n_u, self._c_fixed, self._n_user
        if self._soft:
            c_mat[r0 : r0 + k, off : off + n_u] = g
            c_mat[r0 + k :, off : off + n_u] = -g
            return (
                c_mat,
                np.concatenate([l_vec, np.full(2 * k, -np.inf)]),
                np.concatenate([u_vec, hi, -lo]),
            )
        c_mat[r0:, off : off + n_u] = g
        return c_mat, np.concatenate([l_vec, lo]), np.concatenate([u_vec, hi])

    def _row_bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row bounds of the QP from the normalised limits lo <= a delta <= hi."""
        if self._soft:
            r = lo.size
            upper = np.concatenate([hi, -lo]) / self._row_norm
            return np.full(2 * r, -np.inf), upper
        return lo / self._row_norm, hi / self._row_norm

    def _finish(
        self, t, x, u_star0, status, solve_time, iters, with_plan, lo, hi, t_start
    ) -> ControlResult:
        p, m, n_u, off = self.params, self.params.dim, self.layout.n_u, self._off
        self.last_solution = x
        fallback = not status.ok
        source = ""
        if fallback:
            self.stats.fallbacks += 1
            self.stats.fallback_causes[status.value] = (
                self.stats.fallback_causes.get(status.value, 0) + 1
            )
            u, source = self._fallback_command(t, u_star0)
            self.stats.fallback_commands[source] = self.stats.fallback_commands.get(source, 0) + 1
        elif p.solver == "closed_form":
            u = u_star0.copy()
            self._plan = None
        else:
            delta0 = x[off : off + n_u] * self._uscale
            u = np.clip(u_star0 + delta0, -self._ulim, self._ulim)
            # the correction over the horizon, for a later fallback (shifted plan)
            self._plan = (t, self._t_blk_steps @ x[off:])
        # active bounds
        tol_u = _ACTIVE_TOL * self._uscale
        now = np.zeros(n_u, dtype=np.int8)
        if not fallback:
            now[u >= self._ulim - tol_u] = 1
            now[u <= -self._ulim + tol_u] = -1
        counts = [0, 0, 0]
        eps = float(x[0]) if (self._soft and not fallback) else 0.0
        if lo.size and not fallback:
            val = self._a @ x[off:]
            act = (val >= hi + eps - _ACTIVE_TOL) | (val <= lo - eps + _ACTIVE_TOL)
            counts = np.bincount(self._rows.group[act], minlength=3).tolist()
        n_con = 0
        if self._n_user and not fallback and self._last is not None:
            g, ulo, uhi = self._last[-1]
            val = g @ x[off : off + n_u]
            n_con = int(np.sum((val >= uhi + eps - _ACTIVE_TOL) | (val <= ulo - eps + _ACTIVE_TOL)))
        active = ActiveBounds(
            now.reshape(2, m), counts[0], counts[1], counts[2], max(eps, 0.0), n_con
        )
        plan = self.predict(x) if with_plan else None
        step_time = time.perf_counter() - t_start
        self.log.append(StepRecord(t, status, solve_time * 1e6, iters, fallback, step_time * 1e6))
        return ControlResult(
            u.reshape(2, m),
            status,
            solve_time,
            iters,
            active,
            fallback,
            u_star0.reshape(2, m),
            plan,
            step_time,
            source,
        )

    def _fallback_command(self, t: float, u_star0: np.ndarray) -> tuple[np.ndarray, str]:
        """The best command without a solution (module docstring, Faults).

        ``"shifted_plan"``: the impedance law at the current state plus the last solution's
        correction delta for the step that is now current, ``k = round((t - t_plan) / dt)``,
        while 0 < k < N; ``"clipped_law"``: the impedance law clipped to the input box.
        """
        if self._plan is not None:
            t_plan, deltas = self._plan
            k = int(round((t - t_plan) / self.params.dt))
            if 0 < k < self.horizon:
                du = deltas[k * self.layout.n_u : (k + 1) * self.layout.n_u]
                return np.clip(u_star0 + du, -self._ulim, self._ulim), "shifted_plan"
        return np.clip(u_star0, -self._ulim, self._ulim), "clipped_law"

    def predict(self, x: np.ndarray | None = None) -> Prediction:
        """Predicted closed loop of the last step for QP variables ``x`` (default 0).

        Returns:
            :class:`Prediction` with inputs ``(N, 2, dim)`` and states ``(N + 1, 2, 2 dim)``.
        """
        x0, h, z, *_ = self._last_vectors("predict()")
        n, n_x, m = self.horizon, self.layout.n_x, self.params.dim
        xv = np.zeros(self.problem.n) if x is None else np.asarray(x, float)
        y = self._psi_x @ x0 + self._psi_z @ z.reshape(-1) + self._m @ xv[self._off :]
        y[n * n_x :] += h.reshape(-1)
        states = np.vstack([x0[None], y[: n * n_x].reshape(n, n_x)])
        return Prediction(y[n * n_x :].reshape(n, 2, m), states.reshape(n + 1, 2, 2 * m))

    def last_problem(self) -> QPProblem:
        """The QP of the last step (solved or skipped), in the solver's variables.

        Variables ``[eps (soft mode only), delta_hat]``, delta = input_limit * delta_hat per
        component; for cross-checking back ends on the same problem.
        """
        *_, lo, hi, blo, bhi, user = self._last_vectors("last_problem()")
        l_vec, u_vec = self._row_bounds(lo, hi)
        lb, ub = self.problem.lb.copy(), self.problem.ub.copy()
        lb[self._off : self._off + self.layout.n_u] = blo
        ub[self._off : self._off + self.layout.n_u] = bhi
        if self._n_user:
            c_mat, l_vec, u_vec = self._with_user_rows(self.problem.C, l_vec, u_vec, user)
            return self.problem.replaced(C=c_mat, l=l_vec, u=u_vec, lb=lb, ub=ub)
        return self.problem.replaced(l=l_vec, u=u_vec, lb=lb, ub=ub)

    def command_from_solution(self, x: np.ndarray) -> np.ndarray:
        """u_0 per arm ``(2, dim)`` for QP variables ``x`` of :meth:`last_problem`."""
        x0, h, *_ = self._last_vectors("command_from_solution()")
        u0 = (
            h[0]
            - self.gain @ x0
            + np.asarray(x)[self._off : self._off + self.layout.n_u] * self._uscale
        )
        return u0.reshape(2, self.params.dim)
