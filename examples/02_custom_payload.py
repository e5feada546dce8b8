"""Carry a payload of your own, built in code: a mug of tea, a cookie tin and a glass on a coaster.

A payload is a list of :class:`controller.payload.PayloadObject` (upright cylinders and boxes;
positions in metres in the tray frame, or ``on:`` another object's top face). Any cylinder with a
``fill_height`` holds water and gets its own slosh pendulum. :class:`controller.payload.Payload`
validates the whole: everything fits on the tray, stands on its support, nothing overlaps. A bad
payload is refused in one line naming the object and the field (shown at the end).

The scenario is built in code too (:class:`sims.scenario.Scenario`, the model a scenario YAML
file is validated with), and run closed loop on the twin.

Run from the repository root::

    .venv/bin/python examples/02_custom_payload.py                     # the baseline
    .venv/bin/python examples/02_custom_payload.py --controller nmpc   # compiles ~1 min first

The baseline is the default here: the NMPC compiles C code for every new payload (once; it is
cached in ``~/.cache/sloshless/nmpc``).
"""

from __future__ import annotations

import argparse
import math

from pydantic import ValidationError

from sloshless.controller.payload import Payload, PayloadObject
from sloshless.controller.slosh import SloshParams
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import GoalSpec, Scenario, format_validation_error


def tea_tray() -> Payload:
    """The payload: positions in the tray frame (x forward, y left), m; masses empty, kg."""
    return Payload(objects=(
        PayloadObject(name="mug", shape="cylinder", radius=0.04, height=0.095, mass=0.30,
                      friction=0.6, position=(-0.07, 0.05), fill_height=0.07),
        PayloadObject(name="tin", shape="box", size=(0.10, 0.08, 0.06), mass=0.25,
                      friction=0.4, position=(-0.06, -0.06)),
        PayloadObject(name="coaster", shape="cylinder", radius=0.05, height=0.005, mass=0.02,
                      friction=0.7, position=(0.07, 0.0)),
        PayloadObject(name="glass", shape="cylinder", radius=0.03, height=0.12, mass=0.15,
                      friction=0.5, on="coaster", position=(0.0, 0.0), fill_height=0.09),
    ))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="baseline", choices=["baseline", "nmpc"])
    args = parser.parse_args()

    payload = tea_tray()
    print(f"payload: {', '.join(payload.names)}, {payload.total_mass:.3f} kg with water")
    for liquid in payload.liquids():                    # the containers of water
        slosh = SloshParams.from_cup(liquid.cup)        # the pendulum of its first slosh mode
        print(f"  {liquid.name}: freeboard {1e3 * slosh.freeboard:.0f} mm, first slosh mode "
              f"{slosh.omega_n / (2 * math.pi):.2f} Hz (pendulum {1e3 * slosh.length:.0f} mm)")

    scenario = Scenario(
        name="tea-tray", payload=payload, controller=args.controller, duration=10.0,
        goals=[GoalSpec(position=(1.2, 0.2, 0.78), yaw=0.0, timeout=8.0)],   # world, m and rad
    )
    result = run_scenario(scenario)
    goal = result.goals[0]
    print(f"{result.controller}: reached {goal.reached} in {goal.time_s:.2f} s, "
          f"spilled {result.spilled}, min spill margin {result.min_spill_margin:.2f}")
    for obj in result.objects:
        print(f"  {obj.name:>7}: slid {1e3 * obj.max_slip_m:.2f} mm, "
              f"tilted {obj.max_tilt_deg:.2f} deg, fell {obj.fell}")

    # A payload that does not fit is refused in one line naming the object and the field.
    try:
        Payload.model_validate([{"name": "pot", "radius": 0.2, "height": 0.2, "mass": 1.0,
                                 "friction": 0.5, "position": [0.0, 0.0]}])
    except ValidationError as exc:                      # as `sim run` reports a bad file
        print(f"refused: {format_validation_error(exc)}")


if __name__ == "__main__":
    main()
