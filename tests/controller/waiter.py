"""The waiter scenario's payload (a cup of water, a bottle, and an espresso cup on a saucer) as a
list of object dicts, for the controller tests: they build it from controller/ alone, without
the scenario loader."""

from __future__ import annotations

WAITER = [
    {"name": "left", "shape": "cylinder", "radius": 0.035, "height": 0.1, "mass": 0.05,
     "friction": 0.5, "position": (-0.09, 0.06), "fill_height": 0.07},
    {"name": "bottle", "shape": "cylinder", "radius": 0.035, "height": 0.255, "mass": 0.827,
     "friction": 0.26, "position": (-0.09, -0.06)},
    {"name": "saucer", "shape": "cylinder", "radius": 0.065, "height": 0.012, "mass": 0.15,
     "friction": 0.4, "position": (0.065, 0.0)},
    {"name": "espresso", "shape": "cylinder", "radius": 0.03, "height": 0.07, "mass": 0.08,
     "friction": 0.35, "position": (0.0, 0.0), "on": "saucer", "fill_height": 0.045},
]
