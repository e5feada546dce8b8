"""``sloshless sweep SPEC.yaml``: a seeded robustness study on Ray (local, or a cluster)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sloshless.app.commands._args import error


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep", help="run a randomised robustness study (sims.sweep) on Ray",
        description="Run every sample x scenario x controller of SPEC.yaml closed-loop on the "
        "twin, as Ray tasks: a local Ray on this machine's cores by default, or an existing "
        "cluster with --address. Writes one Parquet row per run to OUT/rows/, OUT/summary.json "
        "and PNG plots; started again on the same OUT it resumes from the rows already there.",
    )
    p.add_argument("spec", metavar="SPEC.yaml", help="sweep spec file")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--address", metavar="ADDR",
                       help="an existing Ray cluster (ray://HEAD:10001, or auto)")
    where.add_argument("--local", action="store_true",
                       help="a new local Ray on this machine (the default)")
    p.add_argument("--out", metavar="DIR",
                   help="results folder (default: sweep-results/NAME beside the cwd)")
    p.add_argument("--num-cpus", type=int, metavar="N",
                   help="CPUs of the local Ray (default: all cores)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sloshless.sims.sweep.execute import SweepError, run_sweep
    from sloshless.sims.sweep.report import plot, summarize
    from sloshless.sims.sweep.spec import SweepSpecError, load_spec

    try:
        spec = load_spec(args.spec)
    except SweepSpecError as exc:
        return error("sweep", str(exc))
    if args.num_cpus is not None and (args.num_cpus < 1 or args.address):
        return error("sweep", "--num-cpus must be >= 1 and is for the local Ray only")
    out = Path(args.out) if args.out else Path("sweep-results") / spec.name
    try:
        store = run_sweep(spec, out, address=args.address, num_cpus=args.num_cpus,
                          progress=not args.no_progress, base_dir=Path(args.spec).parent)
    except SweepError as exc:
        return error("sweep", str(exc))
    rows = store.table().to_pylist()
    summary = summarize(spec, rows)
    try:
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
        paths = plot(spec, rows, summary, out)
    except OSError as exc:
        return error("sweep", f"--out {out}: cannot write ({exc.strerror or exc})")
    if args.json:
        print(json.dumps(summary))
    else:
        print(_text(summary, out, paths))
    return 0


def _text(s: dict, out: Path, paths: list[Path]) -> str:
    lines = [f"{s['name']}: {s['n']} runs ({s['errors']} failed to run) -> {out}"]
    for tag, r in s["by_controller"].items():
        lines.append(f"  {tag}: spilled {r['spill_rate']}, fell {r['fall_rate']}, "
                     f"reached {r['reached_rate']} (n={r['n']}, median reach "
                     f"{r['reach_time_s_median']} s)")
    lines += [f"  plot: {p}" for p in paths]
    return "\n".join(lines)
