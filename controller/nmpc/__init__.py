"""The whole-body NMPC that carries water (seed section 3.0.1 with cup and slosh constraints).

Public API: :class:`NmpcController` (the :class:`controller.interface.Controller`), its
:class:`NmpcConfig`, and the errors.
"""

from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.controller import NmpcController
from sloshless.controller.nmpc.errors import InfeasibleGoalError, NmpcError, SolverFailedError

__all__ = [
    "InfeasibleGoalError",
    "NmpcConfig",
    "NmpcController",
    "NmpcError",
    "SolverFailedError",
]
