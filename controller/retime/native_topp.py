"""TOPP-RA on the retimer's rows in C (``native/topp_ra.c``, ctypes), toppra's own as the fallback.

toppra 0.6's ``TOPPRA`` with the Seidel wrapper solves each stage's LP in Cython but drives the
stages from Python: at 200 grid points and the retimer's 50-400 rows per point one round costs
25-35 ms on a quiet core (half of it building the solver wrapper), while the whole retime is to
take 50 ms. ``topp_ra.c`` is the same algorithm on the same discretisation (interpolation), rows
and bounds (module docstring there); it agrees with toppra to the LPs' tolerance (a test) in well
under a millisecond per round. It is compiled once per source and compiler into the build cache
(``$SLOSHLESS_CACHE_DIR`` or ``~/.cache/sloshless``, ``retime/``); where there is no compiler or
the build fails, :func:`solve` runs toppra instead (the same answer, slower).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import subprocess
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

SOURCE = Path(__file__).with_name("native") / "topp_ra.c"
_FLAGS = ("-fPIC", "-shared", "-std=c11")
#: Optimisation flags, the first that builds (``-march=native``: the cache key has the CPU).
_OPT = (("-O3", "-march=native"), ("-O2",))
_F64 = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
#: ``SLOSHLESS_RETIME_TOPP=toppra`` forces toppra (comparisons, debugging).
ENV_BACKEND = "SLOSHLESS_RETIME_TOPP"


def _cache_dir() -> Path:
    root = os.environ.get("SLOSHLESS_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "sloshless"
    return base / "retime"


@functools.cache
def _library() -> ctypes.CDLL | None:
    """The compiled solver, or None (no compiler, the build failed)."""
    from sloshless.controller.nmpc import codegen

    cc = codegen.compiler()
    if cc is None:
        log.info("retime: no C compiler, TOPP-RA runs in toppra")
        return None
    lib = None
    for opt in _OPT:
        flags = [*opt, *_FLAGS]
        h = hashlib.sha256(SOURCE.read_bytes())
        h.update(" ".join([cc, *flags, codegen.cpu_id()]).encode())
        so = _cache_dir() / f"topp_ra_{h.hexdigest()[:20]}.so"
        try:
            if not so.exists():
                with codegen.build_lock(so):
                    if not so.exists():
                        codegen.compile_atomically(cc, [*flags, str(SOURCE), "-o", "{out}",
                                                        "-lm"], so)
            lib = ctypes.CDLL(str(so))
            break
        except (OSError, subprocess.CalledProcessError) as exc:
            log.warning("retime: building %s with %s failed (%s)", SOURCE.name, " ".join(opt),
                        (getattr(exc, "stderr", "") or str(exc))[:200])
    if lib is None:
        log.warning("retime: TOPP-RA runs in toppra")
        return None
    fn = lib.sl_topp_ra
    i, d = ctypes.c_int, ctypes.c_double
    fn.restype = i
    fn.argtypes = [i, i, _F64, _F64, _F64, _F64, _F64, d, d, _F64, _F64, _F64]
    return lib


def available() -> bool:
    """The C solver is built and loaded (and not switched off by ``$SLOSHLESS_RETIME_TOPP``)."""
    return os.environ.get(ENV_BACKEND, "") != "toppra" and _library() is not None


def solve_c(s: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, x_max: np.ndarray,
            u_bound: float) -> tuple[np.ndarray | None, int]:
    """Rest-to-rest time-optimal ``s'`` (N + 1,) on the grid ``s`` (N + 1,) under the rows
    ``a u + b x + c <= 0`` ((N + 1, m) each), ``0 <= x <= x_max`` and ``|u| <= u_bound``
    (``u = s''``, ``x = s'^2``); ``(None, code)`` when no timing was found (negative code: the
    backward pass at stage ``-code - 1``; positive: the forward pass at ``code - 1``)."""
    lib = _library()
    assert lib is not None
    n = s.size - 1
    m = a.shape[1]
    K = np.zeros(2 * (n + 1))
    xs = np.zeros(n + 1)
    us = np.zeros(max(n, 1))
    arr = [np.ascontiguousarray(v, dtype=np.float64) for v in (a, b, c, x_max, s)]
    code = lib.sl_topp_ra(n, m, *arr, float(u_bound), 0.0, K, xs, us)
    if code != 0:
        return None, int(code)
    return np.sqrt(np.maximum(xs, 0.0)), 0
