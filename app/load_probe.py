"""What ``sloshless bench load`` does beside the service, without a simulator: CPU hogs, REST
clients hammering an endpoint, the service's processes read from ``/proc``, its recordings
directory and goal database read from disk, the loop's lateness over a window from two readings
of ``/api/health``, and the issue's targets.

The service is a black box: HTTP, and ``/proc`` of its process and its children (the control
loop may run in a process of its own).
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import sqlite3
import threading
import time
from collections import Counter
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sloshless.app.loop_stats import histogram_difference, histogram_quantile

#: The issue's targets for a load run (4 REST clients, 50 WebSocket clients, 1 CPU hog).
LATE_P99_MS_TARGET = 2.0
REST_P99_MS_TARGET = 50.0
#: A soak's: resident memory growth, and how many more threads / open files at the end than at
#: the start are taken as transient (a controller build's thread, a connection being closed),
#: not a leak.
RSS_GROWTH_PERCENT_TARGET = 5.0
THREAD_SLACK = 2
FD_SLACK = 8
#: How far a recording may run past ``max_file_bytes`` before it is split: the writer checks the
#: size when it flushes, so a file ends at most one chunk (512 KiB) and its summary beyond.
FILE_OVERSHOOT_BYTES = 1 << 20
#: Two samples of the recordings this far apart or more must differ: the service flushes its
#: recording every ``recording.flush_s`` (at most 1 s), s.
STALL_S = 2.0


# --------------------------------------------------------------------- CPU hogs
def _burn() -> None:  # pragma: no cover - runs in the hog processes
    while True:
        pass


class Hogs:
    """``n`` processes each spinning one core at 100 % (``multiprocessing``, spawned: nothing of
    this process is shared), until :meth:`stop`."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._procs: list[multiprocessing.Process] = []

    def start(self) -> None:
        ctx = multiprocessing.get_context("spawn")
        for _ in range(self.n):
            p = ctx.Process(target=_burn, name="sloshless-bench-hog", daemon=True)
            p.start()
            self._procs.append(p)

    def stop(self) -> None:
        """Kill them and wait for them. Idempotent."""
        for p in self._procs:
            p.kill()
        for p in self._procs:
            p.join(5.0)
        self._procs = []


# --------------------------------------------------------------------- REST clients
class RestHammer:
    """``n`` threads, each with its own HTTP connection (``httpx``, keep-alive), sending
    ``GET path`` back to back until :meth:`stop`; every answer's latency is kept.

    Attributes:
        latencies_ms: how long each request took to answer, ms (errors included).
        errors: requests that failed, by kind (``HTTP <code>`` or the exception's class).
    """

    def __init__(self, base_url: str, n: int, path: str = "/api/state",
                 timeout_s: float = 10.0) -> None:
        self.base_url = base_url
        self.n = n
        self.path = path
        self.timeout_s = timeout_s
        self.latencies_ms: list[float] = []
        self.errors: Counter[str] = Counter()
        self._errors_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._t0 = self._t1 = 0.0

    def start(self) -> None:
        self._t0 = time.monotonic()
        for i in range(self.n):
            t = threading.Thread(target=self._run, name=f"rest-client-{i}", daemon=True)
            t.start()
            self._threads.append(t)

    def stop(self) -> None:
        """Stop and join the threads (each finishes the request it is in)."""
        self._stop.set()
        for t in self._threads:
            t.join(self.timeout_s + 5.0)
        self._t1 = time.monotonic()

    def _run(self) -> None:
        import httpx

        with httpx.Client(base_url=self.base_url, timeout=self.timeout_s) as client:
            while not self._stop.is_set():
                t0 = time.perf_counter()
                try:
                    r = client.get(self.path)
                    kind = "" if r.status_code == 200 else f"HTTP {r.status_code}"
                except httpx.HTTPError as exc:
                    kind = type(exc).__name__
                self.latencies_ms.append((time.perf_counter() - t0) * 1e3)
                if kind:
                    with self._errors_lock:
                        self.errors[kind] += 1
                    self._stop.wait(0.05)  # a refused connection: do not spin

    def figures(self) -> dict[str, Any]:
        """``clients``, ``requests``, ``errors`` (and by kind), ``requests_per_s`` and the
        latency's ``latency_ms_p50`` / ``_p99`` / ``_max``."""
        seconds = max(1e-9, (self._t1 or time.monotonic()) - self._t0)
        return {"clients": self.n, "path": self.path, "requests": len(self.latencies_ms),
                "errors": sum(self.errors.values()), "error_kinds": dict(self.errors),
                "requests_per_s": len(self.latencies_ms) / seconds,
                **quantiles(self.latencies_ms, "latency_ms")}


