"""The MPC method: its settings, design and controller (the condensed QP, the solvers)."""

from .controller import CondensedQP, MPCController, MPCPrediction, cvxpy_problem, design_mpc, prediction_matrices
from .settings import DEFAULT_MPC_SOLVER, MPCSettings, MPCSolver

__all__ = ["CondensedQP", "DEFAULT_MPC_SOLVER", "MPCController", "MPCPrediction", "MPCSettings", "MPCSolver", "cvxpy_problem", "design_mpc", "prediction_matrices"]
