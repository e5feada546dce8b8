"""What every ``sloshless bench`` subcommand shares: the common flags, the scenarios they name,
the progress lines, the figures printed as one JSON object with the machine they ran on, and
the values JSON cannot hold."""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from typing import Any

import numpy as np


def common_flags(p: argparse.ArgumentParser) -> None:
    """``--json``, ``--scenarios NAMES`` and ``--no-progress``."""
    p.add_argument("--json", action="store_true", help="print one JSON object (the default)")
    p.add_argument("--scenarios", metavar="NAMES",
                   help="comma-separated scenario names or YAML paths (default: all shipped)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def load_scenarios(names: str | None) -> list:
    """``--scenarios``: the shipped scenarios (none named), else each name's (a shipped one's
    name or a YAML path).

    Raises:
        ValueError: an unknown name, or none named (one line naming ``--scenarios``).
    """
    from sloshless.sims.scenario import load_scenario, scenarios_dir, shipped_scenarios

    if not names:
        return [load_scenario(p) for p in shipped_scenarios()]
    out = []
    for name in (n.strip() for n in names.split(",") if n.strip()):
        path = name if name.endswith((".yaml", ".yml")) else scenarios_dir() / f"{name}.yaml"
        if not os.path.exists(path):
            known = ", ".join(p.stem for p in shipped_scenarios())
            raise ValueError(f"--scenarios: no scenario {name!r} (shipped: {known})")
        out.append(load_scenario(path))
    if not out:
        raise ValueError("--scenarios: no scenario named")
    return out


def injection_times(at: str, what: str) -> list[float]:
    """``--at``: comma-separated injection times (s), each finite and >= 0, at least one.

    Raises:
        ValueError: one line naming ``--at`` and what is wrong.
    """
    from sloshless.app.commands._args import finite_number

    times = [finite_number(t.strip(), "--at") for t in at.split(",") if t.strip()]
    if not times or any(t < 0 for t in times):
        raise ValueError(f"--at: give {what} times >= 0 s, e.g. 0.5,1.0")
    return times


def show_progress(args: argparse.Namespace) -> bool:
    """Progress on stderr: not ``--no-progress`` and stderr a terminal."""
    return not args.no_progress and sys.stderr.isatty()


def progress(args: argparse.Namespace, line: str) -> None:
    """``line`` on stderr when :func:`show_progress`."""
    if show_progress(args):
        print(line, file=sys.stderr)


def machine() -> dict[str, Any]:
    """The machine the figures were measured on: CPU model, cores, architecture, load."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "machine": platform.machine(),
            "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}


def report(figures: dict[str, Any], with_machine: bool = True) -> int:
    """Print ``figures`` as one JSON object on stdout, ``machine`` last (unless not
    ``with_machine``); returns the exit code (0)."""
    print(json.dumps({**figures, "machine": machine()} if with_machine else figures))
    return 0


def finite_or_none(v: Any) -> Any:
    """``v``, or ``None`` for a float that is not finite (JSON has no inf or nan)."""
    return v if not isinstance(v, float) or np.isfinite(v) else None
