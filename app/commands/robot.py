"""``sloshless robot check [FILE] [--json]``: load a robot description file and say what it is.

Prints the robot's name, base kind and limits, the arm's joints root to tip with their limits and
home, the collision spheres, the tray's pose at home and the box it can be carried in
(``--json``: one object, the body of ``GET /api/robot`` and the ``file`` read). A bad file: one
line naming the file and the field on stderr, exit 2. A file that loads with a warning (meshes
not found) prints the warning on stderr and exits 0.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings

from sloshless.app.commands._args import ROBOT_ENV, robot_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="robot description files: check one",
                       description="Robot description files (a YAML beside the arm's URDF).")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    check = actions.add_parser(
        "check", help="load a robot file and print its joints, limits, base, spheres, tray",
        description="Load a robot description file, check it against its URDF and print what "
        "it describes; exit 2 with one line naming the field on a bad file.")
    check.add_argument("file", nargs="?", metavar="FILE",
                       help=f"robot description file (default: ${ROBOT_ENV}, else "
                       "controller/data/robots/jackal-j2n6s300.yaml)")
    check.add_argument("--json", action="store_true", help="print one JSON object")
    check.set_defaults(func=run_check)


def _num(x: float | None, digits: int = 4) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _text(body: dict) -> str:
    base, arm, tray = body["base"], body["arm"], body["tray"]
    lines = [f"robot {body['name']}"]
    outline = ""
    if base["footprint"]:
        outline = (f", footprint {base['footprint'][0]:.3f} x {base['footprint'][1]:.3f} m, "
                   f"height {base['height']:.3f} m")
    lines.append(f"base: {base['kind']}{outline}")
    if base["limits"]:
        lim = base["limits"]
        lines.append("  limits: " + "; ".join(
            f"{k} {lim[k]['linear']:g} {u}, {lim[k]['angular']:g} {a}"
            for k, u, a in (("speed", "m/s", "rad/s"), ("acceleration", "m/s^2", "rad/s^2"),
                            ("jerk", "m/s^3", "rad/s^3"))))
    mount = arm["mount"]
    lines.append(f"arm: {arm['urdf']}, {arm['root_link']} -> {arm['tip_link']}, "
                 f"{arm['n_joints']} joints; mount at {_vec(mount['position_m'])} m in base_link")
    width = max(len(j["name"]) for j in arm["joints"])
    lines.append(f"  {'joint':<{width}}  {'type':<10}  {'lower':>8}  {'upper':>8}  "
                 f"{'vel':>7}  {'acc':>6}  {'jerk':>6}  {'home':>8}   (rad, rad/s, ...)")
    for j in arm["joints"]:
        kind = "continuous" if j["continuous"] else "revolute"
        lines.append(f"  {j['name']:<{width}}  {kind:<10}  {_num(j['lower']):>8}  "
                     f"{_num(j['upper']):>8}  {j['velocity']:7.4f}  {j['acceleration']:6.2f}  "
                     f"{j['jerk']:6.1f}  {j['home']:8.4f}")
    lines.append(f"spheres: {body['spheres']}")
    home = tray["at_home"]
    lines.append(f"tray at home: {_vec(home['position_m'])} m in base_link, quaternion wxyz "
                 f"{_vec(home['quaternion_wxyz'])}, tilt {tray['tilt_at_home_deg']:.4f} deg; "
                 f"size {_vec(tray['size_m'], 3)} m, {tray['mass_kg']:g} kg")
    reach = tray["reach"]
    lines.append(f"tray reach: {_vec(reach['lower_m'], 3)} to {_vec(reach['upper_m'], 3)} m in "
                 "base_link (level, ahead of the arm's root, above the base)")
    return "\n".join(lines)


def _vec(values, digits: int = 4) -> str:
    return "[" + ", ".join(f"{v:.{digits}f}" for v in values) + "]"


def run_check(args: argparse.Namespace) -> int:
    from sloshless.app.schemas.robot import RobotResponse
    from sloshless.controller.robot_description import RobotFileWarning, load_robot_description

    path = args.file if args.file is not None else robot_file(None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RobotFileWarning)
        desc = load_robot_description(path)
    for w in caught:
        if not issubclass(w.category, RobotFileWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    for note in desc.warnings:
        print(f"sloshless robot: warning: {note}", file=sys.stderr)
    body = RobotResponse.of(desc).model_dump()
    body["file"] = str(path)
    if args.json:
        print(json.dumps(body, indent=2, allow_nan=False))
    else:
        print(_text(body))
    return 0
