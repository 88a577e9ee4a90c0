"""Bimanual model-predictive impedance control (paper eq. control_torque, cost_function).

:mod:`ergotasks.control.tasks` holds the MPC tasks (impedance, coupling, force feedback, or a
user's :class:`MPCTask`) and their closed-form elimination, :mod:`ergotasks.control.qp` the QP
back ends (ProxSuite, DAQP, closed form), :mod:`ergotasks.control.constraints` the constraints
a user composes (Cartesian boxes, joint limits, or a user's :class:`MPCConstraint`),
:mod:`ergotasks.control.mpic` the controller and
:mod:`ergotasks.control.torque` the torque law. The MPIC needs no robot model: it takes
per-arm Cartesian errors and returns per-arm Cartesian commands; the torque law maps them to
joint torques with the dynamics terms the caller supplies.
"""

from ergotasks.control.constraints import (
    ConstraintContext,
    ErrorBox,
    JointTerms,
    MPCConstraint,
    MPCJointLimits,
)
from ergotasks.control.mpic import (
    MPIC,
    ActiveBounds,
    ControlResult,
    MPICParams,
    MPICStats,
    Prediction,
    ReferenceWindow,
    StepRecord,
    block_lengths,
    double_integrator,
    pose_error,
)
from ergotasks.control.qp import (
    SOLVERS,
    QPProblem,
    QPResult,
    QPSettings,
    QPSolver,
    SolveStatus,
    WorkingSetSolver,
    make_solver,
)
from ergotasks.control.tasks import (
    CouplingTask,
    ForceTask,
    ImpedanceTask,
    MPCTask,
    OffsetCoefficients,
    StackLayout,
    TaskContext,
    equivalent_weight,
    impedance_law,
    paper_tasks,
)
from ergotasks.control.torque import TORQUE_LAWS, TorqueLaw

__all__ = [
    "MPIC",
    "SOLVERS",
    "ActiveBounds",
    "ConstraintContext",
    "ControlResult",
    "CouplingTask",
    "ErrorBox",
    "ForceTask",
    "ImpedanceTask",
    "MPCJointLimits",
    "JointTerms",
    "MPICParams",
    "MPICStats",
    "MPCConstraint",
    "MPCTask",
    "OffsetCoefficients",
    "Prediction",
    "QPProblem",
    "QPResult",
    "QPSettings",
    "QPSolver",
    "ReferenceWindow",
    "SolveStatus",
    "StackLayout",
    "StepRecord",
    "TORQUE_LAWS",
    "TaskContext",
    "TorqueLaw",
    "WorkingSetSolver",
    "block_lengths",
    "double_integrator",
    "equivalent_weight",
    "impedance_law",
    "make_solver",
    "paper_tasks",
    "pose_error",
]
