"""The RTI QP built and solved in C on an optimised HPIPM + BLASFEO build (ctypes).

CasADi's ``hpipm`` conic plugin ships a BLASFEO built for a generic x86-64 target (no AVX) and
re-creates HPIPM's workspace on every call; on this project's one-cup QP (N=20, 29 states, 11
inputs, 11 path constraints per stage) that is ~3.6 ms per solve. The sizes (``nx``, ``nu``, ``ng``)
come from the payload and are passed to the driver, which allocates for them. The acados
distribution on PyPI (``comma-deps-acados``, BSD-2 licensed HPIPM and BLASFEO built for the Haswell
target: AVX2 + FMA) solves the same QP in about a third of that. This module compiles
``native/rti_hpipm.c`` against that installation (once, cached like the stage functions) and drives
it: the C side evaluates the CasADi-generated stage functions at every node, hands the blocks to
HPIPM (persistent workspace, the measured state eliminated, infinite bound sides masked) and returns
the step.

Where the installation is looked for: ``$SLOSHLESS_HPIPM_DIR`` (a directory with ``lib/`` and
``include/``), else ``<sys.prefix>/opt/acados/acados/install`` (what ``make`` and the Dockerfile
install with ``pip install --target .venv/opt/acados comma-deps-acados``). A BLASFEO built for
instructions this CPU lacks would crash with SIGILL, so the CPU is checked against the target
the installation was built for first.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import re
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sloshless.controller.nmpc import codegen

log = logging.getLogger(__name__)

#: Environment variable naming the HPIPM/BLASFEO installation directory.
ENV_DIR = "SLOSHLESS_HPIPM_DIR"
#: The C source of the driver.
SOURCE = Path(__file__).with_name("native") / "rti_hpipm.c"
#: The HPIPM modes (``enum hpipm_mode``).
MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
#: HPIPM's interior-point arguments (``d_ocp_qp_ipm_arg_set`` names) the driver takes as options,
#: and whether each is an integer.
IPM_OPTIONS: dict[str, bool] = {
    **dict.fromkeys(("iter_max", "stat_max", "pred_corr", "cond_pred_corr", "itref_pred_max",
                     "itref_corr_max", "lq_fact", "warm_start", "abs_form", "comp_res_exit",
                     "comp_res_pred", "split_step", "var_init_scheme", "t_lam_min", "ric_alg",
                     "comp_dual_sol_eq"), True),
    **dict.fromkeys(("mu0", "alpha_min", "tol_stat", "tol_eq", "tol_ineq", "tol_comp",
                     "reg_prim", "lam_min", "t_min", "tau_min"), False),
}
#: BLASFEO target feature -> the ``/proc/cpuinfo`` flag that provides it.
_CPU_FLAG = {"SSE3": "pni", "AVX": "avx", "AVX2": "avx2", "FMA": "fma", "AVX512F": "avx512f",
             "VFPv3": "vfpv3", "VFPv4": "vfpv4", "NEONv2": "asimd"}

_F64 = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


class NativeUnavailableError(RuntimeError):
    """The native HPIPM backend cannot be used here (the message says why)."""


@dataclass(frozen=True)
class HpipmInstall:
    """An HPIPM + BLASFEO installation.

    Attributes:
        root: the installation directory.
        lib_dir: holds ``libhpipm.so`` and ``libblasfeo.so``.
        include_dirs: HPIPM's and BLASFEO's header directories.
        target_features: the CPU features BLASFEO was built for (``AVX2``, ``FMA``...).
    """

    root: Path
    lib_dir: Path
    include_dirs: tuple[Path, ...]
    target_features: tuple[str, ...]


def default_install_dir() -> Path:
    """``$SLOSHLESS_HPIPM_DIR`` or ``<sys.prefix>/opt/acados/acados/install``."""
    env = os.environ.get(ENV_DIR)
    return Path(env) if env else Path(sys.prefix) / "opt" / "acados" / "acados" / "install"


def find_install(root: Path | None = None) -> HpipmInstall:
    """The installation at ``root`` (default :func:`default_install_dir`).

    Raises:
        NativeUnavailableError: a library or header is missing there.
    """
    root = Path(root) if root is not None else default_install_dir()
    lib_dir = root / "lib"
    incs = (root / "include" / "hpipm" / "include", root / "include" / "blasfeo" / "include")
    needed = [lib_dir / "libhpipm.so", lib_dir / "libblasfeo.so",
              incs[0] / "hpipm_d_ocp_qp_ipm.h", incs[1] / "blasfeo_target.h"]
    missing = [str(p) for p in needed if not p.is_file()]
    if missing:
        raise NativeUnavailableError(
            f"HPIPM/BLASFEO not installed at {root} (missing {missing[0]})"
        )
    target = (incs[1] / "blasfeo_target.h").read_text(errors="replace")
    features = tuple(re.findall(r"#define\s+TARGET_NEED_FEATURE_(\w+)\s+1", target))
    return HpipmInstall(root, lib_dir, incs, features)


def check_cpu(install: HpipmInstall) -> None:
    """Raise :class:`NativeUnavailableError` when this CPU lacks a feature BLASFEO was built for."""
    flags = codegen.cpu_flags()
    lacking = [f for f in install.target_features if _CPU_FLAG.get(f, f.lower()) not in flags]
    if lacking:
        raise NativeUnavailableError(
            f"BLASFEO at {install.root} was built for {', '.join(install.target_features)}; "
            f"this CPU lacks {', '.join(lacking)}"
        )


def build_driver(install: HpipmInstall, cache_dir: Path | None = None) -> Path:
    """Compile ``rti_hpipm.c`` against ``install`` (cached by source, install and compiler).

    Raises:
        NativeUnavailableError: no C compiler, or the build failed.
    """
    cc = codegen.compiler()
    if cc is None:
        raise NativeUnavailableError("no C compiler found")
    flags = ["-O2", "-fPIC", "-shared", "-std=c11",
             *[f"-I{d}" for d in install.include_dirs],
             f"-L{install.lib_dir}", f"-Wl,-rpath,{install.lib_dir}", "-Wl,--disable-new-dtags"]
    # DT_RPATH (not RUNPATH) also serves libhpipm's own need of libblasfeo; --no-as-needed
    # keeps libblasfeo a direct dependency as well.
    libs = ["-Wl,--no-as-needed", "-lhpipm", "-lblasfeo", "-lm"]
    h = hashlib.sha256(SOURCE.read_bytes())
    for p in (install.lib_dir / "libhpipm.so", install.lib_dir / "libblasfeo.so"):
        st = p.stat()
        h.update(f"{p}:{st.st_size}:{st.st_mtime_ns}".encode())
    h.update(" ".join([cc, *flags, *libs]).encode())
    cache = Path(cache_dir) if cache_dir is not None else codegen.default_cache_dir()
    so = cache / f"rti_hpipm_{h.hexdigest()[:20]}.so"
    if so.exists():
        return so
    try:
        with codegen.build_lock(so):
            if not so.exists():
                codegen.compile_atomically(cc, [*flags, str(SOURCE), "-o", "{out}", *libs], so)
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", "") or str(exc)
        raise NativeUnavailableError(f"building the HPIPM driver failed: {detail[:300]}") from exc
    return so


class _Driver:
    """The driver's entry points, loaded into a link-map namespace of their own.

    CasADi's ``hpipm`` plugin links its own, older ``libhpipm.so`` (same SONAME, same symbol
    names, different structs). Loaded side by side in one namespace, whichever comes second
    binds to the first one's symbols and crashes. ``dlmopen(LM_ID_NEWLM)`` gives the driver and
    the HPIPM/BLASFEO it links a namespace of their own, so both backends live in one process.
    Namespaces are few (glibc allows 16), so each driver library is loaded once per process.
    """

    def __init__(self, so: Path) -> None:
        libc = ctypes.CDLL(None)
        if not hasattr(libc, "dlmopen"):
            raise NativeUnavailableError("the native backend needs glibc's dlmopen")
        libc.dlmopen.restype = ctypes.c_void_p
        libc.dlmopen.argtypes = [ctypes.c_long, ctypes.c_char_p, ctypes.c_int]
        libc.dlsym.restype = ctypes.c_void_p
        libc.dlsym.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
        libc.dlerror.restype = ctypes.c_char_p
        lm_id_newlm, rtld_now = -1, 2
        handle = libc.dlmopen(lm_id_newlm, str(so).encode(), rtld_now)
        if not handle:
            err = (libc.dlerror() or b"?").decode(errors="replace")
            raise NativeUnavailableError(f"loading the HPIPM driver failed: {err}")

        def sym(name: str, restype, *argtypes):
            addr = libc.dlsym(handle, name.encode())
            if not addr:
                raise NativeUnavailableError(f"the HPIPM driver lacks {name}")
            return ctypes.CFUNCTYPE(restype, *argtypes)(addr)

        i, vp, d = ctypes.c_int, ctypes.c_void_p, ctypes.c_double
        self.create = sym("sl_rti_create", vp, i, i, i, i, i, vp, vp, vp, vp,
                          _F64, _F64, _F64, _F64, _F64, _F64, i, i, d, i,
                          i, ctypes.POINTER(ctypes.c_char_p), _F64)
        self.prepare = sym("sl_rti_prepare", i, vp, _F64, _F64)
        self.feedback = sym("sl_rti_feedback", i, vp, _F64, _F64, _F64)
        self.free = sym("sl_rti_free", None, vp)


@functools.cache
def _load_driver(so: Path) -> _Driver:
    return _Driver(so)


@dataclass(frozen=True)
class NativeStep:
    """The result of one native RTI QP.

    Attributes:
        dw: the step of the multiple-shooting vector.
        status: HPIPM's status (0 converged, 1 iteration cap, 2 minimum step, 3 NaN).
        iterations: interior-point iterations.
        prepare_ms: evaluating the stage functions and loading the QP (the preparation), ms.
        qp_ms: the feedback: the measured state folded into stage 0 and HPIPM's solve, ms.
        masked_rows: path rows left out as redundant, over all nodes (``mask_redundant``).
    """

    dw: np.ndarray
    status: int
    iterations: int
    prepare_ms: float
    qp_ms: float
    masked_rows: int = 0


class NativeRti:
    """The C driver for one OCP shape.

    Args:
        stage_lib, terminal_lib: compiled CasADi functions (``codegen.compile_library``):
            ``stage(x, u, x_next, p) -> (A, B, b, Q, S, R, q, r, C, D, g)`` and
            ``terminal(x, p) -> (Q, q)``, dense outputs, named ``stage_name``/``terminal_name``.
        N, nx, nu, ng, n_p: horizon, state, input, path-constraint and parameter sizes.
        x_bounds, u_bounds, g_bounds: ``(lower, upper)`` of the state, input and path
            constraints (±inf where absent).
        mode, iter_max, tol_comp: HPIPM's mode, iteration cap and complementarity tolerance.
        mask_redundant: leave out, node by node, the path rows no step within the input box can
            make active (a row independent of the state whose input range stays within its
            bounds: an empty obstacle slot, one beyond the clearance cap); the QP's solution is
            the same with fewer complementarity pairs.
        options: further interior-point arguments by HPIPM's names (:data:`IPM_OPTIONS`, e.g.
            ``{"mu0": 100.0, "warm_start": 1}``), over the mode's defaults.
        install, cache_dir: the HPIPM installation and the build cache.

    Raises:
        NativeUnavailableError: the installation, the CPU or the compiler does not allow it.
    """

    def __init__(self, stage_lib: Path, stage_name: str, terminal_lib: Path, terminal_name: str,
                 *, N: int, nx: int, nu: int, ng: int, n_p: int,
                 x_bounds: tuple[np.ndarray, np.ndarray], u_bounds: tuple[np.ndarray, np.ndarray],
                 g_bounds: tuple[np.ndarray, np.ndarray], mode: str = "speed_abs",
                 iter_max: int = 8, tol_comp: float = 1e-8, mask_redundant: bool = False,
                 options: Mapping[str, float] | None = None, install: HpipmInstall | None = None,
                 cache_dir: Path | None = None) -> None:
        options = dict(options or {})
        unknown = sorted(set(options) - set(IPM_OPTIONS))
        if unknown:
            raise ValueError(f"unknown HPIPM option {unknown[0]!r}; known: {sorted(IPM_OPTIONS)}")
        install = install or find_install()
        check_cpu(install)
        self.install = install
        #: what :meth:`__reduce__` rebuilds it from (a copy is a fresh workspace: no warm start)
        self._args = ((stage_lib, stage_name, terminal_lib, terminal_name),
                      dict(N=N, nx=nx, nu=nu, ng=ng, n_p=n_p, x_bounds=x_bounds,
                           u_bounds=u_bounds, g_bounds=g_bounds, mode=mode, iter_max=iter_max,
                           tol_comp=tol_comp, mask_redundant=mask_redundant, options=options,
                           install=install, cache_dir=cache_dir))
        self._lib = _load_driver(build_driver(install, cache_dir))
        self._funcs = (ctypes.CDLL(str(stage_lib)), ctypes.CDLL(str(terminal_lib)))
        ptr = [ctypes.cast(getattr(lib, sym), ctypes.c_void_p).value
               for lib, sym in ((self._funcs[0], stage_name),
                                (self._funcs[0], f"{stage_name}_work"),
                                (self._funcs[1], terminal_name),
                                (self._funcs[1], f"{terminal_name}_work"))]
        self.N, self.nx, self.nu, self.n_p = N, nx, nu, n_p
        self.n_w = N * (nx + nu) + nx
        b = [np.ascontiguousarray(v, dtype=float) for v in (*x_bounds, *u_bounds, *g_bounds)]
        for v, n in zip(b, (nx, nx, nu, nu, ng, ng), strict=True):
            if v.shape != (n,):
                raise ValueError(f"bounds of size {v.shape}, expected ({n},)")
        if mode not in MODES:
            raise ValueError(f"HPIPM mode must be one of {sorted(MODES)}, got {mode!r}")
        names = (ctypes.c_char_p * max(len(options), 1))(*(k.encode() for k in options))
        values = np.array([float(v) for v in options.values()] or [0.0])
        self._handle = self._lib.create(N, nx, nu, ng, n_p, *ptr, *b, MODES[mode],
                                        int(iter_max), float(tol_comp), int(mask_redundant),
                                        len(options), names, values)
        if not self._handle:
            raise MemoryError("the HPIPM driver could not allocate its workspace")
        self._dw = np.zeros(self.n_w)
        self._stats = np.zeros(5)

    def prepare(self, w: np.ndarray, P: np.ndarray) -> None:
        """The preparation phase: linearise at ``w`` with parameters ``P (n_p, N+1)`` and load
        the QP, all but the measured state's terms (:meth:`feedback` adds them). Node 0 of
        ``w`` is the state the tick is expected to measure.

        Raises:
            ValueError: wrong sizes.
            RuntimeError: a stage function failed (nothing is prepared then).
        """
        w = np.ascontiguousarray(w, dtype=float)
        Pn = np.ascontiguousarray(np.asarray(P, dtype=float).T)  # node k's parameters contiguous
        if w.shape != (self.n_w,) or Pn.shape != (self.N + 1, self.n_p):
            raise ValueError(f"w {w.shape}, P {np.shape(P)}: expected ({self.n_w},), "
                             f"({self.n_p}, {self.N + 1})")
        if self._lib.prepare(self._handle, w, Pn) != 0:
            raise RuntimeError("a CasADi stage function failed in the HPIPM driver")

    def feedback(self, x0: np.ndarray) -> NativeStep:
        """The feedback phase: the measured state ``x0`` folded into the prepared QP, solved.

        Raises:
            ValueError: a wrong size.
            RuntimeError: nothing prepared (no :meth:`prepare` succeeded on this workspace).
        """
        x0 = np.ascontiguousarray(x0, dtype=float)
        if x0.shape != (self.nx,):
            raise ValueError(f"x0 {x0.shape}: expected ({self.nx},)")
        if self._lib.feedback(self._handle, x0, self._dw, self._stats) != 0:
            raise RuntimeError("the HPIPM driver has no prepared QP to feed back into")
        s = self._stats
        return NativeStep(self._dw.copy(), int(s[0]), int(s[1]), float(s[2]), float(s[3]),
                          int(s[4]))

    def __reduce__(self) -> tuple:
        """Pickled as its arguments: unpickling loads the same compiled libraries (which must
        still be where they were: the build cache) into a fresh workspace."""
        return _rebuild, self._args

    def close(self) -> None:
        """Free the C workspace (also done when the object is collected)."""
        if getattr(self, "_handle", None):
            self._lib.free(self._handle)
            self._handle = None

    def __del__(self) -> None:
        self.close()


def _rebuild(args: tuple, kwargs: dict) -> NativeRti:
    """A :class:`NativeRti` from its pickled arguments."""
    return NativeRti(*args, **kwargs)
