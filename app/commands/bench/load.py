"""``sloshless bench load``: the service under load, for a bounded time, or a soak.

Starts ``sloshless serve --scenario waiter`` (the twin; no 3D view unless ``--viewer``; recording
on, into a temporary data directory; the other ``SLOSHLESS_*`` settings of the environment apply,
except the token, host, port and config file) on a free loopback port, and:

1. waits for the first goal (the scenario's) to start: its controller built, cold or cached;
2. then, for ``--seconds`` (default 60) or ``--minutes`` (a soak):
   - keeps goals going back and forth between the scenario's goal and where the tray started
     (``POST /api/goals``, each followed with ``GET`` to its end; ``--controller``, default
     nmpc), every outcome kept;
   - ``--rest-clients`` threads hammer ``GET /api/state`` (each request's latency kept);
   - ``--ws-clients`` WebSocket clients on ``/ws/telemetry`` count their frames (in a process
     of their own, as browsers are, so that they never hold the interpreter of the bench's REST
     and goal clients, whose latencies it measures);
   - ``--hogs`` processes spin a core each;
   - every ``--sample-s``: ``/api/health``, the service's resident memory, threads and open
     files (``/proc`` of the serve process and its children), the recordings directory, the
     goal database's ``PRAGMA integrity_check``;
3. stops the load (a goal still running is canceled), stops the service, and checks that every
   goal it posted is in the goal history (``sloshless.db``) with the status it ended with, and
   counts the faults the service recorded (watchdog trips among them).

The loop's lateness over the run is the difference of two readings of ``/api/health``'s
``loop.since_start`` histogram (taken as the load starts and as it ends). Prints one JSON
object; with ``--targets`` exits 1 when the issue's targets are missed (named on stderr): loop
lateness p99 <= 2 ms, 0 overruns, 0 aborted goals, REST p99 <= 50 ms; for a soak also resident
memory growth < 5 %, no thread or open-file leak, recordings within their limits and a consistent
goal history.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from typing import Any, get_args

import numpy as np

from sloshless.app.commands._args import error
from sloshless.app.commands.bench._report import load_scenarios, progress, report
from sloshless.app.commands.bench._service import (
    GoalDriver,
    Service,
    ServiceError,
    WsClient,
    WsCrowd,
    cpu_s,
)

COMMAND = "bench load"
DEFAULT_SECONDS = 60.0
#: Seconds under load before the service's footprint is taken as its start (at most).
FOOTPRINT_WARMUP_MAX_S = 60.0


def register(bench_sub: argparse._SubParsersAction) -> None:
    from sloshless.sims.scenario import ControllerName

    p = bench_sub.add_parser(
        "load", help="the service under load (goals, REST and WebSocket clients, CPU hogs): "
        "loop lateness, goals, REST latency, frame rates; --minutes: a soak",
        description="Start sloshless serve on the twin, keep goals going back and forth under "
        "REST, WebSocket and CPU load for a bounded time, and report the control loop's "
        "lateness, overruns and watchdog trips, the goals' outcomes, REST latency, WebSocket "
        "frame rates, and the service's memory, threads, open files, recordings and goal "
        "history over the run.")
    length = p.add_mutually_exclusive_group()
    length.add_argument("--seconds", type=float, help=f"length of the run under load, s "
                        f"(default {DEFAULT_SECONDS:g})")
    length.add_argument("--minutes", type=float, help="a soak: the same load for this many "
                        "minutes (adds the soak's targets)")
    p.add_argument("--controller", default="nmpc", choices=get_args(ControllerName),
                   help="controller of the goals (default nmpc)")
    p.add_argument("--scenario", default="waiter",
                   help="scenario (shipped name or YAML) the twin starts from; its first goal "
                   "is one end of the back and forth (default waiter)")
    p.add_argument("--rest-clients", type=int, default=4,
                   help="threads hammering GET /api/state (default 4)")
    p.add_argument("--ws-clients", type=int, default=50,
                   help="WebSocket telemetry clients (default 50)")
    p.add_argument("--hogs", type=int, default=1, help="CPU hog processes (default 1)")
    p.add_argument("--sample-s", type=float, default=5.0,
                   help="interval of the health, memory and recordings samples, s (default 5)")
    p.add_argument("--footprint-warmup-s", type=float,
                   help="time under load before the memory/threads/files start figure, s "
                   f"(default: a quarter of the run, at most {FOOTPRINT_WARMUP_MAX_S:g} s)")
    p.add_argument("--start-timeout-s", type=float, default=900.0,
                   help="longest wait for the first goal to start (its controller built, "
                   "minutes for the NMPC on a cold cache), s (default 900)")
    p.add_argument("--recording-file-mb", type=float,
                   help="recording.max_file_bytes for the service, MB (default: the setting's "
                   "default)")
    p.add_argument("--recording-total-mb", type=float,
                   help="recording.max_total_bytes for the service, MB (default: the "
                   "setting's default)")
    p.add_argument("--viewer", action="store_true", help="also run the viser 3D view")
    p.add_argument("--keep-data", action="store_true",
                   help="keep the service's data directory (its path is in the report)")
    p.add_argument("--targets", action="store_true",
                   help="exit 1 when the issue's targets are missed (named on stderr)")
    p.add_argument("--json", action="store_true", help="print one JSON object (the default)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run_load)


def _check(args: argparse.Namespace) -> tuple[float, bool]:
    """The run's length (s) and whether it is a soak.

    Raises:
        ValueError: a flag out of range (one line naming it).
    """
    if args.minutes is not None:
        if not 0.05 <= args.minutes <= 1440.0:
            raise ValueError("--minutes must be between 0.05 and 1440")
        seconds, soak = args.minutes * 60.0, True
    else:
        seconds = DEFAULT_SECONDS if args.seconds is None else args.seconds
        if not 1.0 <= seconds <= 3600.0:
            raise ValueError("--seconds must be between 1 and 3600")
        soak = False
    for flag, value, hi in (("--rest-clients", args.rest_clients, 64),
                            ("--ws-clients", args.ws_clients, 1000), ("--hogs", args.hogs, 16)):
        if not 0 <= value <= hi:
            raise ValueError(f"{flag} must be between 0 and {hi}")
    if not 0.5 <= args.sample_s <= 600.0:
        raise ValueError("--sample-s must be between 0.5 and 600")
    if args.footprint_warmup_s is not None and not 0.0 <= args.footprint_warmup_s < seconds:
        raise ValueError("--footprint-warmup-s must be >= 0 and shorter than the run")
    if not 1.0 <= args.start_timeout_s <= 7200.0:
        raise ValueError("--start-timeout-s must be between 1 and 7200")
    for flag, mb in (("--recording-file-mb", args.recording_file_mb),
                     ("--recording-total-mb", args.recording_total_mb)):
        if mb is not None and not 1.0 <= mb <= 1e6:
            raise ValueError(f"{flag} must be between 1 and 1000000 (MB)")
    return seconds, soak


def run_load(args: argparse.Namespace) -> int:
    try:
        seconds, soak = _check(args)
        (scenario,) = load_scenarios(args.scenario)
        import httpx  # the test extra's: say so before starting anything
    except ValueError as exc:
        return error(COMMAND, str(exc))
    except ImportError:
        return error(COMMAND, "needs httpx: pip install 'sloshless[test]'")
    from sloshless.app.main import GOAL_DB  # the goal database's name in the data directory
    from sloshless.app.settings import RecordingSettings

    defaults = RecordingSettings()
    limits = {"max_file_bytes": round(args.recording_file_mb * 1e6) if args.recording_file_mb
              else defaults.max_file_bytes,
              "max_total_bytes": round(args.recording_total_mb * 1e6)
              if args.recording_total_mb else defaults.max_total_bytes}
    goal = scenario.goals[0]
    env = {"SLOSHLESS_CONTROLLER": args.controller, "SLOSHLESS_RECORDING__ENABLED": "true",
           "SLOSHLESS_RECORDING__MAX_FILE_BYTES": str(limits["max_file_bytes"]),
           "SLOSHLESS_RECORDING__MAX_TOTAL_BYTES": str(limits["max_total_bytes"])}
    warmup = (args.footprint_warmup_s if args.footprint_warmup_s is not None
              else min(FOOTPRINT_WARMUP_MAX_S, seconds / 4.0))
    plan = _Plan(seconds=seconds, soak=soak, footprint_warmup_s=warmup, limits=limits,
                 goal={"position": list(goal.position), "yaw": goal.yaw,
                       "timeout_s": goal.timeout, "controller": args.controller},
                 goal_db=GOAL_DB)
    try:
        with Service(["--scenario", args.scenario], env=env, viewer=args.viewer,
                     keep_data=args.keep_data) as svc:
            out = asyncio.run(_measure(args, plan, svc))
            out |= _after(svc, plan, out)
            if args.keep_data:
                out["data_dir"] = str(svc.data_dir)
    except ServiceError as exc:
        return error(COMMAND, str(exc))
    except httpx.HTTPError as exc:
        return error(COMMAND, f"the service did not answer: {type(exc).__name__}: {exc}")
    except KeyboardInterrupt:
        return error(COMMAND, "interrupted")
    from sloshless.app.load_probe import missed_targets

    missed = missed_targets(out, soak)
    out["targets"] = {"checked": bool(args.targets), "met": not missed, "missed": missed}
    report(out)
    if args.targets and missed:
        print(f"sloshless {COMMAND}: targets missed: " + "; ".join(missed), file=sys.stderr)
        return 1
    return 0


class _Plan:
    """What one run does (from the flags and the scenario)."""

    def __init__(self, seconds: float, soak: bool, footprint_warmup_s: float,
                 limits: dict[str, int], goal: dict[str, Any], goal_db: str) -> None:
        self.seconds = seconds
        self.soak = soak
        self.footprint_warmup_s = footprint_warmup_s
        self.limits = limits
        self.goal = goal
        self.goal_db = goal_db


async def _measure(args: argparse.Namespace, plan: _Plan, svc: Service) -> dict[str, Any]:
    import httpx

    from sloshless.app.load_probe import Hogs, RestHammer, loop_window, quantiles

    async with httpx.AsyncClient(base_url=svc.base_url, timeout=30.0) as http:
        ready_s = await svc.wait_ready(http)
        progress(args, f"bench load: service up in {ready_s:.1f} s; first goal ...")
        tray = (await http.get("/api/state")).json()["tray"]["position"]
        back = {**plan.goal, "position": [float(v) for v in tray], "yaw": 0.0}
        driver = GoalDriver(http, [plan.goal, back])
        await driver.first_started(args.start_timeout_s)
        started_s = time.monotonic() - svc.started_at
        progress(args, f"bench load: first goal started {started_s:.1f} s after start; "
                 f"load for {plan.seconds:g} s")
        hogs = Hogs(args.hogs)
        hammer = RestHammer(svc.base_url, args.rest_clients)
        crowd = WsCrowd(f"{svc.ws_url}/ws/telemetry", args.ws_clients)
        clients: list[WsClient] = []
        try:
            hogs.start()
            await asyncio.to_thread(crowd.start)
            first = (await http.get("/api/health")).json()["loop"]
            t0 = time.monotonic()
            cpu0, bench_cpu0 = _tree_cpu_s(svc.pid), time.process_time()
            driver.start()
            hammer.start()
            samples = await _sample_until(args, plan, svc, http, t0)
            last = (await http.get("/api/health")).json()["loop"]
            elapsed = time.monotonic() - t0
            cpu = 100.0 * (_tree_cpu_s(svc.pid) - cpu0) / elapsed
            bench_cpu = 100.0 * (time.process_time() - bench_cpu0) / elapsed
            end_sample = await asyncio.to_thread(_sample_disk, svc, plan)  # clients connected
            end_sample["t_s"] = elapsed
            clients = await asyncio.to_thread(crowd.stop)
            frames_each = [c.frames for c in clients]
        finally:
            await asyncio.to_thread(crowd.close)
            await asyncio.to_thread(hammer.stop)
            await driver.stop()
            hogs.stop()
    svc.check_alive()
    rates = [n / elapsed for n in frames_each]
    frames = sum(frames_each)
    outcomes = [o.as_dict() for o in driver.outcomes]
    statuses = [o["status"] for o in outcomes]
    errors = sorted({c.error for c in clients if c.error})
    return {
        "scenario": args.scenario, "controller": args.controller, "seconds": elapsed,
        "soak": plan.soak,
        "load": {"rest_clients": args.rest_clients, "ws_clients": args.ws_clients,
                 "hogs": args.hogs, "viewer": args.viewer, "recording": True},
        "service_ready_s": ready_s, "first_goal_started_s": started_s,
        "loop": loop_window(first, last, elapsed) | {
            "since_start": {k: last["since_start"][k] for k in
                            ("ticks", "overruns", "late_ms_p50", "late_ms_p99", "late_ms_max")},
            "measured_hz_min_1s": min((s["measured_hz"] for s in samples), default=None),
            "late_ms_max_1s_worst": max((s["late_ms_max_1s"] for s in samples), default=None)},
        "bridge_not_ok_samples": sum(not s["bridge_ok"] for s in samples),
        "health_degraded_samples": sum(s["status"] != "ok" for s in samples),
        "goals": {
            "posted": sum(o["id"] is not None for o in outcomes),
            **{k: statuses.count(k) for k in ("reached", "failed", "aborted", "canceled",
                                              "refused", "error")},
            "canceled_by_bench": sum(o["canceled_by_bench"] for o in outcomes),
            **quantiles([o["post_ms"] for o in outcomes], "post_ms"), "list": outcomes},
        "rest": hammer.figures(),
        "websocket": {
            "clients": args.ws_clients, "frames": frames,
            "per_client_hz_min": float(np.min(rates)) if rates else None,
            "per_client_hz_median": float(np.median(rates)) if rates else None,
            "per_client_hz_max": float(np.max(rates)) if rates else None,
            "disconnected": sum(c.closed for c in clients),
            "out_of_order_frames": sum(c.out_of_order for c in clients),
            "bytes_per_frame": sum(c.bytes for c in clients) / frames if frames else None,
            "errors": errors[:5]},
        "cpu_percent": {"service": cpu, "bench": bench_cpu, "hogs": 100.0 * args.hogs},
        "_samples": samples, "_end_sample": end_sample,
        "_posted": {o["id"]: o["status"] for o in outcomes if o["id"] is not None},
    }


async def _sample_until(args: argparse.Namespace, plan: _Plan, svc: Service, http: Any,
                        t0: float) -> list[dict[str, Any]]:
    """A sample every ``--sample-s`` until the run's end: the health's last second, the
    footprint, the recordings, the database's integrity."""
    import httpx

    samples = []
    t_end = t0 + plan.seconds
    k = 1
    while True:
        t_next = min(t0 + k * args.sample_s, t_end)
        await asyncio.sleep(max(0.0, t_next - time.monotonic()))
        if time.monotonic() >= t_end - 1e-3:
            return samples
        k += 1
        svc.check_alive()
        try:
            h = (await http.get("/api/health")).json()
        except httpx.HTTPError as exc:
            h = {"status": f"no answer: {type(exc).__name__}", "loop": {}, "bridge": {}}
        s = await asyncio.to_thread(_sample_disk, svc, plan)
        s |= {"t_s": time.monotonic() - t0, "status": h["status"],
              "measured_hz": h["loop"].get("measured_hz", 0.0),
              "late_ms_max_1s": h["loop"].get("late_ms_max", 0.0),
              "bridge_ok": bool(h["bridge"].get("ok", False)),
              "bridge_message": h["bridge"].get("message", "")}
        samples.append(s)
        progress(args, f"bench load: {s['t_s']:.0f}/{plan.seconds:.0f} s, loop "
                 f"{s['measured_hz']:.0f} Hz, RSS {s['rss_mib']:.0f} MiB, "
                 f"recordings {s['recordings']['bytes'] / 1e6:.1f} MB")


