"""Dense QP back ends for the MPIC, built once and updated every control step.

Every back end solves the same problem::

    min_x  1/2 x^T H x + g^T x
    s.t.   l <= C x <= u          (general rows)
           lb <= x <= ub          (box on the variables; +-inf where there is none)

The matrices H and C are fixed when the solver is built (the MPIC's condensed matrices do not
change from step to step); only g, l, u, lb and ub are updated. A solver keeps its workspace
and warm-starts from its previous result. Back ends, registered in :data:`SOLVERS`:

``"proxsuite"``
    ProxSuite 0.8.0 dense ProxQP (Bambade et al., "PROX-QP: Yet another Quadratic Programming
    Solver for Robotics and beyond", RSS 2022). Measured pitfalls handled here
    (``shared/design/mpic.md``): the initial guess WARM_START_WITH_PREVIOUS_RESULT is set before
    ``init()`` (setting it between ``init()`` and the first ``solve()`` crashed 0.8.0); the
    duality-gap check is on (warm starts without it stopped at wrong solutions); the proximal
    parameters mu_in, mu_eq are reset on every update (warm starts otherwise carried tiny
    penalties into runs of thousands of iterations); a reported infeasibility or iteration
    limit is re-solved once from a cold start, on a second workspace with tight
    ``eps_primal_inf``/``eps_dual_inf`` (after a step change of the bounds warm starts
    reported false primal infeasibility).
``"daqp"``
    DAQP 0.11.0 dual active-set solver (Arnström, Bemporad, Axehill, "A dual active-set solver
    for embedded quadratic programming using recursive LDL^T updates", IEEE TAC 2022), through
    its reusable ``daqp.Model`` workspace; warm-started from the previous working set.
``"closed_form"``
    The unconstrained minimiser x = -H^-1 g (ignores every bound; a reference and a lower
    bound on run time).

Each solve returns a :class:`QPResult` and appends a :class:`SolveRecord` (solve time in
microseconds, status, iterations) to the solver's ``records``.
"""

from __future__ import annotations

import enum
import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ergotasks.exceptions import InputError, MissingDependencyError

__all__ = [
    "SOLVERS",
    "ClosedFormSolver",
    "DaqpSolver",
    "ProxsuiteSolver",
    "QPProblem",
    "QPResult",
    "QPSettings",
    "QPSolver",
    "SolveRecord",
    "SolveStatus",
    "WorkingSetSolver",
    "make_solver",
]

# Finite stand-in for an absent bound where a back end needs one.
_BIG = 1e20
_PX_BACKENDS = {"primal_dual": "PrimalDualLDLT", "primal": "PrimalLDLT", "automatic": "Automatic"}


class SolveStatus(enum.Enum):
    """Outcome of one QP solve or of one MPIC step.

    ``SOLVED``, ``UNCONSTRAINED`` (no bound binds) and ``SATURATED`` (only the box on the
    current command binds; both skip the QP, see :mod:`ergotasks.control.mpic`) are successes;
    every other value is a failure after which the MPIC returns a fallback command.
    """

    SOLVED = "solved"
    UNCONSTRAINED = "unconstrained"
    SATURATED = "saturated"
    MAX_ITER_REACHED = "max_iter_reached"
    PRIMAL_INFEASIBLE = "primal_infeasible"
    DUAL_INFEASIBLE = "dual_infeasible"
    NUMERICAL_ERROR = "numerical_error"
    OVER_TIME = "over_time"
    INJECTED_TIMEOUT = "injected_timeout"

    @property
    def ok(self) -> bool:
        """True for a usable solution."""
        return self in (SolveStatus.SOLVED, SolveStatus.UNCONSTRAINED, SolveStatus.SATURATED)


