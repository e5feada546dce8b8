"""A small robustness sweep: the same transport under drawn loop latency and friction, on Ray.

A sweep (:class:`sims.sweep.spec.SweepSpec`, what ``sloshless sweep SPEC.yaml`` reads) draws
*factors* per sample (here the loop's round-trip latency and the true friction against the
model's), and runs every sample x scenario x controller closed loop on the twin as a Ray task.
The draws are seeded per (seed, sample, factor): every controller meets the same conditions. Each
run is one Parquet row in ``OUT/rows/``; :func:`sims.sweep.report.summarize` gives the rates
(spilled, fell, reached) overall, per controller and per bin of each factor, and
:func:`sims.sweep.report.plot` draws them. Started again on the same folder, a sweep resumes.

Ray here is a local one, started on this machine and bound to loopback (127.0.0.1); give
``--address ray://HEAD:10001`` to run on an existing cluster instead (docs/sweeps.md).

Run from the repository root (needs the ``scale`` extra: Ray and pyarrow)::

    .venv/bin/python examples/07_small_sweep.py                      # 4 samples, baseline
    .venv/bin/python examples/07_small_sweep.py --samples 2 --out /tmp/sweep
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from sloshless.sims.sweep.execute import run_sweep
from sloshless.sims.sweep.report import plot, summarize
from sloshless.sims.sweep.spec import SweepSpec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4, help="factor draws")
    parser.add_argument("--out", type=Path, help="results folder (default: a temporary one)")
    parser.add_argument("--address", help="an existing Ray cluster (default: a local Ray)")
    args = parser.parse_args()

    spec = SweepSpec.model_validate({
        "name": "example", "seed": 7, "samples": args.samples,
        "scenarios": ["straight-2m"],                   # shipped names or scenario files
        "controllers": ["baseline"],                    # or nmpc, {name: nmpc, config: ...}
        "factors": {"latency_s": {"uniform": [0.0, 0.04]},        # s
                    "friction_scale": {"uniform": [0.7, 1.3]}},   # true / model friction
        "duration": 6.0,                                # s simulated at most per run
    })
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / spec.name
        store = run_sweep(spec, out, address=args.address, num_cpus=2, progress=False,
                          on_row=lambda r: print(f"  {r['key']}: reached {r['reached']}, "
                                                 f"spilled {r['spilled']}, latency "
                                                 f"{1e3 * r['latency_s']:.0f} ms"))
        rows = store.table().to_pylist()
        summary = summarize(spec, rows)
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
        paths = plot(spec, rows, summary, out)
        print(f"{summary['n']} runs: reached {summary['reached_rate']:.2f}, spilled "
              f"{summary['spill_rate']:.2f}, fell {summary['fall_rate']:.2f}")
        print(f"rows in {out / 'rows'}, plots: {', '.join(p.name for p in paths)}")


if __name__ == "__main__":
    main()