def quantiles(values: Iterable[float], prefix: str) -> dict[str, float | None]:
    """``<prefix>_p50``, ``_p99`` and ``_max`` of ``values`` (None for none)."""
    arr = np.asarray(list(values), dtype=float)
    if arr.size == 0:
        return {f"{prefix}_p50": None, f"{prefix}_p99": None, f"{prefix}_max": None}
    return {f"{prefix}_p50": float(np.percentile(arr, 50)),
            f"{prefix}_p99": float(np.percentile(arr, 99)), f"{prefix}_max": float(arr.max())}


# --------------------------------------------------------------------- /proc
def process_tree(pid: int) -> list[int]:
    """``pid`` and every process descended from it (Linux ``/proc``; ``[pid]`` elsewhere)."""
    children: dict[int, list[int]] = {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return [pid]
    for name in entries:
        if not name.isdigit():
            continue
        try:
            stat = Path(f"/proc/{name}/stat").read_text()
        except OSError:  # gone meanwhile
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(name))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(children.get(p, []))
    return out


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0  # a zombie has none


def resources(pid: int) -> dict[str, float | int]:
    """The service's footprint now, summed over ``pid`` and its children: ``rss_mib``
    (``VmRSS``, MiB), ``threads`` (``/proc/PID/task``), ``fds`` (``/proc/PID/fd``), and
    ``processes``. A process that ends while it is read is left out."""
    rss = threads = fds = n = 0
    for p in process_tree(pid):
        try:
            r = _rss_kib(p)
            t = len(os.listdir(f"/proc/{p}/task"))
            f = len(os.listdir(f"/proc/{p}/fd"))
        except OSError:
            continue
        rss, threads, fds, n = rss + r, threads + t, fds + f, n + 1
    return {"rss_mib": rss / 1024.0, "threads": threads, "fds": fds, "processes": n}


# --------------------------------------------------------------------- recordings
def recordings_usage(directory: Path) -> dict[str, Any]:
    """The recordings directory now: ``bytes`` (every ``.mcap`` together), ``files``,
    ``largest_bytes``, and ``names`` (the file names)."""
    sizes = {}
    for path in Path(directory).glob("*.mcap"):
        try:
            sizes[path.name] = path.stat().st_size
        except FileNotFoundError:  # deleted by retention meanwhile
            continue
    return {"bytes": sum(sizes.values()), "files": len(sizes),
            "largest_bytes": max(sizes.values(), default=0), "names": sorted(sizes)}


def recordings_summary(samples: list[Mapping[str, Any]], end: Mapping[str, Any],
                       max_file_bytes: int, max_total_bytes: int) -> dict[str, Any]:
    """The recordings over the run against their limits, from :func:`recordings_usage`
    ``samples`` taken while the service ran (each with its ``t_s``, s) and the ``end`` (after
    the service stopped).

    Within the limits: no file beyond ``max_file_bytes`` (plus :data:`FILE_OVERSHOOT_BYTES`),
    and the directory never beyond ``max_total_bytes`` plus the one file being written (the
    oldest finished files are deleted down to ``max_total_bytes`` whenever a file is started).
    ``stalled_samples``: samples :data:`STALL_S` or more after the one before with the same files
    and bytes (the service records telemetry all the time: it stopped recording).
    """
    everything = [*samples, end]
    seen = set().union(*(s["names"] for s in everything))
    total_max = max(s["bytes"] for s in everything)
    file_max = max(s["largest_bytes"] for s in everything)
    within = (file_max <= max_file_bytes + FILE_OVERSHOOT_BYTES
              and total_max <= max_total_bytes + max_file_bytes + FILE_OVERSHOOT_BYTES)
    stalls = sum(b["t_s"] - a["t_s"] >= STALL_S and (a["bytes"], a["names"]) ==
                 (b["bytes"], b["names"]) for a, b in zip(samples, samples[1:], strict=False))
    return {"max_file_bytes": max_file_bytes, "max_total_bytes": max_total_bytes,
            "bytes_max": total_max, "largest_file_bytes": file_max,
            "files_max": max(s["files"] for s in everything), "files_end": end["files"],
            "bytes_end": end["bytes"], "files_written": len(seen),
            "files_deleted": len(seen - set(end["names"])), "within_limits": within,
            "stalled_samples": stalls}


