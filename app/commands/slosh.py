"""``sloshless slosh``: the water's response to a horizontal acceleration step of a level cup.

The cup stands level; at t = 0 it starts accelerating horizontally (along the cup's x) at
``--accel`` m/s^2 and keeps doing so for ``--duration`` s (simulated). The slosh pendulum
(:mod:`controller.slosh`) is stepped at ``--dt``; the result is one JSON object (``--json``) or a
short table. Strict JSON: ``peak_wall_rise_m`` is ``null`` once the surface has passed vertical
(an infinite rise), and ``min_spill_margin`` is floored at -1e6.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
from pydantic import ValidationError

from sloshless.app.commands._args import finite_number
from sloshless.controller.cup import GRAVITY, CupConfig
from sloshless.controller.nonprehensile import contact_margins
from sloshless.controller.slosh import SloshParams, SloshSimulator
from sloshless.controller.validation import error_message

#: CupConfig field -> the option that sets it (for error messages).
_FLAGS = {"radius": "--radius", "height": "--height", "fill_height": "--fill", "mass": "--mass",
          "friction": "--friction", "damping_ratio": "--damping"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "slosh",
        help="slosh response of a level cup to a horizontal acceleration step",
        description="Apply a horizontal acceleration step to a level cup and simulate the "
        "water's first slosh mode (damped spherical pendulum).",
    )
    p.add_argument("--radius", default="0.035", metavar="M", help="cup inner radius, m")
    p.add_argument("--height", default="0.10", metavar="M", help="cup inner height, m")
    p.add_argument("--fill", default="0.07", metavar="M", help="water depth, m")
    p.add_argument("--accel", default="2.0", metavar="MPS2",
                   help="horizontal acceleration step, m/s^2")
    p.add_argument("--damping", default=None, metavar="ZETA",
                   help="slosh damping ratio (default: viscous boundary-layer estimate)")
    p.add_argument("--mass", default="0.05", metavar="KG", help="empty cup mass, kg")
    p.add_argument("--friction", default="0.5", metavar="MU", help="cup-tray friction")
    p.add_argument("--duration", default="5.0", metavar="S", help="simulated time, s")
    p.add_argument("--dt", default="0.001", metavar="S", help="integration step, s")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _cup(args: argparse.Namespace) -> CupConfig:
    values = {
        "radius": finite_number(args.radius, "--radius"),
        "height": finite_number(args.height, "--height"),
        "fill_height": finite_number(args.fill, "--fill"),
        "mass": finite_number(args.mass, "--mass"),
        "friction": finite_number(args.friction, "--friction"),
        "damping_ratio": finite_number(args.damping, "--damping"),
    }
    try:
        cup = CupConfig(**values)
    except ValidationError as exc:
        err = exc.errors()[0]
        if not err["loc"]:  # the model check: fill below the rim
            raise ValueError(
                f"--fill ({values['fill_height']} m) must be below --height "
                f"({values['height']} m)"
            ) from None
        flag = _FLAGS.get(str(err["loc"][0]), str(err["loc"][0]))
        raise ValueError(f"{flag}: {error_message(err)}") from None
    if cup.fill_height <= 0.0:
        raise ValueError("--fill: the cup needs water (fill > 0)")
    try:
        SloshParams.from_cup(cup)
    except ValueError as exc:  # e.g. too shallow for the viscous damping estimate
        text = str(exc).replace("cup.fill_height", "--fill").replace("damping_ratio", "--damping")
        raise ValueError(text) from None
    return cup


def step_response(cup: CupConfig, accel: float, duration: float, dt: float) -> dict:
    """Simulate the step; returns the figures the command prints (units in the key names)."""
    params = SloshParams.from_cup(cup)
    sim = SloshSimulator(params)
    f_cup = np.array([accel, 0.0, GRAVITY])
    peak_deg, peak_rise, first_spill = 0.0, 0.0, None
    n = max(1, round(duration / dt))
    for k in range(n):
        sim.step(dt, f_cup)
        peak_deg = max(peak_deg, sim.angle_deg)
        peak_rise = max(peak_rise, sim.wall_rise_m)
        if sim.spilled and first_spill is None:
            first_spill = (k + 1) * dt
    margins = contact_margins(f_cup, cup)  # quasi-static: the cup's own centre of mass
    return {
        "natural_frequency_hz": params.frequency_hz,
        "period_s": params.period_s,
        "damping_ratio": params.damping_ratio,
        "pendulum_length_m": params.length,
        "slosh_mass_kg": params.slosh_mass,
        "water_mass_kg": cup.water_mass,
        "accel_mps2": accel,
        "static_tilt_deg": math.degrees(math.atan2(abs(accel), GRAVITY)),
        "peak_slosh_deg": peak_deg,
        "final_slosh_deg": sim.angle_deg,
        "peak_wall_rise_m": peak_rise if math.isfinite(peak_rise) else None,
        "freeboard_m": params.freeboard,
        "min_spill_margin": max(sim.min_spill_margin, -1e6),
        "spilled": sim.spilled,
        "spill_count": sim.spill_count,
        "first_spill_s": first_spill,
        "cup_slides": bool(margins.slip < 0),
        "cup_tips": bool(margins.tip < 0),
        "duration_s": n * dt,
        "dt_s": dt,
        "cup": cup.model_dump(),
    }


def run(args: argparse.Namespace) -> int:
    cup = _cup(args)
    accel = finite_number(args.accel, "--accel")
    duration = finite_number(args.duration, "--duration")
    dt = finite_number(args.dt, "--dt")
    if duration <= 0 or duration > 600:
        raise ValueError(f"--duration must be in (0, 600] s, got {duration}")
    if dt <= 0 or dt > 0.05 or dt > duration:
        raise ValueError(f"--dt must be in (0, 0.05] s and at most --duration, got {dt}")
    if abs(accel) > 100.0:
        raise ValueError(f"--accel must be within +-100 m/s^2, got {accel}")
    out = step_response(cup, accel, duration, dt)
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return 0
    for key, value in out.items():
        if key == "cup":
            continue
        shown = f"{value:.6g}" if isinstance(value, float) else value
        print(f"{key:22s} {shown}")
    return 0
