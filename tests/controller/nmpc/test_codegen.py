"""Generated C equals the SX function; the cache is reused; without a compiler the SX is used."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from sloshless.controller.nmpc import codegen


def _fn():
    x = ca.SX.sym("x", 3)
    return ca.Function("nmpc_cg_test", [x], [ca.sin(x) * x[0], ca.sumsqr(x)])


def test_compiled_equals_sx_and_is_cached(tmp_path):
    fn = _fn()
    compiled, ok = codegen.compile_cached(fn, tmp_path)
    if codegen.compiler() is None:
        assert not ok
        pytest.skip("no C compiler found (codegen.compiler() is None): nothing compiled to compare")
    assert ok
    x = np.array([0.3, -1.2, 2.0])
    for a, b in zip(compiled(x), fn(x), strict=True):
        assert np.allclose(np.asarray(a), np.asarray(b), atol=1e-12)
    (so,) = list(tmp_path.glob("*.so"))
    mtime = so.stat().st_mtime_ns
    again, ok = codegen.compile_cached(fn, tmp_path)
    assert ok and so.stat().st_mtime_ns == mtime  # reused, not rebuilt
    assert np.allclose(np.asarray(again(x)[1]), np.asarray(fn(x)[1]))


def test_no_compiler_falls_back_to_sx(tmp_path, monkeypatch):
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    fn = _fn()
    out, ok = codegen.compile_cached(fn, tmp_path)
    assert not ok and out is fn


def test_a_changed_function_gets_a_new_key():
    x = ca.SX.sym("x")
    a = ca.Function("nmpc_cg_key", [x], [2 * x])
    b = ca.Function("nmpc_cg_key", [x], [3 * x])
    assert codegen.function_key(a) != codegen.function_key(b)


def test_concurrent_builders_of_one_library_compile_it_once(tmp_path, monkeypatch):
    """Builders in other processes (the build worker, ``sloshless prepare``) wait on the
    library's lock for the one compiling it, then load what it built."""
    import multiprocessing

    if codegen.compiler() is None:
        pytest.skip("no C compiler found: nothing to compile")
    fn = _fn()
    real_build = codegen._build
    builds = []

    def slow_build(*args, **kwargs):
        builds.append(1)
        real_build(*args, **kwargs)

    monkeypatch.setattr(codegen, "_build", slow_build)
    so = tmp_path / f"{fn.name()}_{codegen.function_key(fn)}.so"
    ctx = multiprocessing.get_context("spawn")  # as the service's worker (no inherited lock)
    with codegen.build_lock(so):  # another process is building it: it holds the lock
        other = ctx.Process(target=codegen.compile_library, args=(fn, tmp_path))
        other.start()
        other.join(5.0)
        assert other.is_alive()  # waiting for the lock, not compiling beside it
        real_build(fn, codegen.compiler(), codegen.OPT_FLAGS[0], so)
        inode = so.stat().st_ino
    other.join(60)
    assert other.exitcode == 0
    assert so.stat().st_ino == inode  # the other process loaded it: not compiled again
    assert codegen.compile_library(fn, tmp_path) == so and builds == []  # built once, here


def test_codegen_flags_from_the_environment(monkeypatch):
    """``SLOSHLESS_CODEGEN_FLAGS`` replaces the optimisation flags (and so the cache key)."""
    monkeypatch.delenv(codegen.ENV_FLAGS, raising=False)
    assert codegen.opt_flags_default() == codegen.OPT_FLAGS
    monkeypatch.setenv(codegen.ENV_FLAGS, " -O0  -g ")
    assert codegen.opt_flags_default() == (("-O0", "-g"),)
    x = ca.SX.sym("x")
    fn = ca.Function("f", [x], [x * x])
    assert codegen.function_key(fn, ("-O0", "-g")) != codegen.function_key(fn)
