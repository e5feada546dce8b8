"""Watch the telemetry stream over the WebSocket while the robot carries the cup to a goal.

``/ws/telemetry`` sends one JSON frame per control tick (up to the service's telemetry rate): the
same :class:`app.schemas.TelemetryFrame` as ``GET /api/state`` (base, arm, tray, every object and
its water, the controller, the active goal, obstacles). With a token the client passes it as the
subprotocols ``["bearer", token]`` (or as ``?token=...``). A client that reads too slowly is
skipped frames, never slows the loop.

Run from the repository root, against a running service or one of its own::

    .venv/bin/python examples/05_websocket_telemetry.py --url http://127.0.0.1:8000 [--token T]
    .venv/bin/python examples/05_websocket_telemetry.py --start
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import httpx
from _service import add_arguments, checked, service
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    parser.add_argument("--seconds", type=float, default=30.0,
                        help="stop listening after this long at most, s")
    args = parser.parse_args()

    with service(args) as svc:
        ws_url = svc.url.replace("http", "ws", 1) + "/ws/telemetry"
        protocols = ["bearer", svc.token] if svc.token else None
        try:
            ws = connect(ws_url, subprotocols=protocols)
        except InvalidStatus as exc:                    # a missing or wrong token: HTTP 403
            sys.exit(f"{ws_url}: refused ({exc.response.status_code}): missing or wrong token")
        with ws:
            first = json.loads(ws.recv(timeout=10.0))
            x, y, z = first["tray"]["position"]             # world frame, m
            print(f"frame {first['seq']}: tray at ({x:.3f}, {y:.3f}, {z:.3f}) m, "
                  f"objects {[o['name'] for o in first['objects']]}")
            # something to watch: a goal 0.4 m ahead, over REST
            r = checked(httpx.post(f"{svc.url}/api/goals", headers=svc.headers, timeout=30.0,
                                   json={"position": [x + 0.4, y, z - 0.03], "yaw": 0.0}))
            gid, seen, last_print = r.json()["id"], 0, 0.0
            deadline = time.monotonic() + args.seconds
            while time.monotonic() < deadline:
                f = json.loads(ws.recv(timeout=10.0))
                seen += 1
                goal = f["goal"]                        # the latest goal and its status
                if f["t"] - last_print >= 0.25:         # print 4 frames per simulated second
                    last_print = f["t"]
                    slosh = max((o["water"]["slosh_deg"] for o in f["objects"] if o["water"]),
                                default=0.0)
                    print(f"  seq {f['seq']:6d} t {f['t']:7.2f} s  goal "
                          f"{goal['status'] if goal else '-':>8}  tray speed "
                          f"{f['tray']['speed_mps']:.2f} m/s  slosh {slosh:5.2f} deg  "
                          f"controller {f['controller']['name']} {f['controller']['status']}")
                if goal is not None and goal["id"] == gid and goal["status"] not in (
                        "pending", "active"):           # reached, failed, ...: it has ended
                    break
        status = checked(httpx.get(f"{svc.url}/api/goals/{gid}", headers=svc.headers)).json()[
            "status"]
        print(f"{seen} frames received; goal {gid}: {status}")


if __name__ == "__main__":
    main()
