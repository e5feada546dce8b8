"""What the NMPC says about its last tick (:class:`NmpcInfo`)."""

from __future__ import annotations

from dataclasses import dataclass

from sloshless.controller.interface import ControllerInfo


@dataclass
class NmpcInfo(ControllerInfo):
    """:class:`ControllerInfo` plus the NMPC's solve statistics.

    Attributes:
        qp_iterations: interior-point iterations of the last QP.
        qp_status: the QP solver's status of the last tick.
        prepare_ms: building the QP, ms.
        qp_ms: solving the QP, ms.
        max_slack: largest soft-constraint slack in the plan (0: all constraints hold).
        failures: solver failures since the controller was built.
        horizon_steps: N.
        dt_s: shooting interval, s.
        qp_backend: the QP backend (``native-hpipm`` or ``casadi-<plugin>``).
        rti_step: the step length of the last RTI step (1 full, < 1 damped).
        prepared: the tick fed the measurement back into a QP prepared ahead
            (``solver.rti_phases: split``, :mod:`controller.nmpc.prepared_tick`): its
            ``solve_ms`` holds the feedback alone; ``prepare_ms`` was spent before it.
        ahead_ms: the preparation's wall-clock time, ms (0 when not ``prepared``).
        stop: how it is stopping: ``mpc`` (the stopping MPC, :mod:`controller.nmpc.stop`),
            ``braking`` (its fallback, :class:`SafeStop`), ``rest`` (stopped, holding) or ``""``
            (not stopping).
    """

    qp_iterations: int = 0
    qp_status: str = ""
    prepare_ms: float = 0.0
    qp_ms: float = 0.0
    max_slack: float = 0.0
    failures: int = 0
    horizon_steps: int = 0
    dt_s: float = 0.0
    qp_backend: str = ""
    rti_step: float = 1.0
    prepared: bool = False
    ahead_ms: float = 0.0
    stop: str = ""
