"""Shared helpers of the app tests."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

import httpx

T = TypeVar("T")

#: Tray frame origin at home with the base at the origin, m (see controller/kinematics).
HOME_TRAY = (0.5535, -0.1376, 0.7956)


def near_goal(dx: float = 0.15, dz: float = -0.03) -> list[float]:
    """A goal a few cm from the tray's home position."""
    return [HOME_TRAY[0] + dx, HOME_TRAY[1], HOME_TRAY[2] + dz]


def wait_for(fn: Callable[[], T], timeout: float = 20.0, period: float = 0.02) -> T:
    """Poll ``fn`` until it returns something truthy; fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = fn()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s (last: {value!r})")
        time.sleep(period)


def free_port() -> int:
    """A TCP port free on loopback now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: The environment variable that tags every process of a service a test starts (inherited
#: by its loop process, workers and compilers), so that none can outlive the test unseen.
TAG_VAR = "PYTEST_SLOSHLESS_SERVICE"


def tagged_processes(tag: str) -> dict[int, str]:
    """The running processes (zombies aside) whose environment has ``TAG_VAR=tag``, with their
    command lines (``/proc``)."""
    want = f"{TAG_VAR}={tag}".encode()
    out = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if want in (proc / "environ").read_bytes().split(b"\0") and \
                    process_alive(int(proc.name)):
                out[int(proc.name)] = (proc / "cmdline").read_bytes().replace(b"\0", b" ") \
                    .decode(errors="replace")
        except OSError:
            continue
    return out


def spawn_service(args: list[str], env: dict[str, str]) -> tuple[subprocess.Popen, str]:
    """``sloshless ARGS`` with ``env`` and a fresh :data:`TAG_VAR`, its output (stdout and
    stderr) on a pipe; the process and its tag."""
    tag = uuid.uuid4().hex
    exe = Path(sys.executable).with_name("sloshless")
    proc = subprocess.Popen([str(exe), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env={**env, TAG_VAR: tag})
    return proc, tag


def stop_service(proc: subprocess.Popen, tag: str, sig: int = signal.SIGTERM,
                 timeout_s: float = 30.0) -> tuple[int | None, str]:
    """Stop a service of :func:`spawn_service`: ``sig``, then up to ``timeout_s`` s for it to
    exit; its exit code and output. Never waits for ever: a service that does not exit, and
    whatever of its processes outlives it (holding its output pipe open), is killed, and then
    the test fails naming them (a stopped service leaves nothing running)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
        hung = False
    except subprocess.TimeoutExpired:
        hung = True
    try:
        wait_for(lambda: not tagged_processes(tag), timeout=5.0, period=0.1)
        left: dict[int, str] = {}
    except AssertionError:
        left = tagged_processes(tag)
    for pid in left:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    if hung or left:
        proc.kill()
        try:
            out, _ = proc.communicate(timeout=10.0)
        except subprocess.TimeoutExpired:
            out = "(its output pipe is still held open)"
        raise AssertionError(
            (f"serve did not exit within {timeout_s:.0f} s; " if hung else "")
            + f"left running after it (killed now): {left}\nits output:\n{out}")
    return proc.returncode, out


@contextmanager
def serve_running(*args: str, ready_s: float = 120.0, viser_port: int | None = None,
                  env: dict[str, str] | None = None
                  ) -> Iterator[tuple[subprocess.Popen, httpx.Client, int]]:
    """A real ``sloshless serve --port P --no-viewer ARGS`` process on a free loopback port, with
    the service's own default settings (no ``SLOSHLESS_*`` from the environment but the shared
    NMPC code cache and the test's data directory, plus ``env``); yields the process, a client
    of it and the port once ``/api/health`` answers 200 (within ``ready_s`` s), stops it with
    SIGTERM afterwards (if it still runs: :func:`stop_service`, which fails the test should
    the service hang or leave a process behind). With ``viser_port`` the 3D view runs, on that
    port (``--viser-port``), instead of ``--no-viewer``.
    """
    port = free_port()
    view = ["--no-viewer"] if viser_port is None else ["--viser-port", str(viser_port)]
    keep = ("SLOSHLESS_CACHE_DIR", "SLOSHLESS_DATA_DIR")
    full_env = {k: v for k, v in os.environ.items()
                if not k.startswith("SLOSHLESS_") or k in keep}
    full_env.update(env or {})
    proc, tag = spawn_service(["serve", "--port", str(port), *view, *args], full_env)
    http = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=180.0)
    try:
        deadline = time.monotonic() + ready_s
        while True:
            if proc.poll() is not None:
                raise AssertionError("serve exited:\n" + stop_service(proc, tag)[1])
            try:
                if http.get("/api/health").status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, "service not ready"
            time.sleep(0.2)
        yield proc, http, port
    finally:
        http.close()
        stop_service(proc, tag)


@contextmanager
def serve_process(*args: str, ready_s: float = 120.0,
                  viser_port: int | None = None) -> Iterator[httpx.Client]:
    """:func:`serve_running`, yielding only the client."""
    with serve_running(*args, ready_s=ready_s, viser_port=viser_port) as (_, http, _port):
        yield http


def child_pids(pid: int) -> list[int]:
    """The direct children of process ``pid`` (``/proc``)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def process_alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def kill_service(proc: subprocess.Popen) -> None:
    """SIGKILL a ``sloshless serve`` and every process under it at once (the loop process and
    the build worker too: a crash of the whole service, as a power loss)."""
    pids, todo = [], [proc.pid]
    while todo:
        pid = todo.pop()
        pids.append(pid)
        try:
            todo += child_pids(pid)
        except FileNotFoundError:
            pass
    for pid in reversed(pids):  # the deepest first: none outlives the others to clean up
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def expand_viser_panel(scope, control: str, timeout_s: float = 120.0) -> None:
    """Expand the 3D view's minimised panel and wait for ``control`` in it; ``scope`` is a
    Playwright page or frame locator. A click before the panel's handler is in place is lost
    (the client starts slowly on software WebGL under load), so it clicks again while the
    panel still offers to expand, until the control shows."""
    deadline = time.monotonic() + timeout_s
    while True:
        expand = scope.get_by_label("Expand panel")
        if expand.count():
            expand.first.click(force=True)
        try:
            scope.get_by_text(control).first.wait_for(state="attached", timeout=5_000)
            return
        except Exception:  # Playwright's TimeoutError: the panel is still minimised
            if time.monotonic() > deadline:
                raise
