"""Carry the waiter's tray 2 m across the floor on the pybullet twin and plot the run (PNG).

The waiter scenario (``sims/scenarios/waiter.yaml``) puts four objects on the tray: a glass of
water, a tall slippery bottle, and an espresso cup standing on its saucer. The runner closes the
loop twin state -> controller -> twin at 100 Hz, as fast as it computes, and fills a
:class:`sims.runner.RunTrace` with the tray's path, speed, slosh and spill margin over time;
:func:`sims.plot.plot_run` draws them.

Run from the repository root::

    .venv/bin/python examples/01_waiter_plot.py                      # the NMPC (the default)
    .venv/bin/python examples/01_waiter_plot.py --controller baseline --out baseline.png

The NMPC compiles its C code the first time it meets this payload (about a minute), then loads
it from ``~/.cache/sloshless/nmpc``. The baseline has nothing to compile.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sloshless.sims.plot import plot_run
from sloshless.sims.runner import RunTrace, run_scenario
from sloshless.sims.scenario import load_scenario, scenarios_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="nmpc", choices=["nmpc", "baseline"])
    parser.add_argument("--out", default="waiter.png", help="the PNG to write")
    args = parser.parse_args()

    scenario = load_scenario(scenarios_dir() / "waiter.yaml")
    trace = RunTrace()                                  # filled by the runner, one row a tick
    result = run_scenario(scenario, args.controller, trace=trace)

    for obj in result.objects:                          # in the payload's order
        print(f"{obj.name:>9}: spilled {obj.spilled}, min spill margin "
              f"{obj.min_spill_margin:.2f}, slid {1e3 * obj.max_slip_m:.2f} mm, "
              f"tilted {obj.max_tilt_deg:.2f} deg")
    goal = result.goals[0]
    print(f"goal reached {goal.reached} after {goal.time_s:.2f} s (simulated), "
          f"{len(trace.t)} ticks traced")
    print(f"plot: {plot_run(trace, result, Path(args.out))}")


if __name__ == "__main__":
    main()
