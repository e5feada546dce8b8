"""What the benches that measure a real ``sloshless serve`` share (``bench telemetry``, ``bench
load``): the service started on loopback on a free port in a data directory of its own, WebSocket
clients counting telemetry frames, goals kept going back and forth, and the CPU time of a
process.

The service is a black box here: it is reached over HTTP and WebSocket only, and watched through
``/proc`` of its process id (and its children's).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

#: Settings of the caller's environment the bench's service must not take (it binds loopback on
#: its own port, with no token, and reads no settings file).
DROPPED_ENV = ("SLOSHLESS_TOKEN", "SLOSHLESS_HOST", "SLOSHLESS_PORT", "SLOSHLESS_CONFIG_FILE")


def free_port() -> int:
    """A TCP port free on loopback now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServiceError(RuntimeError):
    """The service did not start, or exited (the message says why, in one line or its log's
    tail)."""


class Service:
    """``sloshless serve`` as a subprocess on ``127.0.0.1`` and a free port, recording into a
    temporary data directory (removed on exit unless ``keep_data``).

    Its log goes to ``serve.log`` in the data directory (never to a pipe nobody reads, which
    would block the service once full); :meth:`log_tail` gives its end.

    Args:
        serve_args: arguments after ``serve`` (besides ``--port`` and the 3D view's).
        env: ``SLOSHLESS_*`` settings for it (over the caller's environment, less
            :data:`DROPPED_ENV`; ``SLOSHLESS_DATA_DIR`` is set to the temporary directory).
        viewer: run the viser 3D view (on a free port of its own) instead of ``--no-viewer``.
        keep_data: leave the data directory in place at exit.
    """

    def __init__(self, serve_args: list[str] | None = None, env: dict[str, str] | None = None,
                 viewer: bool = False, keep_data: bool = False) -> None:
        self.serve_args = list(serve_args or [])
        self.extra_env = dict(env or {})
        self.viewer = viewer
        self.keep_data = keep_data
        self.port = free_port()
        self.base_url = f"http://127.0.0.1:{self.port}"
        self.ws_url = f"ws://127.0.0.1:{self.port}"
        self.data_dir = Path(tempfile.mkdtemp(prefix="sloshless-bench-"))
        self.log_path = self.data_dir / "serve.log"
        self.proc: subprocess.Popen | None = None
        self.started_at = 0.0

    @property
    def pid(self) -> int:
        """The serve process's id (once started)."""
        assert self.proc is not None
        return self.proc.pid

    def start(self) -> None:
        """Start the process (it is ready once :meth:`wait_ready` returns)."""
        env = {k: v for k, v in os.environ.items() if k not in DROPPED_ENV}
        env |= self.extra_env | {"SLOSHLESS_DATA_DIR": str(self.data_dir)}
        exe = Path(sys.executable).with_name("sloshless")
        cmd = [str(exe), "serve", "--port", str(self.port), *self.serve_args]
        cmd += ["--viser-port", str(free_port())] if self.viewer else ["--no-viewer"]
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log,
                                         stderr=subprocess.STDOUT, env=env)
        self.started_at = time.monotonic()

    def log_tail(self, n_chars: int = 2000) -> str:
        """The last ``n_chars`` of the service's log."""
        try:
            return self.log_path.read_text(errors="replace")[-n_chars:]
        except OSError:
            return ""

    def check_alive(self) -> None:
        """Raises :class:`ServiceError` (with the log's tail) if the process has exited."""
        if self.proc is not None and self.proc.poll() is not None:
            raise ServiceError(f"the service exited (code {self.proc.returncode}): "
                               + self.log_tail().strip().replace("\n", " | "))

    async def wait_ready(self, http: Any, timeout_s: float = 120.0) -> float:
        """Wait until ``GET /api/health`` answers 200 (``http``: an ``httpx.AsyncClient`` on
        :attr:`base_url`); the seconds since start.

        Raises:
            ServiceError: it exited, or did not answer within ``timeout_s``.
        """
        import httpx

        deadline = time.monotonic() + timeout_s
        while True:
            self.check_alive()
            try:
                if (await http.get("/api/health")).status_code == 200:
                    return time.monotonic() - self.started_at
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise ServiceError(f"the service did not start within {timeout_s:.0f} s")
            await asyncio.sleep(0.2)

    def stop(self, timeout_s: float = 30.0) -> int | None:
        """SIGTERM (the service brakes, stops and closes its records), then SIGKILL after
        ``timeout_s``; its exit code (None: not started). Idempotent."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode

    def __enter__(self) -> Service:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.stop()
        finally:
            if not self.keep_data:
                shutil.rmtree(self.data_dir, ignore_errors=True)


_SEQ = re.compile(r'"seq":(\d+)')


class WsClient:
    """One WebSocket client of ``url`` counting the telemetry frames it receives (and those
    that came out of order by their ``seq``).

    Attributes:
        frames: frames received.
        bytes: characters received.
        out_of_order: frames whose ``seq`` was not above the last one's.
        closed: the connection failed or was closed by the service.
        error: why (empty while connected).
    """

    def __init__(self, url: str) -> None:
        self.url = url
        self.frames = self.bytes = self.out_of_order = 0
        self._mark = 0
        self._last_seq = -1
        self.closed = False
        self.error = ""

    async def run(self) -> None:
        """Receive until cancelled (or the connection ends)."""
        from websockets.asyncio.client import connect

        try:
            async with connect(self.url, compression=None, max_size=None) as ws:
                async for text in ws:
                    m = _SEQ.search(text, 0, 80)  # the frame's second field: no full parse
                    seq = int(m.group(1)) if m else json.loads(text)["seq"]
                    if seq <= self._last_seq:
                        self.out_of_order += 1
                    self._last_seq = seq
                    self.frames += 1
                    self.bytes += len(text)
            self.closed, self.error = True, "closed by the service"
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            self.closed, self.error = True, f"{type(exc).__name__}: {exc}"

    def mark(self) -> None:
        """Start counting :meth:`since_mark` from now."""
        self._mark = self.frames

    def since_mark(self) -> int:
        """Frames since :meth:`mark`."""
        return self.frames - self._mark


def _crowd_main(url: str, n: int, conn: Any) -> None:
    """A :class:`WsCrowd`'s process: ``n`` clients of ``url`` until told to stop, then their
    clients sent back (their counts)."""
    async def crowd() -> None:
        clients = [WsClient(url) for _ in range(n)]
        tasks = [asyncio.create_task(c.run()) for c in clients]
        conn.send("started")
        await asyncio.to_thread(conn.recv)  # the stop
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        conn.send(clients)

    asyncio.run(crowd())


class WsCrowd:
    """``n`` :class:`WsClient` s of ``url`` in a process of their own, as that many browsers
    would be: their frames never hold the interpreter of the bench's own REST and goal clients,
    whose latencies it measures. :meth:`start`, then :meth:`stop` returns the clients."""

    def __init__(self, url: str, n: int) -> None:
        self.url, self.n = url, n
        self._proc: Any = None
        self._conn: Any = None

    def start(self, timeout_s: float = 60.0) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        self._conn, there = ctx.Pipe()
        self._proc = ctx.Process(target=_crowd_main, args=(self.url, self.n, there),
                                 name="bench-ws-clients", daemon=True)
        self._proc.start()
        there.close()
        if not self._conn.poll(timeout_s):
            self.close()
            raise ServiceError(f"the WebSocket clients did not start in {timeout_s:g} s")
        self._conn.recv()

    def stop(self, timeout_s: float = 30.0) -> list[WsClient]:
        """Stop the clients; them, with their counts (none if their process is gone)."""
        try:
            self._conn.send("stop")
            if not self._conn.poll(timeout_s):
                return []
            return self._conn.recv()
        except (OSError, EOFError):
            return []
        finally:
            self.close()

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
        if self._proc is not None:
            self._proc.join(5.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(5.0)
        self._conn = self._proc = None


def cpu_s(pid: int) -> float:
    """CPU time (user + system) the process has used, s (Linux /proc; 0 elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


TERMINAL = frozenset({"reached", "failed", "canceled", "aborted"})


@dataclass
class GoalOutcome:
    """One goal the bench posted and how it ended.

    Attributes:
        id: the service's goal id (None: the POST was refused or failed).
        target: index of the position in the driver's list.
        status: reached, failed, aborted, canceled; ``refused`` (the POST answered an error) or
            ``error`` (it did not answer); ``active``/``pending`` while not ended.
        reason: the service's fail reason (failed goals).
        message: the service's message, or the refusal's.
        post_ms: how long the POST took to answer, ms.
        posted_s: when it was posted, s since the driver started.
        ended_s: when the bench saw it end, s since the driver started (None: not yet).
        canceled_by_bench: still running when the bench ended the run (and canceled it).
    """

    id: str | None
    target: int
    status: str
    reason: str | None = None
    message: str = ""
    post_ms: float = 0.0
    posted_s: float = 0.0
    ended_s: float | None = None
    canceled_by_bench: bool = False

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class GoalDriver:
    """Goals back and forth: each of ``goals`` (``POST /api/goals`` bodies) in turn, the next
    posted once the last has ended (polled with ``GET /api/goals/{id}`` every ``poll_s``); every
    outcome kept in :attr:`outcomes`.

    Args:
        http: an ``httpx.AsyncClient`` on the service.
        goals: the request bodies, in order (then again from the first).
        poll_s: how often a goal's status is read, s.
        retry_s: the wait after a refused or failed POST, s.
    """

    def __init__(self, http: Any, goals: list[dict[str, Any]], poll_s: float = 0.2,
                 retry_s: float = 1.0) -> None:
        self.http = http
        self.goals = goals
        self.poll_s = poll_s
        self.retry_s = retry_s
        self.outcomes: list[GoalOutcome] = []
        self._t0 = time.monotonic()
        self._task: asyncio.Task | None = None

    def _now(self) -> float:
        return time.monotonic() - self._t0

    def start(self) -> None:
        """Keep goals going, as a task of the running event loop: the goal
        :meth:`first_started` posted (if any) is followed to its end, then the next is posted."""
        self._task = asyncio.create_task(self._run())

    async def _run(self) -> None:
        while True:
            last = self.outcomes[-1] if self.outcomes else None
            if last is not None and last.id is not None and last.status not in TERMINAL:
                await self._follow(last)
            elif last is not None and last.id is None:
                await asyncio.sleep(self.retry_s)
            await self._post(len(self.outcomes) % len(self.goals))

    async def first_started(self, timeout_s: float) -> GoalOutcome:
        """Post the first goal and wait until it is active (its controller built) or ended; the
        outcome (:meth:`start` then follows it on).

        Raises:
            ServiceError: the POST was refused, or no start within ``timeout_s``.
        """
        import httpx

        out = await self._post(0)
        if out.id is None:
            raise ServiceError(f"the first goal was refused: {out.message}")
        deadline = time.monotonic() + timeout_s
        while out.status == "pending":
            if time.monotonic() > deadline:
                raise ServiceError(f"the first goal did not start within {timeout_s:.0f} s "
                                   "(its controller still building?)")
            await asyncio.sleep(self.poll_s)
            with contextlib.suppress(httpx.HTTPError):  # a slow answer: ask again
                await self._read(out)
        return out

    async def stop(self) -> None:
        """Stop posting; a goal still running is canceled (``DELETE``) and its end recorded
        (``canceled_by_bench``)."""
        if self._task is not None:
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)
        for out in self.outcomes:
            if out.id is not None and out.status not in TERMINAL:
                with contextlib.suppress(Exception):
                    await self.http.delete(f"/api/goals/{out.id}")
                out.canceled_by_bench = True
                with contextlib.suppress(Exception):
                    await self._read(out)

    async def _post(self, target: int) -> GoalOutcome:
        import httpx

        t = self._now()
        t0 = time.perf_counter()
        try:
            r = await self.http.post("/api/goals", json=self.goals[target])
        except httpx.HTTPError as exc:
            out = GoalOutcome(None, target, "error", message=f"{type(exc).__name__}: {exc}",
                              post_ms=(time.perf_counter() - t0) * 1e3, posted_s=t, ended_s=t)
        else:
            ms = (time.perf_counter() - t0) * 1e3
            body = _json_or_empty(r)
            if r.status_code == 201:
                out = GoalOutcome(body["id"], target, body["status"], body.get("reason"),
                                  body.get("message", ""), ms, t)
            else:
                out = GoalOutcome(None, target, "refused",
                                  message=f"{r.status_code}: {body.get('detail', r.text[:200])}",
                                  post_ms=ms, posted_s=t, ended_s=t)
        self.outcomes.append(out)
        return out

    async def _read(self, out: GoalOutcome) -> None:
        r = await self.http.get(f"/api/goals/{out.id}")
        if r.status_code != 200:
            return
        body = r.json()
        out.status, out.reason, out.message = body["status"], body.get("reason"), \
            body.get("message", "")
        if out.status in TERMINAL and out.ended_s is None:
            out.ended_s = self._now()

    async def _follow(self, out: GoalOutcome) -> None:
        import httpx

        while out.status not in TERMINAL:
            await asyncio.sleep(self.poll_s)
            with contextlib.suppress(httpx.HTTPError):  # a slow answer: ask again
                await self._read(out)


def _json_or_empty(r: Any) -> dict[str, Any]:
    try:
        body = r.json()
    except ValueError:
        return {}
    return body if isinstance(body, dict) else {}
