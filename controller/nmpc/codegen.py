"""Compile CasADi functions to C once and cache the shared objects.

A function is generated with :meth:`casadi.Function.generate`, compiled with the system C compiler
(``gcc``/``cc``, ``-O2 -march=native -ffp-contract=off``: on this machine's AVX2 core the NMPC stage
function runs in about 1.0 ms for N=20 instead of 1.4 ms at ``-O1``, for about 30 s of one-off build
time; no fused multiply-adds, so the numbers stay bit-identical to ``-O1`` and the closed loop is
unchanged) and loaded back with :func:`casadi.external`. The cache key is a hash of the function's
serialized graph (so any change of the model, payload, robot or horizon makes a new entry: another
payload is another library), the CasADi version, the compiler flags and the CPU (``-march=native``
code is built for this CPU). When the native build fails the portable flags are tried; without a
compiler, or when both builds fail, the SX function is used as it is (slower, same numbers).

``$SLOSHLESS_CODEGEN_FLAGS`` (e.g. ``-O0``) replaces the optimisation flags: a build in about
half the time of ``-O1`` (30 s against 62 s for the default NMPC's stage function on the 2-core
VM) for code that runs several times slower, for development and for tests of the build itself.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import logging
import os
import platform
import shutil
import signal
import subprocess
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import casadi as ca

log = logging.getLogger(__name__)

#: Flags of every build.
BASE_FLAGS = ("-fPIC", "-shared", "-fno-math-errno")
#: Optimisation flags, tried in order (the first that builds is used). ``-O1``: the stage
#: functions' library (straight-2m, one cup) compiles in 8 s of gcc where ``-O2`` takes 31 s
#: on a 2-core AMD EPYC VM, and runs 7 % slower (2.20 against 2.06 ms per tick, in the phase
#: after the command is sent); the closed loop is the same bit for bit (no FMA either way).
OPT_FLAGS = (("-O1", "-march=native", "-ffp-contract=off"), ("-O1",))
#: Environment variable whose flags (split on spaces) replace :data:`OPT_FLAGS`.
ENV_FLAGS = "SLOSHLESS_CODEGEN_FLAGS"

#: Whether each compiler runs in a session of its own (with its children: cc1, as, ld), out of
#: reach of the terminal's Ctrl-C, which an interrupted compile answers by killing that session
#: itself. A worker process that is stopped as a whole process group (the service's build
#: worker) keeps its compilers in its group instead: :func:`compilers_join_this_group`.
_OWN_SESSION = True


def compilers_join_this_group() -> None:
    """Run this process's compilers in its own process group from now on, so that a signal to
    the group (a worker being stopped) ends them too."""
    global _OWN_SESSION
    _OWN_SESSION = False


def opt_flags_default() -> tuple[tuple[str, ...], ...]:
    """The optimisation flags to try: ``$SLOSHLESS_CODEGEN_FLAGS`` where set, else
    :data:`OPT_FLAGS`."""
    env = os.environ.get(ENV_FLAGS, "").split()
    return (tuple(env),) if env else OPT_FLAGS


def default_cache_dir() -> Path:
    """``$SLOSHLESS_CACHE_DIR/nmpc`` or ``~/.cache/sloshless/nmpc``."""
    root = os.environ.get("SLOSHLESS_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "sloshless"
    return base / "nmpc"


def compiler() -> str | None:
    """The C compiler to use, or ``None`` when there is none."""
    for name in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if name and shutil.which(name):
            return name
    return None


@functools.cache
def cpu_id() -> str:
    """The CPU's architecture, model and feature flags (what ``-march=native`` depends on)."""
    parts = [platform.machine()]
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key = line.split(":", 1)[0].strip()
                if key in ("model name", "flags", "Features", "CPU part"):
                    parts.append(line.strip())
                if key in ("flags", "Features"):  # the first core describes them all
                    break
    except OSError:
        parts.append(platform.processor())
    return "\n".join(parts)


def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags (``avx2``, ``fma``, ...; from :func:`cpu_id`), empty if unknown."""
    for line in cpu_id().splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("flags", "Features"):
            return frozenset(value.split())
    return frozenset()


def function_key(fn: ca.Function, opt_flags: tuple[str, ...] = OPT_FLAGS[0],
                 jacobian: bool = False, cse: bool = False) -> str:
    """Hash of a function's graph, the CasADi version, the compiler flags and the CPU (and
    whether the library holds the Jacobian too, and whether it is built from ``fn``'s
    :func:`with_cse`)."""
    h = hashlib.sha256()
    h.update(fn.serialize().encode())
    if jacobian:
        h.update(b"+jacobian")
    if cse:
        h.update(b"+cse")
    h.update(ca.__version__.encode())
    h.update(" ".join((*opt_flags, *BASE_FLAGS)).encode())
    if "-march=native" in opt_flags:
        h.update(cpu_id().encode())
    return h.hexdigest()[:20]


def with_cse(fn: ca.Function) -> ca.Function:
    """``fn`` (an SX function) with its outputs' common subexpressions merged
    (:func:`casadi.cse`): the same operations on the same operands, fewer of them. Its inputs,
    outputs and names are ``fn``'s."""
    ins = fn.sx_in()
    return ca.Function(fn.name(), ins, ca.cse(fn.call(ins)), fn.name_in(), fn.name_out())


