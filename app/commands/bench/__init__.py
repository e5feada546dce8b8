"""``sloshless bench``: benchmark figures as JSON.

One module per bench, each with ``register(bench_sub)`` adding its parser (``func``: its run,
returning the exit code); :mod:`._report` holds what they share (the common flags, the scenarios,
the JSON report with the machine, progress lines). The benches' own work is in :mod:`sims`
(``sims.*_bench``, :mod:`sims.fault_injection`, :mod:`sims.throws`); these modules parse, check
and print.
"""

from __future__ import annotations

import argparse
import importlib

#: The benches, in the order ``sloshless bench --help`` lists them (modules of this package).
BENCHES: tuple[str, ...] = (
    "mpc", "transport", "fallback", "estop", "optimal", "goals", "telemetry", "obstacles", "load",
    "retime",
    "speed",
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmark figures as JSON (" + ", ".join(BENCHES) + ")")
    bench_sub = p.add_subparsers(dest="bench_command", required=True, metavar="SUBCOMMAND")
    for name in BENCHES:
        importlib.import_module(f"{__name__}.{name}").register(bench_sub)
