"""Every script in ``examples/`` runs as a user runs it (``python examples/NAME.py ARGS`` from the
repository root, in a subprocess) and does what its docstring says: exit 0 and the output (and
files) it promises. Examples that start a service, run the NMPC or start Ray are ``slow``."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_example(name: str, *args: str, timeout: float = 900.0) -> str:
    """Run ``examples/name`` with ``args``; its stdout (stderr shown if it fails)."""
    env = {k: v for k, v in os.environ.items()  # the service's defaults, as a user has them
           if not k.startswith("SLOSHLESS_") or k in ("SLOSHLESS_CACHE_DIR", "SLOSHLESS_DATA_DIR")}
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{name} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


TESTED = {"carry_a_cup.py", "01_waiter_plot.py", "02_custom_payload.py", "03_obstacle_scene.py",
          "04_rest_client.py", "05_websocket_telemetry.py", "06_read_recording.py",
          "07_small_sweep.py"}


def test_every_example_has_a_test() -> None:
    scripts = {p.name for p in EXAMPLES.glob("*.py") if not p.name.startswith("_")}
    assert scripts == TESTED, f"examples without a test: {scripts - TESTED}; " \
                              f"tests of missing examples: {TESTED - scripts}"
    for name in scripts:
        text = (EXAMPLES / name).read_text()
        assert text.startswith('"""'), f"{name}: starts with its docstring"
        assert 'if __name__ == "__main__":' in text or name == "carry_a_cup.py", name


@pytest.mark.slow
def test_carry_a_cup_runs_the_readme_example() -> None:
    out = run_example("carry_a_cup.py")
    lines = [ln for ln in out.splitlines() if ": reached" in ln]
    assert [ln.split(":")[0].strip() for ln in lines] == ["baseline", "nmpc"], out
    assert all("reached True" in ln and "spilled False" in ln for ln in lines), out


def test_01_waiter_plot_writes_the_png(tmp_path: Path) -> None:
    png = tmp_path / "waiter.png"
    out = run_example("01_waiter_plot.py", "--controller", "baseline", "--out", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    names = re.findall(r"^\s*(\w+): spilled False", out, re.M)
    assert names == ["left", "bottle", "saucer", "espresso"], out
    assert "goal reached True" in out and f"plot: {png}" in out, out


def test_02_custom_payload_carries_it_and_refuses_a_bad_one() -> None:
    out = run_example("02_custom_payload.py")
    assert "payload: mug, tin, coaster, glass" in out, out
    assert re.search(r"^\s+mug: freeboard 25 mm, first slosh mode [\d.]+ Hz", out, re.M), out
    assert "baseline: reached True" in out and "spilled False" in out, out
    assert re.findall(r"^\s*(\w+): slid .* fell False$", out, re.M) == [
        "mug", "tin", "coaster", "glass"], out
    assert "refused: payload[0] (pot): position: off the tray" in out, out


@pytest.mark.slow
def test_03_obstacle_scene_the_nmpc_goes_around_the_baseline_into_it() -> None:
    out = run_example("03_obstacle_scene.py")
    nmpc = next(ln for ln in out.splitlines() if ln.strip().startswith("nmpc:"))
    base = next(ln for ln in out.splitlines() if ln.strip().startswith("baseline:"))
    assert "reached True" in nmpc and "collisions 0" in nmpc and "spilled False" in nmpc, out
    assert float(re.search(r"min clearance ([+-][\d.]+)", nmpc)[1]) > 0.0, out
    assert "reached False" in base and float(re.search(r"min clearance ([+-][\d.]+)",
                                                       base)[1]) <= 0.0, out


@pytest.fixture(scope="module")
def service():
    """One service for the REST and WebSocket examples: the one their ``--start`` starts
    (``examples/_service.py``: serve on a free loopback port, the baseline, a random token),
    passed to them as ``--url`` and ``--token`` as a user passes theirs."""
    sys.path.insert(0, str(EXAMPLES))
    try:
        import _service
    finally:
        sys.path.remove(str(EXAMPLES))
    args = argparse.Namespace(start=True, url=None, token=None)
    with _service.service(args) as svc:
        assert svc.token and httpx.get(f"{svc.url}/api/state").status_code == 401
        yield svc


@pytest.mark.slow
def test_04_rest_client_sends_a_goal_and_reads_telemetry(service) -> None:
    out = run_example("04_rest_client.py", "--url", service.url, "--token", service.token)
    assert "bridge sim" in out, out
    gid = re.search(r"goal (g\d+) sent", out)[1]
    assert re.search(r"t +[\d.]+ s +active +tray x", out), out  # telemetry while it moved
    assert f"goal {gid}: reached" in out and f"('{gid}', 'reached')" in out, out


@pytest.mark.slow
def test_05_websocket_client_streams_frames_until_the_goal_ends(service) -> None:
    out = run_example("05_websocket_telemetry.py", "--url", service.url, "--token",
                      service.token)
    assert "objects ['cup']" in out, out
    seqs = [int(s) for s in re.findall(r"seq +(\d+) ", out)]
    assert len(seqs) >= 2 and seqs == sorted(seqs), out
    assert re.search(r"goal +active .* controller baseline ok", out), out
    m = re.search(r"(\d+) frames received; goal (g\d+): reached", out)
    assert m and int(m[1]) >= len(seqs), out


@pytest.mark.slow
@pytest.mark.parametrize(("name", "says"), [("04_rest_client.py", "401 Authorization: wrong token"),
                                            ("05_websocket_telemetry.py", "refused (403)")])
def test_the_service_examples_refuse_a_wrong_token_in_one_line(service, name, says) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SLOSHLESS_")}
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), "--url", service.url,
                           "--token", "wrong"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 1 and says in proc.stderr, proc
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc


def test_06_read_recording_lists_and_decodes_every_channel(tmp_path: Path) -> None:
    out = run_example("06_read_recording.py")
    assert "recorded" in out and "straight-2m" in out, out
    assert re.search(r"attachment robot.urdf \(application/xml, \d+ bytes\)", out), out
    topics = dict(re.findall(r"^\s+(/\S+)\s+(\d+) messages", out, re.M))
    for topic in ("/telemetry", "/commands", "/tf", "/scene/payload"):
        assert int(topics.get(topic, 0)) > 100, out
    assert float(re.search(r"largest slosh angle in /telemetry: ([\d.]+)", out)[1]) > 0.0, out
    assert "first /tf:" in out and "world->base_link" in out, out


@pytest.mark.slow
def test_07_small_sweep_runs_on_a_local_ray(tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the scale extra (Ray) is not installed")
    out_dir = tmp_path / "sweep"
    out = run_example("07_small_sweep.py", "--samples", "2", "--out", str(out_dir))
    assert sorted(re.findall(r"(straight-2m/baseline/\d): reached", out)) == [
        "straight-2m/baseline/0", "straight-2m/baseline/1"], out
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["n"] == 2 and summary["errors"] == 0, summary
    assert any((out_dir / "rows").iterdir()) and (out_dir / "spill_vs_factors.png").is_file()