def recorded_faults(directory: Path, topic: str = "/faults") -> dict[str, Any]:
    """Every fault the service recorded (``topic`` of each MCAP file in ``directory``):
    ``onsets`` by source, ``watchdog_trips`` (onsets whose message names the watchdog),
    ``messages`` (the distinct ones, up to 10) and ``files`` read. A file cut off mid-write is
    read up to the cut."""
    from mcap.reader import NonSeekingReader, make_reader

    onsets: Counter[str] = Counter()
    messages: list[str] = []
    trips = files = 0
    for path in sorted(Path(directory).glob("*.mcap")):
        files += 1
        with open(path, "rb") as f:
            try:
                it = make_reader(f).iter_messages(topics=[topic], log_time_order=False)
                records = list(it)
            except Exception:  # no summary (cut off): read on from the start to the cut
                f.seek(0)
                records = []
                try:
                    for rec in NonSeekingReader(f).iter_messages(topics=[topic]):
                        records.append(rec)
                except Exception:
                    pass
        for _, _, message in records:
            d = json.loads(message.data)
            if not d.get("active"):
                continue
            onsets[d.get("source", "")] += 1
            text = d.get("message", "")
            trips += "watchdog" in text.lower()
            if text not in messages and len(messages) < 10:
                messages.append(text)
    return {"onsets": dict(onsets), "watchdog_trips": trips, "messages": messages,
            "files": files}


# --------------------------------------------------------------------- goal history
def history_integrity(db_path: Path) -> str:
    """SQLite's ``PRAGMA integrity_check`` of the goal database: ``ok``, or what it found (one
    line); ``missing`` when there is no database."""
    if not Path(db_path).is_file():
        return "missing"
    try:
        with contextlib.closing(sqlite3.connect(db_path, timeout=10.0)) as db:
            rows = db.execute("PRAGMA integrity_check").fetchall()
    except sqlite3.Error as exc:
        return f"error: {exc}"
    return "; ".join(str(r[0]) for r in rows)


def check_history(db_path: Path, posted: Mapping[str, str]) -> dict[str, Any]:
    """The goal database against what the bench saw: ``integrity`` (:func:`history_integrity`),
    ``goals`` (rows), and the goals of ``posted`` (id -> the status the bench last read) that
    are ``missing`` or whose stored status differs (``mismatched``); ``unfinished``: rows still
    pending or active; ``consistent`` when all is well."""
    integrity = history_integrity(db_path)
    rows: dict[str, str] = {}
    if integrity == "ok":
        with contextlib.closing(sqlite3.connect(db_path, timeout=10.0)) as db:
            rows = dict(db.execute("SELECT id, status FROM goals").fetchall())
    missing = [g for g in posted if g not in rows]
    mismatched = [{"id": g, "bench": s, "history": rows[g]} for g, s in posted.items()
                  if g in rows and rows[g] != s]
    unfinished = sorted(g for g, s in rows.items() if s in ("pending", "active"))
    return {"integrity": integrity, "goals": len(rows), "posted": len(posted),
            "missing": missing, "mismatched": mismatched, "unfinished": unfinished,
            "consistent": integrity == "ok" and not missing and not mismatched
            and not unfinished}