@dataclass(frozen=True)
class QPProblem:
    """One QP: ``min 1/2 x^T H x + g^T x  s.t.  l <= C x <= u,  lb <= x <= ub``.

    Attributes:
        H: Hessian, shape ``(n, n)``, symmetric positive definite.
        g: Linear cost, shape ``(n,)``.
        C: Constraint rows, shape ``(m, n)`` (``m`` may be 0).
        l, u: Row bounds, shape ``(m,)``, ``-inf``/``inf`` allowed.
        lb, ub: Variable bounds, shape ``(n,)``, ``-inf``/``inf`` allowed.
    """

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray  # noqa: E741
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    def __post_init__(self) -> None:
        n = self.H.shape[0]
        m = self.C.shape[0]
        shapes = {
            "H": (self.H.shape, (n, n)),
            "g": (self.g.shape, (n,)),
            "C": (self.C.shape, (m, n)),
            "l": (self.l.shape, (m,)),
            "u": (self.u.shape, (m,)),
            "lb": (self.lb.shape, (n,)),
            "ub": (self.ub.shape, (n,)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise InputError(f"QPProblem.{name} has shape {got}, expected {want}")

    @property
    def n(self) -> int:
        """Number of variables."""
        return self.H.shape[0]

    @property
    def m(self) -> int:
        """Number of general constraint rows."""
        return self.C.shape[0]

    @property
    def diagonal(self) -> bool:
        """True when H is diagonal (ProxSuite then uses its diagonal Hessian type)."""
        return bool(np.count_nonzero(self.H - np.diag(np.diag(self.H))) == 0)

    def replaced(self, **changes) -> QPProblem:
        """A copy with some of ``g, C, l, u, lb, ub`` replaced (H and the rest are shared)."""
        data = {k: getattr(self, k) for k in ("H", "g", "C", "l", "u", "lb", "ub")}
        for k, v in changes.items():
            data[k] = np.asarray(v, dtype=float)
        return QPProblem(**data)

    def violation(self, x: np.ndarray) -> float:
        """Largest bound violation of ``x`` over rows and box, >= 0."""
        cx = self.C @ x
        parts = [0.0]
        if self.m:
            parts += [float(np.max(self.l - cx)), float(np.max(cx - self.u))]
        parts += [float(np.max(self.lb - x)), float(np.max(x - self.ub))]
        return max(parts)

    def objective(self, x: np.ndarray) -> float:
        """1/2 x^T H x + g^T x."""
        return float(0.5 * x @ self.H @ x + self.g @ x)


@dataclass(frozen=True)
class QPSettings:
    """Solver settings shared by the back ends.

    Attributes:
        eps_abs: Absolute primal/dual residual tolerance (ProxSuite ``eps_abs``, DAQP
            ``primal_tol``).
        max_iter: Iteration limit (ProxSuite ``max_iter``, DAQP ``iter_limit``). An iteration
            limit of 1 is a deterministic way to make constrained solves fail in tests.
        eps_infeasible: ProxSuite ``eps_primal_inf``/``eps_dual_inf`` of the cold re-solve.
        duality_gap: ProxSuite ``eps_duality_gap_abs`` (the gap check is always on).
        cold_retry: Re-solve a failed warm-started ProxSuite solve once from a cold start.
        reset_mu: ``"always"``: reset ProxSuite's mu_in/mu_eq to their defaults on every
            update; ``"adaptive"``: only after a failed solve or one that took more than
            ``mu_reset_iter`` iterations; ``"never"``.
        mu_reset_iter: Iteration count that triggers an adaptive mu reset.
        warm_max_iter: Iteration limit of ProxSuite's warm-started solve (``None``: max_iter);
            hitting it triggers the cold re-solve. Measured: warm solves take 4-7 iterations
            but now and then over 100, where a cold solve takes 15-27.
        proxsuite_backend: ProxSuite dense back end: ``"primal_dual"`` (PrimalDualLDLT),
            ``"primal"`` (PrimalLDLT) or ``"automatic"``.
        working_set: Slots of the working-set (row generation) wrapper, see
            :class:`WorkingSetSolver`; ``None`` or a value >= the number of rows passes all
            rows to the back end.
        working_set_margin: Rows whose slack at the warm start is below this (rows of unit
            norm, so in units of the variables) enter the working set up front.
        working_set_passes: Most solves per call of the working-set wrapper.
        active_set: ProxSuite back end: certify solutions through the KKT system of a guessed
            active set (:class:`ActiveSetKKT`): first the previous solution's active set
            (no ProxSuite iteration when it is still optimal), then the active set of a
            ProxSuite solve at ``active_set_eps``; ProxSuite at ``eps_abs`` and
            ``duality_gap`` only when neither is certified.
        active_set_eps: ProxSuite ``eps_abs`` of the solve whose active set is certified.
        active_set_tol: Multipliers with ``|z|`` above this count as active.
        active_set_changes: Changes of the active set that :meth:`ActiveSetKKT.search` may
            try from the previous solution's before ProxSuite is called (0: certify the
            previous active set only).
        kkt_tol: Tolerance of the certificate (:class:`ActiveSetKKT`): primal violation
            ``<= kkt_tol`` (absolute, rows of unit norm), wrong-signed multipliers
            ``>= -kkt_tol (1 + |y|_inf)``.
        mu_in: ProxSuite mu_in (and mu_eq) set on a reset (``None``: ProxSuite's defaults,
            mu_in 0.1, mu_eq 1e-3). Measured on the MPIC's QPs: 1e-3 takes 4 iterations at
            ``eps_abs`` 1e-9 where the defaults take 6-10.
    """

    eps_abs: float = 1e-7
    max_iter: int = 1000
    eps_infeasible: float = 1e-10
    duality_gap: float = 1e-10
    cold_retry: bool = True
    reset_mu: str = "adaptive"
    mu_reset_iter: int = 30
    warm_max_iter: int | None = 40
    proxsuite_backend: str = "primal_dual"
    working_set: int | None = None
    working_set_margin: float = 0.05
    working_set_passes: int = 6
    active_set: bool = True
    active_set_eps: float = 1e-5
    active_set_tol: float = 1e-8
    kkt_tol: float = 1e-10
    mu_in: float | None = 1e-3
    active_set_changes: int = 8

    def __post_init__(self) -> None:
        if not (self.eps_abs > 0 and self.eps_infeasible > 0 and self.duality_gap > 0):
            raise InputError(
                f"QPSettings tolerances must be > 0, got eps_abs={self.eps_abs}, "
                f"eps_infeasible={self.eps_infeasible}, duality_gap={self.duality_gap}"
            )
        if int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise InputError(f"QPSettings.max_iter must be an integer >= 1, got {self.max_iter}")
        if self.reset_mu not in ("always", "adaptive", "never"):
            raise InputError(
                f"QPSettings.reset_mu={self.reset_mu!r}; valid: 'always', 'adaptive', 'never'"
            )
        if self.proxsuite_backend not in _PX_BACKENDS:
            raise InputError(
                f"QPSettings.proxsuite_backend={self.proxsuite_backend!r}; "
                f"valid: {sorted(_PX_BACKENDS)}"
            )
        if self.warm_max_iter is not None and self.warm_max_iter < 1:
            raise InputError(f"QPSettings.warm_max_iter must be >= 1, got {self.warm_max_iter}")
        if self.working_set is not None and self.working_set < 1:
            raise InputError(f"QPSettings.working_set must be >= 1 or None, got {self.working_set}")
        if self.working_set_passes < 1 or not self.working_set_margin >= 0:
            raise InputError("QPSettings.working_set_passes must be >= 1, margin >= 0")
        if int(self.active_set_changes) != self.active_set_changes or self.active_set_changes < 0:
            raise InputError(
                f"QPSettings.active_set_changes must be an integer >= 0, got "
                f"{self.active_set_changes}"
            )
        mu = 1.0 if self.mu_in is None else self.mu_in
        tols = (self.active_set_eps, self.active_set_tol, self.kkt_tol, mu)
        if not all(t > 0 and math.isfinite(t) for t in tols):
            raise InputError(
                "QPSettings.active_set_eps, active_set_tol, kkt_tol and mu_in must be > 0, got "
                f"{self.active_set_eps}, {self.active_set_tol}, {self.kkt_tol}, {self.mu_in}"
            )


class QPResult(NamedTuple):
    """Result of one solve.

    Attributes:
        x: Primal solution, shape ``(n,)`` (the last iterate when the status is a failure).
        status: :class:`SolveStatus`.
        iterations: Solver iterations (ProxSuite: inner iterations; summed over retries and
            working-set passes).
        solve_time_s: Wall time of update + solve (+ retry) measured here [s].
        cold_retry: True when a cold re-solve was needed.
        passes: Solves of the working-set wrapper (1 without it).
        cpu_time_s: CPU time of this thread over the same span [s]; unlike the wall time it
            excludes time the process was preempted by others.
        warm_active_set: True when the previous solution's active set, or one reached from it
            by the active-set search, was certified optimal (ProxSuite was not called;
            ``iterations`` is the number of active-set changes).
    """

    x: np.ndarray
    status: SolveStatus
    iterations: int
    solve_time_s: float
    cold_retry: bool = False
    passes: int = 1
    cpu_time_s: float = 0.0
    warm_active_set: bool = False


class SolveRecord(NamedTuple):
    """Per-solve log entry: wall solve time [us], status, iterations, cold retry, passes,
    thread CPU time [us], warm active set certified."""

    solve_time_us: float
    status: SolveStatus
    iterations: int
    cold_retry: bool
    passes: int
    cpu_time_us: float = 0.0
    warm_active_set: bool = False


_FIELDS = ("g", "C", "l", "u", "lb", "ub")


class QPSolver(ABC):
    """A QP solver built once for a structure and updated with new data each step.

    The problem data live in ``self.data`` (arrays ``H, g, C, l, u, lb, ub``); :meth:`solve`
    replaces the given ones after a shape check (no copy, no :class:`QPProblem` validation
    per call). ``C`` may change its number of rows (then ``l`` and ``u`` must come with it);
    the back end then rebuilds its workspace (:meth:`_resize`).
    """

    name = "abstract"

    def __init__(self, problem: QPProblem, settings: QPSettings | None = None) -> None:
        self.settings = settings or QPSettings()
        self.data = {k: getattr(problem, k) for k in ("H", *_FIELDS)}
        self.n, self.m = problem.n, problem.m
        self.diagonal = problem.diagonal
        self.records: list[SolveRecord] = []

    @property
    def problem(self) -> QPProblem:
        """The current problem (a validated copy of ``self.data``)."""
        return QPProblem(**self.data)

    def _take(self, changes: dict) -> frozenset:
        """Store the updated arrays after a shape check; returns the changed names.

        Nothing is stored when a check fails.
        """
        d, n = self.data, self.n
        new = {}
        for k, v in changes.items():
            if k not in _FIELDS:
                raise InputError(f"cannot update {k!r}; valid: {list(_FIELDS)}")
            new[k] = v if type(v) is np.ndarray and v.dtype == np.float64 else np.asarray(v, float)
        m = new["C"].shape[0] if "C" in new else self.m
        if m != self.m and not ("l" in new and "u" in new):
            raise InputError(f"C now has {m} rows (was {self.m}): pass l and u with it")
        want = {"g": (n,), "C": (m, n), "l": (m,), "u": (m,), "lb": (n,), "ub": (n,)}
        for k, v in new.items():
            if v.shape != want[k]:
                raise InputError(f"QP update {k} has shape {v.shape}, expected {want[k]}")
        d.update(new)
        if m != self.m:
            self.m = m
            self._resize()
        return frozenset(new)

    def solve(self, **changes) -> QPResult:
        """Update some of ``g, C, l, u, lb, ub`` (keywords; others keep their value), solve.

        Returns:
            :class:`QPResult`; its ``solve_time_s`` covers the update and the solve.
        """
        c0 = time.thread_time()
        t0 = time.perf_counter()
        x, status, iters, retried, passes, warm = self._solve(self._take(changes))
        elapsed = time.perf_counter() - t0
        cpu = time.thread_time() - c0
        if status.ok and not warm and not np.isfinite(x).all():  # a certified x is finite
            status = SolveStatus.NUMERICAL_ERROR
        rec = SolveRecord(elapsed * 1e6, status, iters, retried, passes, cpu * 1e6, warm)
        self.records.append(rec)
        return QPResult(x, status, iters, elapsed, retried, passes, cpu, warm)

    def _resize(self) -> None:  # noqa: B027 - a hook, most back ends need nothing
        """Rebuild what depends on the number of rows (called after ``self.m`` changed)."""

    @abstractmethod
    def _solve(self, changed: frozenset) -> tuple[np.ndarray, SolveStatus, int, bool, int, bool]:
        """Back-end update + solve: (x, status, iterations, cold_retry, passes, warm_as)."""


def _finite(v: np.ndarray) -> np.ndarray:
    return np.clip(v, -_BIG, _BIG)


class ActiveSetKKT:
    """Optimality certificate of a guessed active set (an exact "polish" of an approximate
    solution, as in OSQP's solution polishing, Stellato et al. 2020, sec. 4.2), and a short
    active-set search from a guess.

    The rows ``F = [C; I]`` (general rows, then the box) with bounds ``lo = [l; lb]``,
    ``hi = [u; ub]`` are written one-sided, ``D x >= d`` with ``D = [F; -F]``,
    ``d = [lo; -hi]`` (index i < r: row i at its lower bound, r + i: at its upper bound; r
    rows). For an active set ``a`` of those, the equality-constrained QP gives::

        (D_a H^-1 D_a^T) lam = d_a - D_a x_u,   x = x_u + H^-1 D_a^T lam,   x_u = -H^-1 g

    which satisfies stationarity ``H x + g - D_a^T lam = 0`` by construction; the solve is
    accepted when ``|D_a x - d_a| <= tol`` (the active rows hold; a singular or badly
    conditioned system fails this test). x is *the* optimum (KKT conditions; H is positive
    definite) when, with ``tol = kkt_tol``, it is primal feasible, ``D x >= d - tol``
    (absolute: rows of unit norm, as the MPIC's), and dual feasible,
    ``lam >= -tol (1 + |lam|_inf)`` (free where ``lo == hi``). In ProxSuite's convention
    (z > 0 at an upper bound) z = lam at upper bounds and -lam at lower ones. The system of the
    last active set is kept (H and C are fixed between updates), so certifying the same set
    again costs a few vector operations (few numpy calls: each costs 1-5 us here).

    Public active sets are ``(act, upper)``: row indices into ``[C; I]`` and their sides.
    """

    def __init__(self, solver: QPSolver) -> None:
        from scipy.linalg import lapack

        self._posv = lapack.dposv
        self._s = solver
        h = solver.data["H"]
        self._diag = solver.diagonal
        self._hinv = 1.0 / np.diag(h) if self._diag else np.linalg.inv(h)
        self._key = None
        self.refresh(frozenset(("g", "C")))

    def refresh(self, changed: frozenset) -> None:
        """Recompute what depends on ``C`` and ``g`` if they are in ``changed``."""
        d, n = self._s.data, self._s.n
        if "C" in changed:
            f = np.vstack([d["C"], np.eye(n)])
            self._r = f.shape[0]
            self._f = f
            dm = np.vstack([f, -f])  # D
            dh = dm * self._hinv if self._diag else dm @ self._hinv  # D H^-1
            self._ddh = np.hstack([dm, dh])  # one gather gives both of an active set
            self._key = None
        if "g" in changed:
            g = d["g"]
            self._xu = -(self._hinv * g) if self._diag else -(self._hinv @ g)
        if changed & {"g", "C"}:
            fxu = self._f @ self._xu
            self._dxu = np.concatenate((fxu, -fxu))

    def _rhs(self) -> tuple[np.ndarray, np.ndarray]:
        """``d`` and ``d - D x_u``."""
        dat = self._s.data
        d = np.concatenate((dat["l"], dat["lb"], -dat["u"], -dat["ub"]))
        return d, d - self._dxu

    def _point(self, a: np.ndarray, d: np.ndarray, rhs: np.ndarray):
        """KKT point of the one-sided active set ``a``: ``(x, lam, slack)`` with
        slack = D x - d; None when the active rows do not hold at it (dependent rows, an
        infinite active bound)."""
        if not a.size:
            return self._xu, self._xu[:0], self._dxu - d
        if self._key is None or self._key[0] is not a:
            ddh = self._ddh[a]
            n = self._s.n
            dha = ddh[:, n:]
            self._key = (a, dha, dha @ ddh[:, :n].T)
        _, dha, s = self._key
        _, lam, info = self._posv(s, rhs[a], lower=False)
        if info != 0:
            return None
        x = self._xu + lam @ dha
        fx = self._f @ x  # D x = [F x; -F x]: half the product (BLAS threads start later)
        slack = np.concatenate((fx, -fx)) - d
        if not abs(slack[a]).max() <= self._s.settings.kkt_tol:
            return None
        return x, lam, slack

    def _one_sided(self, act: np.ndarray, upper: np.ndarray) -> np.ndarray:
        return np.asarray(act, dtype=int) + self._r * np.asarray(upper, dtype=bool)

    def certify(self, act: np.ndarray, upper: np.ndarray) -> np.ndarray | None:
        """The optimum x if the active set ``act`` (indices into ``[C; I]``, sides
        ``upper``) is optimal for the current data (after :meth:`refresh`), else ``None``."""
        found = self.search(act, upper, 0)
        return None if found is None else found[0]

    def search(self, act: np.ndarray, upper: np.ndarray, max_changes: int):
        """:meth:`search_one_sided` on ``(act, upper)``.

        Returns:
            ``(x, act, upper, changes)`` or None.
        """
        found = self.search_one_sided(self._one_sided(act, upper), max_changes)
        if found is None:
            return None
        x, a, changes = found
        return x, a % self._r, a >= self._r, changes

    def search_one_sided(self, a: np.ndarray, max_changes: int):
        """Active-set iterations from a guess ``a`` (indices into D's rows): while the KKT
        point of the set is not optimal, change the set, at most ``max_changes`` times (0:
        certify the guess only). A change drops the rows with a negative multiplier and adds
        the violated rows (a primal-dual active-set step, Hintermueller, Ito, Kunisch, SIAM J.
        Optim. 13(3), 2002); when the new set's rows do not hold (e.g. dependent rows), it
        drops only the most negative multiplier and adds only the most violated row, and
        keeps to such single exchanges. Only a certified point is returned, so a poor guess
        costs time, never accuracy.

        Returns:
            ``(x, a, changes)`` with x certified optimal, or None (no certified point within
            ``max_changes``, or a set whose rows do not hold).
        """
        tol = self._s.settings.kkt_tol
        d, rhs = self._rhs()
        bulk = True
        pt = self._point(a, d, rhs)
        for changes in range(int(max_changes) + 1):
            if pt is None:
                return None
            x, lam, slack = pt
            feasible = slack.min() >= -tol
            keep = None
            if lam.size and not lam.min() >= -tol * (1.0 + float(abs(lam).max())):
                keep = lam >= -tol * (1.0 + float(abs(lam).max()))
                r = self._r
                keep |= d[a % r] == -d[a % r + r]  # equality rows have free multipliers
                if keep.all():
                    keep = None
            if feasible and keep is None:
                return x, a, changes
            if changes == max_changes:
                return None
            new = self._exchange(a, lam, keep, slack, feasible, tol, bulk)
            pt = self._point(new, d, rhs)
            if pt is None and bulk:
                bulk = False
                new = self._exchange(a, lam, keep, slack, feasible, tol, bulk)
                pt = self._point(new, d, rhs)
            a = new
        return None

    @staticmethod
    def _exchange(a, lam, keep, slack, feasible, tol, bulk) -> np.ndarray:
        """The next active set of :meth:`search_one_sided` (``keep``: the rows with a
        multiplier of the right sign, None for all)."""
        if keep is not None:
            if bulk:
                a = a[keep]
            else:
                a = np.delete(a, int(np.argmin(np.where(keep, np.inf, lam))))
        if not feasible:
            add = np.flatnonzero(slack < -tol) if bulk else [int(np.argmin(slack))]
            a = np.concatenate((a, add))
        return a

    def active(self, z: np.ndarray) -> np.ndarray:
        """One-sided active set (indices into D's rows) read from ProxSuite's multipliers."""
        act = np.flatnonzero(np.abs(z) > self._s.settings.active_set_tol)
        return act + self._r * (z[act] > 0)


class ProxsuiteSolver(QPSolver):
    """ProxSuite dense ProxQP, one warm workspace plus one cold workspace for retries.

    With ``settings.active_set`` (default) a solve goes (each step only if the one before
    did not give a certified optimum, :class:`ActiveSetKKT`):

    1. the previous solution's active set at the new data, and if it is not optimal up to
       ``active_set_changes`` changes of it (:meth:`ActiveSetKKT.search`; no ProxSuite call:
       in the MPIC's closed loop the active set stays the same or changes by a row or two on
       most steps; ``iterations`` is then the number of changes);
    2. ProxSuite warm-started at the loose tolerance ``active_set_eps`` (1-2 iterations),
       then the certificate of its active set (with the same search from it);
    3. ProxSuite continued at ``eps_abs`` with the duality-gap check, its active set
       certified if possible (else ProxSuite's own solution), and a cold retry on failure.

    ProxSuite is updated lazily: only the data that changed since its last solve are passed,
    when it is called.
    """

    name = "proxsuite"

    def __init__(
        self, problem: QPProblem, settings: QPSettings | None = None, precondition: bool = True
    ) -> None:
        super().__init__(problem, settings)
        try:
            import proxsuite
        except ImportError as exc:  # pragma: no cover - proxsuite is a pinned dependency
            raise MissingDependencyError(
                "solver 'proxsuite' needs the proxsuite package (pinned 0.8.0)"
            ) from exc
        self._px = proxsuite.proxqp
        self._precondition = precondition
        self._kkt = ActiveSetKKT(self) if self.settings.active_set else None
        self._resize()

    def _resize(self) -> None:
        self._warm = self._build(self._px.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT, False)
        self._cold = None  # built on first need
        self._reset_next = False
        self._stale: set = set()  # data changed since the warm workspace's last update
        self._act = None  # one-sided active set of the last certified solution

    def _build(self, guess, tight: bool):
        dense = self._px.dense
        d, n, m = self.data, self.n, self.m
        htype = dense.HessianType.Diagonal if self.diagonal else dense.HessianType.Dense
        backend = getattr(dense.DenseBackend, _PX_BACKENDS[self.settings.proxsuite_backend])
        qp = dense.QP(n, 0, m, True, htype, backend)
        s = qp.settings
        # The initial guess must be set before init() (ProxSuite 0.8.0 crashed otherwise).
        s.initial_guess = guess
        s.eps_abs = self.settings.eps_abs
        s.eps_rel = 0.0
        s.max_iter = int(self.settings.max_iter)
        if (
            guess == self._px.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            and self.settings.warm_max_iter is not None
        ):
            s.max_iter = int(min(self.settings.max_iter, self.settings.warm_max_iter))
        s.check_duality_gap = True
        s.eps_duality_gap_abs = self.settings.duality_gap
        s.eps_duality_gap_rel = 0.0
        s.verbose = False
        s.compute_timings = False
        if tight:
            s.eps_primal_inf = self.settings.eps_infeasible
            s.eps_dual_inf = self.settings.eps_infeasible
        qp.init(
            d["H"],
            d["g"],
            None,
            None,
            d["C"] if m else None,
            _finite(d["l"]) if m else None,
            _finite(d["u"]) if m else None,
            _finite(d["lb"]),
            _finite(d["ub"]),
            compute_preconditioner=self._precondition,
        )
        # ProxSuite 0.8.0 segfaults when update() comes between init() and the first solve()
        # of a warm-starting workspace (measured): solve once right away.
        qp.solve()
        return qp

    def _status(self, qp) -> SolveStatus:
        out = self._px.QPSolverOutput
        st = qp.results.info.status
        if st == out.PROXQP_SOLVED:
            return SolveStatus.SOLVED
        if st == out.PROXQP_MAX_ITER_REACHED:
            return SolveStatus.MAX_ITER_REACHED
        if st in (out.PROXQP_PRIMAL_INFEASIBLE, out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE):
            return SolveStatus.PRIMAL_INFEASIBLE
        if st == out.PROXQP_DUAL_INFEASIBLE:
            return SolveStatus.DUAL_INFEASIBLE
        return SolveStatus.NUMERICAL_ERROR

    def _update(self, qp, changed, reset_mu: bool) -> None:
        d, m = self.data, self.m
        kw = {}
        if "g" in changed:
            kw["g"] = d["g"]
        if m and "C" in changed:
            kw["C"] = d["C"]
        if m and changed & {"l", "u", "C"}:
            kw["l"] = _finite(d["l"])
            kw["u"] = _finite(d["u"])
        if changed & {"lb", "ub"}:
            kw["l_box"] = _finite(d["lb"])
            kw["u_box"] = _finite(d["ub"])
        if reset_mu:
            mu = self.settings.mu_in
            kw["mu_in"] = qp.settings.default_mu_in if mu is None else mu
            kw["mu_eq"] = qp.settings.default_mu_eq if mu is None else mu
        if kw:
            qp.update(**kw)

    def _certified(self, z: np.ndarray):
        """Certified optimum from the active set read from ProxSuite's multipliers ``z`` (with
        up to ``active_set_changes`` changes of it), or None."""
        found = self._kkt.search_one_sided(self._kkt.active(z), self.settings.active_set_changes)
        if found is None:
            return None
        self._act = found[1]
        return found[0]

    def _solve(self, changed):
        st = self.settings
        kkt = self._kkt
        if kkt is not None:
            kkt.refresh(changed)
        if kkt is not None and self._act is not None:
            found = kkt.search_one_sided(self._act, st.active_set_changes)
            if found is not None:
                x, self._act, n_changes = found
                self._stale |= changed
                return x, SolveStatus.SOLVED, n_changes, False, 1, True
        self._act = None
        mode = st.reset_mu
        reset = mode == "always" or (mode == "adaptive" and self._reset_next)
        qp = self._warm
        self._update(qp, self._stale | changed, reset or kkt is not None)
        self._stale = set()
        iters = 0
        if kkt is not None:
            qp.settings.eps_abs = st.active_set_eps
            qp.settings.check_duality_gap = False
            qp.solve()
            qp.settings.eps_abs = st.eps_abs
            qp.settings.check_duality_gap = True
            iters = int(qp.results.info.iter)
            x = self._certified(qp.results.z)
            if x is not None:
                return x, SolveStatus.SOLVED, iters, False, 1, False
        qp.solve()
        status = self._status(qp)
        iters += int(qp.results.info.iter)
        self._reset_next = (not status.ok) or iters > st.mu_reset_iter
        if status.ok and kkt is not None:
            x = self._certified(qp.results.z)
            if x is not None:
                return x, status, iters, False, 1, False
        x = np.array(qp.results.x)
        if status.ok or not st.cold_retry:
            return x, status, iters, False, 1, False
        if self._cold is None:
            self._cold = self._build(self._px.InitialGuess.NO_INITIAL_GUESS, True)
        self._update(self._cold, frozenset(_FIELDS), True)
        self._cold.solve()
        status = self._status(self._cold)
        iters += int(self._cold.results.info.iter)
        return np.array(self._cold.results.x), status, iters, True, 1, False


class DaqpSolver(QPSolver):
    """DAQP dual active-set solver through one reusable ``daqp.Model`` workspace.

    The box goes to DAQP's simple bounds (on all variables, +-inf where there is none, so
    that later updates can add finite ones).
    """

    name = "daqp"

    _STATUS = {
        1: SolveStatus.SOLVED,
        2: SolveStatus.SOLVED,  # soft-constraint optimum
        -1: SolveStatus.PRIMAL_INFEASIBLE,
        -2: SolveStatus.NUMERICAL_ERROR,  # cycling
        -3: SolveStatus.DUAL_INFEASIBLE,  # unbounded
        -4: SolveStatus.MAX_ITER_REACHED,
        -5: SolveStatus.NUMERICAL_ERROR,  # non-convex
        -6: SolveStatus.NUMERICAL_ERROR,  # overdetermined initial active set
    }

    def __init__(
        self, problem: QPProblem, settings: QPSettings | None = None, precondition: bool = True
    ) -> None:
        super().__init__(problem, settings)
        try:
            import daqp
        except ImportError as exc:  # pragma: no cover - daqp is a pinned dependency
            raise MissingDependencyError("solver 'daqp' needs the daqp package (0.11.0)") from exc
        self._daqp = daqp
        self._resize()

    def _resize(self) -> None:
        d = self.data
        self._model = self._daqp.Model()
        self._model.settings = {
            "primal_tol": self.settings.eps_abs,
            "iter_limit": int(self.settings.max_iter),
            "eps_prox": 0.0,
        }
        flag, _ = self._model.setup(
            np.ascontiguousarray(d["H"]),
            d["g"].copy(),
            np.ascontiguousarray(d["C"]),
            *self._bounds(),
        )
        if flag < 0:
            raise InputError(f"daqp setup failed with exit flag {flag} (is H positive definite?)")

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        # every variable gets a simple bound (+-inf where there is none)
        d = self.data
        return np.concatenate([d["ub"], d["u"]]), np.concatenate([d["lb"], d["l"]])

    def _solve(self, changed):
        kw = {}
        if "g" in changed:
            kw["f"] = self.data["g"]
        if "C" in changed:
            kw["A"] = np.ascontiguousarray(self.data["C"])
        if changed & {"C", "l", "u", "lb", "ub"}:
            kw["bupper"], kw["blower"] = self._bounds()
        if kw:
            self._model.update(**kw)
        x, _, flag, info = self._model.solve()
        status = self._STATUS.get(int(flag), SolveStatus.NUMERICAL_ERROR)
        return np.array(x), status, int(info["iterations"]), False, 1, False


class ClosedFormSolver(QPSolver):
    """Unconstrained minimiser x = -H^-1 g (every bound is ignored)."""

    name = "closed_form"

    def __init__(
        self, problem: QPProblem, settings: QPSettings | None = None, precondition: bool = True
    ) -> None:
        super().__init__(problem, settings)
        h = problem.H
        self._hinv = 1.0 / np.diag(h) if self.diagonal else np.linalg.inv(h)

    def _solve(self, changed):
        gg = self.data["g"]
        x = -(self._hinv * gg) if self.diagonal else -(self._hinv @ gg)
        return x, SolveStatus.SOLVED, 0, False, 1, False


class WorkingSetSolver(QPSolver):
    """Row generation around a back end: only rows that can bind are passed to it.

    Many rows of the MPIC's QP are far from their bounds, yet ProxSuite's cost per iteration
    grows with the number of rows (measured: 85 us per iteration with 336 rows against 18 us
    with 14, n = 61). This wrapper keeps ``settings.working_set`` row slots in the back end
    (unused slots are zero rows with infinite bounds) and per call:

    1. fills the slots with the rows that were active at the previous solution and the rows
       whose slack at the previous solution is below ``working_set_margin`` (closest first);
    2. solves, checks every row at the solution, adds the violated ones (replacing slots whose
       rows are slack) and solves again, up to ``working_set_passes`` solves.

    The result solves the full QP: it is optimal for a relaxation (a subset of the rows) and
    feasible for all rows. If violations remain after the last pass the status is
    MAX_ITER_REACHED. All rows must have unit norm (the slack is then a distance).
    """

    def __init__(
        self, problem: QPProblem, settings: QPSettings | None = None, inner: str = "proxsuite"
    ) -> None:
        super().__init__(problem, settings)
        self.name = f"{inner}+working_set"
        self._slots = int(min(self.settings.working_set or problem.m, problem.m))
        self._x = np.zeros(problem.n)
        self._tol = 10.0 * self.settings.eps_abs
        self._cbuf = np.zeros((self._slots, problem.n))
        self._resize()
        inner_problem = QPProblem(
            problem.H,
            problem.g,
            np.zeros((self._slots, problem.n)),
            np.full(self._slots, -np.inf),
            np.full(self._slots, np.inf),
            problem.lb,
            problem.ub,
        )
        self.inner = SOLVERS[inner](inner_problem, self.settings, precondition=False)

    def _resize(self) -> None:
        # the slots keep their number; rows are re-selected from the new C
        self._slot_row = np.full(self._slots, -1)
        self._active = np.zeros(self.m, dtype=bool)
        self._in_slot = np.zeros(self.m, dtype=bool)
        self._cbuf[:] = 0.0

    def _assign(self, wanted: np.ndarray, slack: np.ndarray) -> bool:
        """Put the rows ``wanted`` (by priority) into slots; True if the slots changed.

        Slots are sticky: a row stays until its slot is needed for a wanted row, and then the
        slack rows that are not wanted go first, largest slack first (changing C costs the
        back end a refactorisation and a poorer warm start).
        """
        in_slot = self._in_slot
        missing = wanted[~in_slot[wanted]]
        if missing.size == 0:
            return False
        used = self._slot_row >= 0
        empty = np.flatnonzero(~used)
        if missing.size > empty.size:
            slots = np.flatnonzero(used)
            rows = self._slot_row[slots]
            wanted_mask = np.zeros(in_slot.size, dtype=bool)
            wanted_mask[wanted] = True
            is_wanted = wanted_mask[rows]
            evictable = ~(is_wanted & self._active[rows])
            slots, rows, is_wanted = slots[evictable], rows[evictable], is_wanted[evictable]
            order = np.lexsort((-slack[rows], is_wanted))  # unwanted first, then slackest
            need = missing.size - empty.size
            empty = np.concatenate([empty, slots[order[:need]]])
            missing = missing[: empty.size]
        old = self._slot_row[empty]
        in_slot[old[old >= 0]] = False
        in_slot[missing] = True
        self._slot_row[empty] = -1
        self._slot_row[empty[: missing.size]] = missing
        self._cbuf[empty] = 0.0
        self._cbuf[empty[: missing.size]] = self.data["C"][missing]
        return True

    def _slot_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        d = self.data
        used = self._slot_row >= 0
        rows = self._slot_row[used]
        lo = np.full(self._slots, -np.inf)
        up = np.full(self._slots, np.inf)
        lo[used] = d["l"][rows]
        up[used] = d["u"][rows]
        return lo, up

    def _solve(self, changed):
        d = self.data
        c, lo_all, up_all = d["C"], d["l"], d["u"]
        s = self.settings
        if "C" in changed:
            used = self._slot_row >= 0
            self._cbuf[used] = c[self._slot_row[used]]
        cx = c @ self._x
        slack = np.minimum(up_all - cx, cx - lo_all)
        near = np.flatnonzero(self._active | (slack < s.working_set_margin))
        wanted = near[np.argsort(slack[near])]
        iters, retried, x, status, warm = 0, False, self._x, SolveStatus.NUMERICAL_ERROR, True
        for npass in range(1, s.working_set_passes + 1):
            moved = self._assign(wanted, slack)
            lo, up = self._slot_bounds()
            kw = {"l": lo, "u": up}
            if moved or "C" in changed:
                kw["C"] = self._cbuf
            if changed & {"lb", "ub"}:
                kw["lb"], kw["ub"] = d["lb"], d["ub"]
            if "g" in changed:
                kw["g"] = d["g"]
            changed = frozenset()
            res = self.inner.solve(**kw)
            iters += res.iterations
            retried |= res.cold_retry
            warm &= res.warm_active_set
            x, status = res.x, res.status
            if not status.ok:
                return x, status, iters, retried, npass, False
            cx = c @ x
            slack = np.minimum(up_all - cx, cx - lo_all)
            violated = np.flatnonzero(slack < -self._tol)
            self._active = slack < self._tol
            self._x = x
            if violated.size == 0:
                return x, status, iters, retried, npass, warm
            in_slots = self._slot_row[self._slot_row >= 0]
            act = self._active[in_slots]
            wanted = np.concatenate(
                [in_slots[act], violated[np.argsort(slack[violated])], in_slots[~act]]
            )
        return x, SolveStatus.MAX_ITER_REACHED, iters, retried, s.working_set_passes, False


SOLVERS: dict[str, type[QPSolver]] = {
    "proxsuite": ProxsuiteSolver,
    "daqp": DaqpSolver,
    "closed_form": ClosedFormSolver,
}


def make_solver(name: str, problem: QPProblem, settings: QPSettings | None = None) -> QPSolver:
    """Build the back end registered as ``name`` (one of :data:`SOLVERS`) for ``problem``.

    With ``settings.working_set`` smaller than the number of rows, the back end is wrapped in
    a :class:`WorkingSetSolver`.
    """
    if name not in SOLVERS:
        raise InputError(f"unknown QP solver {name!r}; valid: {sorted(SOLVERS)}")
    settings = settings or QPSettings()
    ws = settings.working_set
    if ws is not None and ws < problem.m and name != "closed_form":
        return WorkingSetSolver(problem, settings, inner=name)
    return SOLVERS[name](problem, settings)
