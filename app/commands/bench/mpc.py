"""``sloshless bench mpc``: the NMPC's solve times in closed loop on the twin, vs IPOPT.

Runs the NMPC closed-loop on the pybullet twin over the shipped scenarios and reports its solve
times (the controller's whole step, every control tick), the same OCPs solved to convergence by
IPOPT with the exact Hessian on a sample of the ticks (CasADi's SX virtual machine, not compiled;
``rti_uncompiled_ms_p50`` is the RTI step evaluated the same way, for a like-for-like figure;
``rti_vs_ipopt_first_jerk_max`` how far the RTI's first jerk is from IPOPT's optimum;
``cpu_ms_*`` the CPU time of the step's own thread, which a machine shared with other work does
not inflate the way it inflates the wall-clock ``solve_ms_*``), and every scenario's runner
metrics; ``qp_backend`` says which QP backend ran (``native-hpipm`` or ``casadi-hpipm``, see
:mod:`controller.nmpc.solver`). The runs and the IPOPT reference are :mod:`sims.mpc_bench`'s.

``bench mpc --payload NAME_OR_FILE`` runs the scenarios with another payload on the tray (the
twin's and the model's): a YAML file whose ``payload:`` is the list of objects (a scenario file
works), ``cup`` (the default cup) or a shipped scenario's name (``waiter``: 4 objects, ``seven``);
each scenario's row says how many objects, liquids, states and constraint rows its NMPC had and
its own solve-time percentiles.

The NMPC plans with the scenario's model payload (``Scenario.model_payload()``): the friction the
twin really has (the objects' times ``twin.tray_friction`` on the tray), an explicit override
where the scenario gives one (``model:``), as STYLE.md asks.
"""

from __future__ import annotations

import argparse
import os

from sloshless.app.commands._args import add_robot_option, error, robot_model
from sloshless.app.commands.bench._report import common_flags, load_scenarios, report, show_progress


def register(bench_sub: argparse._SubParsersAction) -> None:
    mpc = bench_sub.add_parser(
        "mpc", help="NMPC solve times in closed loop on the twin, vs IPOPT (exact Hessian)",
        description="Run the NMPC on the twin over the shipped scenarios; print solve-time "
        "percentiles, the IPOPT reference on sampled ticks and each scenario's metrics.",
    )
    common_flags(mpc)
    mpc.add_argument("--ipopt-samples", type=int, default=12, metavar="N",
                     help="ticks (spread over all runs) re-solved with IPOPT (default 12; 0: skip)")
    mpc.add_argument("--payload", metavar="NAME_OR_FILE",
                     help="run the scenarios with this payload instead of their own: "
                     "cup (the default cup), a shipped scenario's name (waiter, seven, ...) "
                     "or a YAML file with a payload: list")
    mpc.add_argument("--qp-backend", choices=("auto", "native", "casadi"), default=None,
                     help="the NMPC's HPIPM backend (solver.hpipm_backend; default: the "
                     "scenario's, else auto)")
    add_robot_option(mpc)
    mpc.set_defaults(func=run_mpc)


def bench_payload(spec: str):
    """The payload of the shipped scenario named ``spec`` (``cup``: the default cup), or of the
    YAML file ``spec`` (a payload list or a scenario file).

    Raises:
        ValueError: neither, or a file that does not hold a valid payload (one line).
    """
    from sloshless.controller.cup import CupConfig
    from sloshless.controller.payload import Payload
    from sloshless.sims.scenario import ScenarioError, load_payload, scenarios_dir

    if spec == "cup":
        return Payload.from_cup(CupConfig())
    shipped = scenarios_dir() / f"{spec}.yaml"
    path = shipped if "/" not in spec and shipped.is_file() else spec
    if not os.path.isfile(path):
        raise ValueError(f"--payload: {spec!r} is neither a file, 'cup' nor a shipped scenario")
    try:
        return load_payload(path)
    except ScenarioError as exc:
        raise ValueError(f"--payload: {exc}") from None


def run_mpc(args: argparse.Namespace) -> int:
    from sloshless.controller.nmpc.hpipm_native import NativeUnavailableError
    from sloshless.sims.mpc_bench import run_mpc_bench

    try:
        scenarios = load_scenarios(args.scenarios)
        payload = bench_payload(args.payload) if args.payload else None
        robot = robot_model(getattr(args, "robot", None), "bench mpc")
    except ValueError as exc:
        return error("bench mpc", str(exc))
    if args.ipopt_samples < 0:
        return error("bench mpc", "--ipopt-samples must be >= 0")
    if payload is not None:
        from sloshless.sims.scenario import ModelOverride

        scenarios = [sc.model_copy(update={"cup": None, "payload": payload,
                                           "model": ModelOverride()}) for sc in scenarios]
    try:
        figures = run_mpc_bench(scenarios, args.ipopt_samples, qp_backend=args.qp_backend,
                                robot=robot, progress=show_progress(args))
    except NativeUnavailableError as exc:
        return error("bench mpc", f"--qp-backend native: {exc}")
    return report(figures)
