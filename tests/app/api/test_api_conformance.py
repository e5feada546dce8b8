"""The API against its own OpenAPI schema: schemathesis (``st run --checks all``) against a real
``sloshless serve`` on a free port (pybullet twin, baseline controller), once without a token and
once with one. 0 server errors and no failed check.

What is decided against is in ``tests/app/schemathesis.toml``, each with its reason: a
schema-valid body may get a 422 naming the field (rules the schema cannot express), a 413 counts
as a rejection, and ``use_after_free`` is off because DELETE /api/goals/{id} cancels and keeps
the goal (documented in the schema).

Modest and repeatable: ``--generation-deterministic`` (no random seed), at most 10 examples per
operation in the fuzzing phase (deterministic mode keeps no example database), no coverage phase
for ``POST /api/trajectories/check`` (each accepted body is a replay of the trajectory: the
slowest operation by far). The run with the token is about the token: the examples and coverage
phases (missing and wrong ``Authorization``, every check), without the trajectory check and the
payload/cup routes (each accepted body rebuilds the twin's payload; all three are fuzzed in the
first run, and their token checks are in test_security.py), with valid data only
(``--mode positive``): the missing and wrong ``Authorization`` are the ``ignored_auth`` check's
probes, sent once per operation on an accepted request with the token; an invalid body with the
token gets the same 422 from the same validation as in the first run, which sends every
operation invalid data (that was three quarters of this run's time, for no check of the token).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from tests.app.helpers import free_port, wait_for

pytestmark = pytest.mark.slow

CONFIG = Path(__file__).parents[1] / "schemathesis.toml"
TOKEN = "conformance-token-42"


def _serve(token: str | None, tmp_path: Path) -> tuple[subprocess.Popen, str]:
    port = free_port()
    exe = Path(sys.executable).with_name("sloshless")
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("SLOSHLESS_") or k == "SLOSHLESS_DATA_DIR"}
    if token:
        env["SLOSHLESS_TOKEN"] = token
    log = open(tmp_path / "serve.log", "w")  # noqa: SIM115 - closed with the process
    proc = subprocess.Popen([str(exe), "serve", "--port", str(port), "--no-viewer",
                             "--controller", "baseline"], stdout=log, stderr=subprocess.STDOUT,
                            env=env)
    url = f"http://127.0.0.1:{port}"

    def ready() -> bool:
        if proc.poll() is not None:
            raise AssertionError("serve exited:\n" + (tmp_path / "serve.log").read_text())
        try:
            return httpx.get(url + "/api/health", timeout=5).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(ready, timeout=90.0, period=0.2)
    return proc, url


def _schemathesis(url: str, tmp_path: Path, *extra: str) -> tuple[int, str]:
    st = Path(sys.executable).with_name("st")
    cmd = [str(st), "--config-file", str(CONFIG), "run", f"{url}/openapi.json",
           "--checks", "all", "--max-examples", "10", "--generation-deterministic",
           "--request-timeout", "30", "--no-color",
           "--output-truncate", "true", *extra]
    run = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=400)
    return run.returncode, run.stdout + run.stderr


@pytest.mark.parametrize("token", [None, TOKEN], ids=["no-token", "token"])
def test_schemathesis_finds_no_server_error_and_no_failed_check(token: str | None,
                                                                 tmp_path: Path) -> None:
    proc, url = _serve(token, tmp_path)
    try:
        schema = httpx.get(url + "/openapi.json").json()
        ops = [op for path in schema["paths"].values() for op in path.values()]
        if token is None:  # nothing declares security the service does not ask for
            assert "securitySchemes" not in schema.get("components", {})
            assert not any("security" in op for op in ops)
            extra: tuple[str, ...] = ()
        else:
            assert schema["components"]["securitySchemes"]["HTTPBearer"]["scheme"] == "bearer"
            assert sum("security" in op for op in ops) == len(ops) - 1  # all but health
            extra = ("--header", f"Authorization: Bearer {token}", "--phases", "examples,coverage",
                     "--mode", "positive",
                     "--exclude-path-regex", "^/api/(trajectories/(check|execute)|payload|cup)$")
        code, out = _schemathesis(url, tmp_path, *extra)
        summary = out[out.find("=== SUMMARY"):] if "=== SUMMARY" in out else out[-4000:]
        assert code == 0, f"schemathesis failed:\n{out[-12000:]}"
        assert "Server error" not in out and "passed" in summary, summary
        assert proc.poll() is None, "the service died under the fuzzer"
        assert httpx.get(url + "/api/health").json()["loop"]["running"]
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
