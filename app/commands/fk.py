"""``sloshless fk``: forward kinematics of the arm at given joint angles."""

from __future__ import annotations

import argparse
import json

from sloshless.controller.kinematics import TRAY_FRAME, default_model, rotation_to_quat_wxyz


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fk", help="end-effector and tray pose for the arm's joint angles (rad)")
    p.add_argument("q", nargs="*", type=float,
                   help="one angle per arm joint, rad, root to tip (default: home)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    model = default_model()
    q = args.q or [float(v) for v in model.home]
    out = {"q": q, "manipulability": model.manipulability(q)}
    for frame in (model.ee_frame, TRAY_FRAME):
        p, R = model.arm_fk(q, frame)
        out[frame] = {"position_m": p.round(6).tolist(),
                      "quaternion_wxyz": rotation_to_quat_wxyz(R).round(6).tolist(),
                      "frame": model.arm_base_frame}
    print(json.dumps(out, indent=2))
    return 0
