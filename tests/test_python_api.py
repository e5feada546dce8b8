"""The Python API: one package, ``sloshless``, whose ``__all__`` names resolve, which imports
lightly, and which puts nothing called ``app``, ``controller`` or ``sims`` on a user's path."""

from __future__ import annotations

import os
import subprocess
import sys

import sloshless


def _python(code: str, cwd) -> str:
    """``code`` run by this interpreter in ``cwd`` (not the checkout, and with no
    ``PYTHONPATH``: what a user's script sees); its stdout."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True,
                          check=True, env=env)
    return done.stdout.strip()


def test_every_public_name_resolves_and_is_documented() -> None:
    for name in sloshless.__all__:
        value = getattr(sloshless, name)
        if callable(value) and name != "CONTROLLERS":
            assert (value.__doc__ or "").strip(), f"sloshless.{name} has no docstring"
    assert set(dir(sloshless)) >= set(sloshless.__all__)
    assert set(sloshless.__all__) == {"__version__", *sloshless._EXPORTS}


def test_the_layers_install_under_the_project_name_only(tmp_path) -> None:
    out = _python("import importlib.util as u, sloshless\n"
                  "print([n for n in ('app', 'controller', 'sims') if u.find_spec(n)])\n"
                  "print(sloshless.RobotModel.__module__)", tmp_path)
    assert out.splitlines() == ["[]", "sloshless.controller.kinematics"], out


def test_import_is_light(tmp_path) -> None:
    """``import sloshless`` loads none of the heavy libraries; the names load them on use."""
    out = _python("import sys, sloshless\n"
                  "print(sorted(m for m in ('pybullet', 'casadi', 'fastapi', 'pinocchio') "
                  "if m in sys.modules))", tmp_path)
    assert out == "[]", out


def test_a_scenario_loads_through_the_api() -> None:
    scenario = sloshless.load_scenario(sloshless.scenarios_dir() / "straight-2m.yaml")
    assert scenario.name == "straight-2m"
    assert {"nmpc", "baseline"} <= set(sloshless.CONTROLLERS)
