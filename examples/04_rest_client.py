"""Drive the robot over the REST API: send a goal, follow it, read the telemetry.

``sloshless serve`` (the pybullet twin by default, or a real robot over rosbridge) takes goals at
``POST /api/goals``: the tray frame origin in the world (m) and a heading (rad), carried level. A
goal is ``pending`` while its controller is built or its path planned, then ``active``, then
``reached`` (or ``failed`` with a reason, ``canceled``, ``aborted`` by an e-stop).
``GET /api/state`` answers the latest telemetry frame (the same JSON as the WebSocket's). With a
token (``SLOSHLESS_TOKEN``), every route but ``/api/health`` needs ``Authorization: Bearer``.

Run from the repository root, against a service you started (``make run``)::

    .venv/bin/python examples/04_rest_client.py --url http://127.0.0.1:8000 [--token T]

or let the example start one of its own (the baseline controller, a random token)::

    .venv/bin/python examples/04_rest_client.py --start
"""

from __future__ import annotations

import argparse
import time

import httpx
from _service import add_arguments, checked, service


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    parser.add_argument("--dx", type=float, default=0.5,
                        help="how far ahead of where the tray is now to send it, m (world x)")
    parser.add_argument("--controller",
                        help="nmpc, baseline, rl or rl-water (default: the service's)")
    args = parser.parse_args()

    with service(args) as svc, httpx.Client(base_url=svc.url, headers=svc.headers,
                                            timeout=30.0) as http:
        health = http.get("/api/health").json()
        print(f"service {health['status']}, bridge {health['bridge']['name']}, "
              f"loop at {health['loop']['measured_hz']:.0f} Hz")

        frame = checked(http.get("/api/state")).json()      # where the tray is now
        x, y, z = frame["tray"]["position"]
        goal = {"position": [x + args.dx, y, z - 0.03], "yaw": 0.0}
        if args.controller:
            goal["controller"] = args.controller
        gid = checked(http.post("/api/goals", json=goal)).json()["id"]  # 422 names the field
        print(f"goal {gid} sent: tray to {[round(v, 3) for v in goal['position']]} m")

        deadline = time.monotonic() + 120.0
        while True:
            g = checked(http.get(f"/api/goals/{gid}")).json()
            f = checked(http.get("/api/state")).json()
            margin = min((o["water"]["spill_margin"] for o in f["objects"] if o["water"]),
                         default=1.0)                  # 1 calm, <= 0 spilled
            print(f"  t {f['t']:7.2f} s  {g['status']:>8}  tray x {f['tray']['position'][0]:.3f} m"
                  f"  speed {f['tray']['speed_mps']:.2f} m/s  spill margin {margin:.2f}")
            if g["status"] not in ("pending", "active") or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        print(f"goal {gid}: {g['status']}" + (f" ({g['reason']}: {g['message']})"
                                              if g["reason"] else ""))
        history = http.get("/api/goals").json()        # every goal still remembered
        print(f"goals remembered: {[(h['id'], h['status']) for h in history]}")


if __name__ == "__main__":
    main()
