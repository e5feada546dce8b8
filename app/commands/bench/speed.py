"""``sloshless bench speed``: the NMPC tick and its split, and the twin's real-time factor.

Runs every scenario (default: all shipped) closed-loop on the twin with the NMPC, then with
the baseline controller, and prints per scenario and in summary: the NMPC tick's p50/p99/max
(wall clock and CPU), the QP's interior-point iterations, the split of a tick into HPIPM's
solve, the compiled stage functions and Python, the twin's cost per simulated second and the
real-time factor of each controller, against the targets. The runs are
:mod:`sims.speed_bench`'s.

``--variant NAME=JSON`` (repeatable) also runs the NMPC with its ``solver`` configuration
updated by JSON, in the same process, so that a change is measured before and after on the same
machine in one sitting, e.g.
``--variant 'hpipm-defaults={"qp_mu0": 10, "qp_mu_tol": 1e-8}'`` (HPIPM's own mu0 and tolerance).
"""

from __future__ import annotations

import argparse
import json

from sloshless.app.commands._args import error
from sloshless.app.commands.bench._report import common_flags, load_scenarios, report


def register(bench_sub: argparse._SubParsersAction) -> None:
    p = bench_sub.add_parser(
        "speed", help="NMPC tick split (QP, stage functions, Python) and the twin's real-time "
        "factor, per scenario",
        description="Run the scenarios with the NMPC and with the baseline; print the NMPC "
        "tick's percentiles and split, QP iterations, the twin's cost per simulated second and "
        "the real-time factors, against the targets.",
    )
    common_flags(p)
    p.add_argument("--variant", action="append", default=[], metavar="NAME=JSON",
                   help="also run the NMPC with its solver configuration updated by JSON "
                   "(repeatable), e.g. 'mu0-10={\"hpipm_options\": {\"mu0\": 10}}'")
    p.add_argument("--no-baseline", action="store_true",
                   help="skip the baseline controller's runs")
    p.set_defaults(func=run_speed)


def parse_variants(specs: list[str]) -> dict[str, dict]:
    """``--variant NAME=JSON`` specs as name -> solver override.

    Raises:
        ValueError: a spec without ``=``, a repeated or reserved name, JSON that is not an
            object (one line naming ``--variant``).
    """
    out: dict[str, dict] = {}
    for spec in specs:
        name, sep, text = spec.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--variant: expected NAME=JSON, got {spec!r}")
        if name == "default" or name in out:
            raise ValueError(f"--variant: the name {name!r} is taken")
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--variant {name}: not JSON ({exc.msg} at {exc.pos})") from None
        if not isinstance(value, dict):
            raise ValueError(f"--variant {name}: give a JSON object of solver fields")
        out[name] = value
    return out


def run_speed(args: argparse.Namespace) -> int:
    from sloshless.sims.speed_bench import run_speed_bench

    try:
        scenarios = load_scenarios(args.scenarios)
        variants = parse_variants(args.variant)
    except ValueError as exc:
        return error("bench speed", str(exc))
    try:
        figures = run_speed_bench(scenarios, variants, baseline=not args.no_baseline)
    except ValueError as exc:
        return error("bench speed", str(exc))
    return report(figures)