# --------------------------------------------------------------------- the loop over a window
def _bins(loop: Mapping[str, Any]) -> list[tuple[float, int]]:
    return [(b["le_ms"], b["count"]) for b in loop["since_start"]["histogram"]]


def loop_window(first: Mapping[str, Any], last: Mapping[str, Any],
                elapsed_s: float) -> dict[str, Any]:
    """The loop between two ``/api/health`` readings (their ``loop``), ``elapsed_s`` apart:
    ``ticks``, ``overruns``, ``measured_hz``, lateness ``late_ms_p50`` / ``_p99`` (upper edges
    of their histogram bins, at most 6 % above) / ``_max`` (the window's highest bin's edge, or
    the worst since start if lower: exact when the worst tick since start fell in the window),
    ``late_ms_mean`` (exact)."""
    a, b = first["since_start"], last["since_start"]
    hist = histogram_difference(_bins(last), _bins(first))
    ticks = b["ticks"] - a["ticks"]
    top = max((le for le, _ in hist), default=0.0)
    max_ms = min(top, b["late_ms_max"])
    mean = ((b["late_ms_mean"] * b["ticks"] - a["late_ms_mean"] * a["ticks"]) / ticks
            if ticks else 0.0)
    return {"ticks": ticks, "overruns": b["overruns"] - a["overruns"],
            "measured_hz": ticks / elapsed_s if elapsed_s > 0 else 0.0,
            "target_hz": last["rate_hz"],
            "late_ms_p50": histogram_quantile(hist, 0.50, max_ms),
            "late_ms_p99": histogram_quantile(hist, 0.99, max_ms),
            "late_ms_max": max_ms, "late_ms_mean": max(0.0, mean)}


# --------------------------------------------------------------------- targets
def missed_targets(report: Mapping[str, Any], soak: bool) -> list[str]:
    """The issue's targets that ``report`` (``bench load``'s figures) misses, each named with
    its figure; the soak's too when ``soak``."""
    missed = []
    loop, rest, goals = report["loop"], report["rest"], report["goals"]
    if loop["late_ms_p99"] > LATE_P99_MS_TARGET:
        missed.append(f"loop lateness p99 {loop['late_ms_p99']:.2f} ms > "
                      f"{LATE_P99_MS_TARGET:g} ms")
    if loop["overruns"] > 0:
        missed.append(f"{loop['overruns']} overruns (target 0)")
    if goals["aborted"] > 0:
        missed.append(f"{goals['aborted']} aborted goals (target 0)")
    p99 = rest["latency_ms_p99"]
    if p99 is None or p99 > REST_P99_MS_TARGET:
        missed.append("REST p99 " + ("not measured" if p99 is None else f"{p99:.1f} ms")
                      + f" > {REST_P99_MS_TARGET:g} ms")
    if not soak:
        return missed
    svc, rec, hist = report["service"], report["recordings"], report["history"]
    growth = svc["rss_growth_percent"]
    if growth >= RSS_GROWTH_PERCENT_TARGET:
        missed.append(f"resident memory grew {growth:.1f} % (target < "
                      f"{RSS_GROWTH_PERCENT_TARGET:g} %)")
    if svc["threads_end"] > svc["threads_start"] + THREAD_SLACK:
        missed.append(f"threads {svc['threads_start']} -> {svc['threads_end']} (a leak?)")
    if svc["fds_end"] > svc["fds_start"] + FD_SLACK:
        missed.append(f"open files {svc['fds_start']} -> {svc['fds_end']} (a leak?)")
    if not rec["within_limits"]:
        missed.append(f"recordings beyond their limits (largest file {rec['largest_file_bytes']}"
                      f" B, total {rec['bytes_max']} B)")
    if rec["stalled_samples"]:
        missed.append(f"the recording stopped growing ({rec['stalled_samples']} samples)")
    if not hist["consistent"]:
        missed.append(f"goal history not consistent (integrity {hist['integrity']!r}, "
                      f"{len(hist['missing'])} missing, {len(hist['mismatched'])} mismatched, "
                      f"{len(hist['unfinished'])} unfinished)")
    return missed
