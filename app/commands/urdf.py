"""``sloshless urdf``: write the whole robot's URDF for a robot config."""

from __future__ import annotations

import argparse
from pathlib import Path

from sloshless.controller.kinematics import shipped_urdf_path
from sloshless.controller.robot_config import load_robot_config
from sloshless.controller.urdf_builder import build_urdf


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("urdf", help="write the robot URDF (Jackal + j2n6s300 + tray)")
    p.add_argument("--config", type=Path, help="robot YAML (default: the shipped robot.yaml)")
    p.add_argument("--out", type=Path, help="output file (default: stdout); "
                   "'shipped' rewrites controller/data/sloshless_robot.urdf")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    text = build_urdf(load_robot_config(args.config))
    if args.out is None:
        print(text, end="")
        return 0
    out = shipped_urdf_path() if str(args.out) == "shipped" else args.out
    try:
        out.write_text(text)
    except OSError as exc:
        raise ValueError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    print(f"wrote {out}")
    return 0
