"""``sloshless bench telemetry``: WebSocket fan-out under load, against a real service.

Starts ``sloshless serve`` (the twin, no 3D view unless ``--viewer``, recording on as by default
unless ``--no-recording``, into a temporary data directory; the other ``SLOSHLESS_*`` settings
of the environment apply, except the token, host, port and config file) on a free port, then
measures twice for ``--seconds`` each:
with no client (the loop's own lateness), and with ``--clients`` real WebSocket clients
(``websockets``) each counting the frames it receives. During each phase ``/api/health`` is read
every second (its lateness figures cover the last second, so the samples are back to back).
With ``--moving`` a goal is kept active the whole time (the baseline controller, back and forth),
so that the loop also commands motion.

Prints one JSON object: per-client frame rates (min / median / max, frames/s), bytes per frame,
clients dropped, and for each phase the loop's lateness p95 (median and worst one-second window)
and its worst tick (ms), its measured rate and overruns.
"""

from __future__ import annotations

import argparse
import asyncio
import time
from typing import Any

import numpy as np

from sloshless.app.commands._args import error
from sloshless.app.commands.bench._report import report
from sloshless.app.commands.bench._service import GoalDriver, Service, ServiceError, WsClient, cpu_s


def register(bench_sub: argparse._SubParsersAction) -> None:
    p = bench_sub.add_parser(
        "telemetry", help="WebSocket fan-out: per-client frame rate and control-loop lateness "
        "with N clients, against a real service",
        description="Start sloshless serve on a free port, connect N WebSocket clients to "
        "/ws/telemetry and report each client's frame rate and the control loop's lateness, "
        "with and without the clients.")
    p.add_argument("--clients", type=int, default=50, help="WebSocket clients (default 50)")
    p.add_argument("--seconds", type=float, default=10.0,
                   help="length of each measured phase, s (default 10)")
    p.add_argument("--hz", type=float, default=50.0, help="telemetry rate, Hz (default 50)")
    p.add_argument("--moving", action="store_true",
                   help="keep a goal active (baseline controller, back and forth)")
    p.add_argument("--viewer", action="store_true", help="also run the viser 3D view")
    p.add_argument("--no-recording", action="store_true",
                   help="run the service without its MCAP recording (to see what it costs)")
    p.add_argument("--json", action="store_true", help="print one JSON object (the default)")
    p.set_defaults(func=run_telemetry)


def run_telemetry(args: argparse.Namespace) -> int:
    if not 1 <= args.clients <= 1000:
        return error("bench telemetry", "--clients must be between 1 and 1000")
    if not 1.0 <= args.seconds <= 600.0:
        return error("bench telemetry", "--seconds must be between 1 and 600")
    if not 0.0 < args.hz <= 200.0:
        return error("bench telemetry", "--hz must be in (0, 200]")
    env = {"SLOSHLESS_TELEMETRY_HZ": str(args.hz), "SLOSHLESS_CONTROLLER": "baseline",
           "SLOSHLESS_RECORDING__ENABLED": "false" if args.no_recording else "true"}
    try:
        with Service(env=env, viewer=args.viewer) as svc:
            out = asyncio.run(_measure(args, svc))
    except ServiceError as exc:
        return error("bench telemetry", str(exc))
    return report(out)


async def _measure(args: argparse.Namespace, svc: Service) -> dict:
    import httpx

    async with httpx.AsyncClient(base_url=svc.base_url, timeout=30.0) as http:
        await svc.wait_ready(http)
        mover = None
        if args.moving:
            mover = GoalDriver(http, [{"position": p, "controller": "baseline"}
                                      for p in ([1.5, -0.14, 0.75], [0.6, -0.14, 0.75])])
            mover.start()
        await asyncio.sleep(2.0)  # let start-up settle (imports, warm-up)
        idle = await _watch_loop(http, args.seconds, svc.pid)
        clients = [WsClient(f"{svc.ws_url}/ws/telemetry") for _ in range(args.clients)]
        tasks = [asyncio.create_task(c.run()) for c in clients]
        await asyncio.sleep(2.0)  # every client connected and receiving
        for c in clients:
            c.mark()
        t0 = time.monotonic()
        loaded = await _watch_loop(http, args.seconds, svc.pid)
        elapsed = time.monotonic() - t0
        rates = [c.since_mark() / elapsed for c in clients]
        frames = sum(c.frames for c in clients)
        nbytes = sum(c.bytes for c in clients)
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        if mover is not None:
            await mover.stop()
    return {
        "clients": args.clients, "seconds": args.seconds, "telemetry_hz": args.hz,
        "moving": args.moving, "viewer": args.viewer, "recording": not args.no_recording,
        "per_client_hz_min": float(np.min(rates)),
        "per_client_hz_median": float(np.median(rates)),
        "per_client_hz_max": float(np.max(rates)),
        "clients_disconnected": sum(c.closed for c in clients),
        "out_of_order_frames": sum(c.out_of_order for c in clients),
        "bytes_per_frame": nbytes / frames if frames else 0.0,
        "loop_with_clients": loaded, "loop_without_clients": idle,
    }


async def _watch_loop(http, seconds: float, pid: int) -> dict[str, Any]:
    """``/api/health`` read every second for ``seconds``: the loop's lateness over the time,
    and the service's CPU use (% of one core)."""
    p95, worst, hz = [], [], []
    first = None
    last = None
    cpu0, t0 = cpu_s(pid), time.monotonic()
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        await asyncio.sleep(1.0)
        loop = (await http.get("/api/health")).json()["loop"]
        first = first or loop
        last = loop
        p95.append(loop["late_ms_p95"])
        worst.append(loop["late_ms_max"])
        hz.append(loop["measured_hz"])
    cpu = 100.0 * (cpu_s(pid) - cpu0) / (time.monotonic() - t0)
    return {"late_ms_p95_median": float(np.median(p95)), "late_ms_p95_worst": float(max(p95)),
            "late_ms_max": float(max(worst)), "measured_hz_median": float(np.median(hz)),
            "overruns": int(last["overruns"] - first["overruns"]), "samples": len(p95),
            "service_cpu_percent": cpu}
