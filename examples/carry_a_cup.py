"""Carry the waiter's tray (a glass of water, a bottle, an espresso on its saucer) 2 m across the
floor on the pybullet twin, once with the level-tray baseline and once with the NMPC, and print
how each did.

Run from the repository root: ``.venv/bin/python examples/carry_a_cup.py``. The NMPC compiles its
stage functions the first time it meets this payload (about a minute), then loads them from
~/.cache/sloshless/nmpc.
"""

import sloshless

scenario = sloshless.load_scenario(sloshless.scenarios_dir() / "waiter.yaml")  # or your own
for name in ("baseline", "nmpc"):                            # sloshless.CONTROLLERS
    result = sloshless.run_scenario(scenario, name)          # the same closed loop as `sim run`
    goal = result.goals[0]
    print(f"{name:>8}: reached {goal.reached} in {goal.time_s:.2f} s, "
          f"spilled {result.spilled}, min spill margin {result.min_spill_margin:.2f}, "
          f"largest slip {1e3 * result.max_cup_slip_m:.2f} mm")
