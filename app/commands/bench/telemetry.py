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
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from app.commands._args import error
from app.commands.bench._report import report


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


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_telemetry(args: argparse.Namespace) -> int:
    if not 1 <= args.clients <= 1000:
        return error("bench telemetry", "--clients must be between 1 and 1000")
    if not 1.0 <= args.seconds <= 600.0:
        return error("bench telemetry", "--seconds must be between 1 and 600")
    if not 0.0 < args.hz <= 200.0:
        return error("bench telemetry", "--hz must be in (0, 200]")
    data_dir = Path(tempfile.mkdtemp(prefix="sloshless-bench-"))
    port = _free_port()
    dropped = ("SLOSHLESS_TOKEN", "SLOSHLESS_HOST", "SLOSHLESS_PORT", "SLOSHLESS_CONFIG_FILE")
    env = {k: v for k, v in os.environ.items() if k not in dropped}
    env |= {"SLOSHLESS_DATA_DIR": str(data_dir), "SLOSHLESS_TELEMETRY_HZ": str(args.hz),
            "SLOSHLESS_CONTROLLER": "baseline",
            "SLOSHLESS_RECORDING__ENABLED": "false" if args.no_recording else "true"}
    exe = Path(sys.executable).with_name("sloshless")
    cmd = [str(exe), "serve", "--port", str(port)]
    cmd += ["--viser-port", str(_free_port())] if args.viewer else ["--no-viewer"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=env)
    try:
        out = asyncio.run(_measure(args, port, proc))
    except RuntimeError as exc:
        return error("bench telemetry", str(exc))
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
        shutil.rmtree(data_dir, ignore_errors=True)
    return report(out)


async def _measure(args: argparse.Namespace, port: int, proc: subprocess.Popen) -> dict:
    import httpx

    base = f"http://127.0.0.1:{port}"
    async with httpx.AsyncClient(base_url=base, timeout=30.0) as http:
        deadline = time.monotonic() + 120.0
        while True:
            if proc.poll() is not None:
                raise RuntimeError("the service exited: " + proc.stderr.read()[-2000:])
            try:
                if (await http.get("/api/health")).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("the service did not start within 120 s")
            await asyncio.sleep(0.2)
        mover = asyncio.create_task(_keep_moving(http)) if args.moving else None
        await asyncio.sleep(2.0)  # let start-up settle (imports, warm-up)
        idle = await _watch_loop(http, args.seconds, proc.pid)
        clients = [_Client(f"ws://127.0.0.1:{port}/ws/telemetry") for _ in range(args.clients)]
        tasks = [asyncio.create_task(c.run()) for c in clients]
        await asyncio.sleep(2.0)  # every client connected and receiving
        for c in clients:
            c.mark()
        t0 = time.monotonic()
        loaded = await _watch_loop(http, args.seconds, proc.pid)
        elapsed = time.monotonic() - t0
        rates = [c.since_mark() / elapsed for c in clients]
        frames = sum(c.frames for c in clients)
        nbytes = sum(c.bytes for c in clients)
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        if mover is not None:
            mover.cancel()
            await asyncio.gather(mover, return_exceptions=True)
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


class _Client:
    """One WebSocket client counting frames (and checking they come in order)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.frames = self.bytes = self.out_of_order = 0
        self._mark = 0
        self._last_seq = -1
        self.closed = False

    async def run(self) -> None:
        from websockets.asyncio.client import connect

        try:
            async with connect(self.url, compression=None, max_size=None) as ws:
                async for text in ws:
                    seq = json.loads(text)["seq"]
                    if seq <= self._last_seq:
                        self.out_of_order += 1
                    self._last_seq = seq
                    self.frames += 1
                    self.bytes += len(text)
        except asyncio.CancelledError:
            raise
        except Exception:
            self.closed = True

    def mark(self) -> None:
        self._mark = self.frames

    def since_mark(self) -> int:
        return self.frames - self._mark


def _cpu_s(pid: int) -> float:
    """CPU time (user + system) the process has used, s (Linux /proc; 0 elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def _watch_loop(http, seconds: float, pid: int) -> dict[str, Any]:
    """``/api/health`` read every second for ``seconds``: the loop's lateness over the time,
    and the service's CPU use (% of one core)."""
    p95, worst, hz = [], [], []
    first = None
    last = None
    cpu0, t0 = _cpu_s(pid), time.monotonic()
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        await asyncio.sleep(1.0)
        loop = (await http.get("/api/health")).json()["loop"]
        first = first or loop
        last = loop
        p95.append(loop["late_ms_p95"])
        worst.append(loop["late_ms_max"])
        hz.append(loop["measured_hz"])
    cpu = 100.0 * (_cpu_s(pid) - cpu0) / (time.monotonic() - t0)
    return {"late_ms_p95_median": float(np.median(p95)), "late_ms_p95_worst": float(max(p95)),
            "late_ms_max": float(max(worst)), "measured_hz_median": float(np.median(hz)),
            "overruns": int(last["overruns"] - first["overruns"]), "samples": len(p95),
            "service_cpu_percent": cpu}


async def _keep_moving(http) -> None:
    """Goals back and forth (baseline), each sent when the last one ended."""
    goals = ([1.5, -0.14, 0.75], [0.6, -0.14, 0.75])
    i = 0
    while True:
        r = await http.post("/api/goals", json={"position": goals[i % 2], "controller":
                                                 "baseline"})
        gid = r.json().get("id")
        i += 1
        while gid is not None:
            await asyncio.sleep(0.2)
            if (await http.get(f"/api/goals/{gid}")).json()["status"] not in ("pending",
                                                                              "active"):
                break