def _sample_disk(svc: Service, plan: _Plan) -> dict[str, Any]:
    from sloshless.app.load_probe import history_integrity, recordings_usage, resources

    return {**resources(svc.pid),
            "recordings": recordings_usage(svc.data_dir / "recordings"),
            "history_integrity": history_integrity(svc.data_dir / plan.goal_db)}


def _tree_cpu_s(pid: int) -> float:
    from sloshless.app.load_probe import process_tree

    return sum(cpu_s(p) for p in process_tree(pid))


def _footprint(samples: list[dict[str, Any]], end: dict[str, Any],
               warmup_s: float) -> dict[str, Any]:
    """The service's resident memory, threads and open files at the start (the first sample
    ``warmup_s`` or more into the load; the end itself in a run too short for one) and at the
    end, and the memory's growth."""
    start = next((s for s in samples if s["t_s"] >= warmup_s), end)
    growth = (100.0 * (end["rss_mib"] - start["rss_mib"]) / start["rss_mib"]
              if start["rss_mib"] else 0.0)
    return {"start_t_s": start["t_s"], "end_t_s": end["t_s"],
            "rss_mib_start": start["rss_mib"], "rss_mib_end": end["rss_mib"],
            "rss_mib_max": max(s["rss_mib"] for s in [*samples, end]),
            "rss_growth_percent": growth,
            "threads_start": start["threads"], "threads_end": end["threads"],
            "fds_start": start["fds"], "fds_end": end["fds"],
            "processes_start": start["processes"], "processes_end": end["processes"]}