def compile_library(fn: ca.Function, cache_dir: Path | None = None, *, jacobian: bool = False,
                    opt_flags: tuple[tuple[str, ...], ...] | None = None,
                    cse: bool = False) -> Path | None:
    """The shared object of ``fn`` compiled to C (built and cached when missing).

    Args:
        jacobian: the library holds ``fn``'s Jacobian too (``jac_<name>``, which
            :func:`casadi.external` then uses for derivatives).
        opt_flags: the optimisation flags to try, in order (default :func:`opt_flags_default`).
        cse: generate the code of :func:`with_cse` of ``fn``, and only when it is built: the
            merge takes seconds on the NMPC's stage function, which a cached library (keyed on
            ``fn`` as given) then no longer costs.

    Returns:
        Its path, or ``None`` without a compiler or when every build failed (logged).
    """
    opt_flags = opt_flags or opt_flags_default()
    cc = compiler()
    if cc is None:
        log.warning("no C compiler found: NMPC runs on CasADi's virtual machine (slower)")
        return None
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    name = fn.name()
    detail = ""
    for opt in opt_flags:
        so = cache / f"{name}_{function_key(fn, opt, jacobian, cse)}.so"
        if so.exists():
            return so
        try:
            with build_lock(so):
                if not so.exists():  # not built meanwhile by whoever held the lock
                    _build(with_cse(fn) if cse else fn, cc, opt, so, jacobian)
            return so
        except (OSError, subprocess.CalledProcessError) as exc:
            detail = getattr(exc, "stderr", "") or str(exc)
            log.info("compiling %s with %s failed: %s", name, " ".join(opt), detail[:200])
    log.warning("compiling %s failed (%s): using the SX function", name, detail[:200])
    return None


def compile_cached(fn: ca.Function, cache_dir: Path | None = None, *, jacobian: bool = False,
                   opt_flags: tuple[tuple[str, ...], ...] | None = None
                   ) -> tuple[ca.Function, bool]:
    """The compiled version of ``fn`` (built and cached when missing; ``jacobian``,
    ``opt_flags``: as :func:`compile_library`).

    Returns:
        ``(function, compiled)``; ``compiled`` is False when the fallback (``fn`` itself) is used.
    """
    so = compile_library(fn, cache_dir, jacobian=jacobian, opt_flags=opt_flags)
    if so is None:
        return fn, False
    return ca.external(fn.name(), str(so)), True


@contextlib.contextmanager
def build_lock(so: Path) -> Iterator[None]:
    """Hold the lock of ``so``'s build (``<so>.lock``, an advisory ``flock``): builders in other
    threads and processes (the service's build worker, ``sloshless prepare``, parallel tests)
    wait for the one building it instead of building it again. Where locks are not supported,
    nothing is held (the builds stay atomic, merely repeated)."""
    so.parent.mkdir(parents=True, exist_ok=True)
    try:
        f = open(so.with_name(so.name + ".lock"), "a+b")  # held until the end
    except OSError:
        yield
        return
    with f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX)
        except OSError:
            pass
        yield


def compile_atomically(cc: str, args: list[str], so: Path,
                       write_sources: Callable[[Path], list[Path]] | None = None) -> None:
    """Compile into ``so`` through a temporary file beside it, then rename (atomic: concurrent
    builders never see half a file).

    Args:
        cc: the compiler.
        args: its arguments, with ``{out}`` standing for the output file.
        so: where the shared object goes.
        write_sources: writes generated sources into the temporary directory it is given and
            returns their paths (put before ``args``).

    Raises:
        OSError, subprocess.CalledProcessError: the build failed.
    """
    so.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=so.parent) as tmp:
        out = Path(tmp) / so.name
        sources = [str(p) for p in write_sources(Path(tmp))] if write_sources else []
        cmd = [cc, *sources, *(a.replace("{out}", str(out)) for a in args)]
        own_session = _OWN_SESSION
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=own_session)
        try:
            stdout, stderr = proc.communicate()
        finally:
            if proc.poll() is None:  # interrupted (KeyboardInterrupt, SystemExit)
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    if own_session:
                        os.killpg(proc.pid, signal.SIGKILL)
                    else:
                        proc.kill()
                proc.wait()
        if proc.returncode != 0:
            raise subprocess.CalledProcessError(proc.returncode, cmd, stdout, stderr)
        os.replace(out, so)


def _build(fn: ca.Function, cc: str, opt: tuple[str, ...], so: Path,
           jacobian: bool = False) -> None:
    """Generate ``fn`` (and its Jacobian) to C and compile it into ``so`` (atomically)."""
    name = fn.name()

    def generate(tmp: Path) -> list[Path]:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(fn)
        if jacobian:
            gen.add(fn.jacobian())
        gen.generate(str(tmp) + os.sep)  # into tmp: no chdir (threads)
        return [tmp / f"{name}.c"]

    compile_atomically(cc, [*opt, *BASE_FLAGS, "-o", "{out}", "-lm"], so, generate)