def _after(svc: Service, plan: _Plan, measured: dict[str, Any]) -> dict[str, Any]:
    """Once the load is off: the service stopped, then its footprint over the run, the
    recordings against their limits, the faults it recorded and the goal history (the
    figures of ``measured`` that only fed these are taken out)."""
    from sloshless.app.load_probe import (
        check_history,
        recorded_faults,
        recordings_summary,
        recordings_usage,
    )

    samples, end = measured.pop("_samples"), measured.pop("_end_sample")
    posted = measured.pop("_posted")
    rc = svc.stop()
    rec_dir = svc.data_dir / "recordings"
    faults = recorded_faults(rec_dir)
    after_stop = recordings_usage(rec_dir)
    integrity = [s["history_integrity"] for s in [*samples, end]]
    history = check_history(svc.data_dir / plan.goal_db, posted)
    history["integrity_checks_during_run"] = len(integrity)
    history["integrity_failures_during_run"] = sum(i != "ok" for i in integrity)
    history["consistent"] = history["consistent"] and all(i == "ok" for i in integrity)
    return {
        "service_exit_code": rc, "watchdog_trips": faults["watchdog_trips"], "faults": faults,
        "service": _footprint(samples, end, plan.footprint_warmup_s),
        "recordings": recordings_summary([s["recordings"] | {"t_s": s["t_s"]}
                                          for s in [*samples, end]], after_stop, **plan.limits),
        "history": history,
        "samples": [{k: (v if k != "recordings" else
                         {"bytes": v["bytes"], "files": v["files"],
                          "largest_bytes": v["largest_bytes"]})
                     for k, v in s.items() if k != "history_integrity"}
                    for s in [*samples, end]],
    }
