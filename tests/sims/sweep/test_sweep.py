"""Robustness sweeps: specs, seeded draws, the scenario of a sample, the summary, and a small real
sweep on a local Ray (rows, summary, plots, resume)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from sloshless.app.cli import main
from sloshless.sims.scenario import ScenarioError
from sloshless.sims.sweep.execute import SweepError, run_sweep
from sloshless.sims.sweep.report import summarize
from sloshless.sims.sweep.spec import (
    SweepSpec,
    SweepSpecError,
    draw_factors,
    load_spec,
    resolve_scenario,
    scenario_for,
)

SPEC = {
    "name": "t", "seed": 5, "samples": 3, "scenarios": ["straight-2m"],
    "controllers": ["baseline"],
    "factors": {"latency_s": {"uniform": [0.0, 0.04]},
                "friction_scale": {"uniform": [0.7, 1.3]},
                "fill_offset_m": {"choice": [-0.01, 0.01]}},
    "fixed": {"odom_pos_noise_m": 0.002},
}


def spec(**kw) -> SweepSpec:
    return SweepSpec.model_validate({**SPEC, **kw})


def write_spec(tmp_path: Path, data: dict) -> Path:
    import yaml

    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


# ---------------------------------------------------------------------------- specs and draws
def test_bad_specs_get_one_line_naming_the_field(tmp_path) -> None:
    cases = [
        ({"factors": {"lag": {"uniform": [0, 1]}}}, "factor 'lag' is unknown"),
        ({"factors": {"latency_s": {"uniform": [0.1, 0.0]}}}, "factors.latency_s"),
        ({"factors": {"latency_s": {"uniform": [0, 1], "choice": [1.0]}}}, "exactly one"),
        ({"fixed": {"latency_s": 0.01}}, "both drawn and fixed"),
        ({"samples": 0}, "samples"),
        ({"controllers": ["nmpc", "nmpc"]}, "same label"),
        ({"controllers": ["mpc"]}, "controllers[0].name"),
    ]
    for change, words in cases:
        with pytest.raises(SweepSpecError) as exc:
            load_spec(write_spec(tmp_path, {**SPEC, **change}))
        assert words in str(exc.value) and "\n" not in str(exc.value), (change, exc.value)
    with pytest.raises(SweepSpecError, match="no such file"):
        load_spec(tmp_path / "missing.yaml")


def test_draws_are_seeded_per_sample_and_factor() -> None:
    a, b = spec(), spec(controllers=["nmpc", "baseline"])
    assert [draw_factors(a, i) for i in range(3)] == [draw_factors(b, i) for i in range(3)]
    assert draw_factors(a, 0) != draw_factors(a, 1)
    more = spec(factors={**SPEC["factors"], "mass_scale": {"uniform": [0.9, 1.1]}})
    assert {k: v for k, v in draw_factors(more, 1).items() if k != "mass_scale"} \
        == draw_factors(a, 1)
    assert draw_factors(spec(seed=6), 0) != draw_factors(a, 0)
    f = draw_factors(a, 2)
    assert 0.0 <= f["latency_s"] <= 0.04 and f["fill_offset_m"] in (-0.01, 0.01)
    assert f["odom_pos_noise_m"] == 0.002


def test_a_sample_changes_the_truth_and_keeps_the_model() -> None:
    sp = spec(factors={"friction_scale": {"choice": [0.7]}, "fill_offset_m": {"choice": [0.01]},
                       "latency_s": {"choice": [0.03]}})
    base = resolve_scenario("low-friction")
    sc = scenario_for(sp, base, 0)
    truth, model = sc.payload.objects[0], sc.model_payload().objects[0]
    nominal = base.payload.objects[0]
    assert truth.friction == pytest.approx(0.7 * nominal.friction)
    assert truth.fill_height == pytest.approx(nominal.fill_height + 0.01)
    # the model is what the controllers had before: the tray's friction applied once
    assert model == base.model_payload().objects[0]
    assert model.fill_height == nominal.fill_height
    assert sc.twin.tray_friction == base.twin.tray_friction
    r = sc.twin.realism
    assert r.state_latency_s == pytest.approx(0.015) and r.command_latency_s == pytest.approx(0.015)
    assert r.odom_pos_noise_m == 0.002 and r.seed == scenario_for(sp, base, 0).twin.realism.seed
    assert r.seed != scenario_for(sp, base, 1).twin.realism.seed
    plain = scenario_for(spec(factors={}, fixed={}), base, 0)
    assert plain.payload == base.payload and plain.model.payload is None


def test_random_goals_and_a_bad_sample() -> None:
    sp = spec(random_goal={"x": [1.0, 2.0], "y": [-0.5, 0.5]}, duration=12.0)
    sc = scenario_for(sp, resolve_scenario("straight-2m"), 1)
    (g,) = sc.goals
    assert 1.0 <= g.position[0] <= 2.0 and -0.5 <= g.position[1] <= 0.5
    assert sc.duration == 12.0
    off = spec(factors={"offset_x_m": {"choice": [0.5]}})
    with pytest.raises(ScenarioError, match="sample 0 of scenario 'straight-2m'"):
        scenario_for(off, resolve_scenario("straight-2m"), 0)
    with pytest.raises(ScenarioError, match="no shipped scenario"):
        resolve_scenario("nowhere")


def test_summary_rates_and_bins() -> None:
    sp = spec(controllers=["nmpc", "baseline"], samples=4)
    rows = []
    for i, (lat, spilled) in enumerate([(0.005, False), (0.015, False), (0.025, True),
                                        (0.035, True)]):
        for ctrl in ("nmpc", "baseline"):
            rows.append({"sample": i, "controller": ctrl, "latency_s": lat,
                         "friction_scale": 1.0, "fill_offset_m": 0.01, "spilled": spilled
                         and ctrl == "nmpc", "fell": False, "reached": True,
                         "reach_time_s": 3.0 + i, "min_spill_margin": 0.5, "error": "",
                         "max_cup_slip_m": 0.01 if ctrl == "baseline" and i == 0 else 0.0})
    rows.append({**rows[0], "sample": 9, "error": "x"})  # beyond samples: ignored
    s = summarize(sp, rows)
    assert s["n"] == 8 and s["spill_rate"] == 0.25 and s["errors"] == 0
    assert s["by_controller"]["nmpc"]["spill_rate"] == 0.5
    assert s["by_controller"]["baseline"]["spill_rate"] == 0.0
    assert s["by_controller"]["baseline"]["slip_rate"] == 0.25 and s["slip_rate"] == 0.125
    lat = s["by_factor"]["latency_s"]
    assert lat["nmpc"]["spill_rate"] == [0.0, 0.0, 1.0, 1.0]
    assert lat["nmpc"]["n"] == [1, 1, 1, 1]
    fill = s["by_factor"]["fill_offset_m"]
    assert fill["bins"] == [[-0.01, -0.01], [0.01, 0.01]]
    assert fill["nmpc"]["n"] == [0, 4] and fill["nmpc"]["spill_rate"] == [None, 0.5]
    json.dumps(s)


# ---------------------------------------------------------------------------- a real sweep
@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray", reason="the scale extra (Ray) is not installed")
    from sloshless.sims.sweep.execute import start_ray

    start_ray(None, 2)
    yield ray
    ray.shutdown()


SMALL = {**SPEC, "samples": 2, "duration": 1.0}


@pytest.mark.slow
def test_a_small_local_sweep_writes_rows_summary_plots_and_resumes(local_ray, tmp_path) -> None:
    sp = SweepSpec.model_validate(SMALL)
    out = tmp_path / "out"
    seen: list[dict] = []
    store = run_sweep(sp, out, progress=False, on_row=seen.append)
    rows = store.table().to_pylist()
    assert sorted(r["key"] for r in rows) == ["straight-2m/baseline/0", "straight-2m/baseline/1"]
    for r in rows:
        assert r["error"] == "", r["error"]
        assert r["sim_time_s"] == pytest.approx(1.0)
        assert r["stop_reason"] == "duration" and not r["reached"]
        assert math.isnan(r["reach_time_s"]) and 0.0 < r["min_spill_margin"] <= 1.0
        f = draw_factors(sp, r["sample"])
        assert r["latency_s"] == f["latency_s"] and r["odom_pos_noise_m"] == 0.002
    # resume: one more sample and one more controller run only what is missing
    seen.clear()
    more = SweepSpec.model_validate({**SMALL, "samples": 3,
                                     "controllers": ["baseline", {"name": "baseline",
                                                                  "label": "again"}]})
    store = run_sweep(more, out, progress=False, on_row=seen.append)
    assert sorted(r["key"] for r in seen) == [
        "straight-2m/again/0", "straight-2m/again/1", "straight-2m/again/2",
        "straight-2m/baseline/2"]
    rows = store.table().to_pylist()
    assert len(rows) == 6 and len({r["key"] for r in rows}) == 6
    same = [r for r in rows if r["sample"] == 0]
    assert same[0]["min_spill_margin"] == same[1]["min_spill_margin"]  # seeded: identical runs
    s = summarize(more, rows)
    assert s["n"] == 6 and s["by_controller"]["again"]["n"] == 3
    assert s["reached_rate"] == 0.0 and s["spill_rate"] == 0.0
    # a changed spec is refused, and changes nothing
    with pytest.raises(SweepError, match="another spec"):
        run_sweep(SweepSpec.model_validate({**SMALL, "seed": 6}), out, progress=False)
    changed = {**SMALL, "controllers": [{"name": "baseline", "config": {"max_speed": 0.1}}]}
    with pytest.raises(SweepError, match="controller 'baseline' has changed"):
        run_sweep(SweepSpec.model_validate(changed), out, progress=False)
    assert len(store.table()) == 6


@pytest.mark.slow
def test_the_cli_runs_a_spec_and_prints_the_summary(local_ray, tmp_path, capsys) -> None:
    path = write_spec(tmp_path, {**SMALL, "samples": 1})
    out = tmp_path / "cli"
    assert main(["sweep", str(path), "--local", "--json", "--no-progress",
                 "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert {"n", "spill_rate", "fall_rate", "reached_rate", "by_factor"} <= set(summary)
    assert summary["n"] == 1 and set(summary["by_factor"]) == set(SPEC["factors"])
    assert json.loads((out / "summary.json").read_text()) == summary
    for png in ("spill_vs_factors.png", "reach_time_vs_latency.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = write_spec(tmp_path, {**SMALL, "scenarios": ["nowhere"]})
    assert main(["sweep", str(bad), "--no-progress", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "sloshless sweep: error: scenario 'nowhere': no shipped scenario of that name"


def test_sweep_runs_of_the_nmpc_do_not_depend_on_the_machine_load() -> None:
    from sloshless.sims.sweep.execute import _without_time_budget

    assert _without_time_budget(None) == {"solver": {"time_budget_ms": None}}
    cfg = {"latency_s": 0.02, "solver": {"qp_max_iter": 30}}
    assert _without_time_budget(cfg) == {"latency_s": 0.02,
                                         "solver": {"qp_max_iter": 30, "time_budget_ms": None}}
    assert cfg == {"latency_s": 0.02, "solver": {"qp_max_iter": 30}}  # not changed
    assert _without_time_budget({"solver": {"time_budget_ms": 8.0}})["solver"] == {
        "time_budget_ms": 8.0}


def test_the_shipped_study_loads() -> None:
    sp = load_spec(Path(__file__).parents[3] / "sweeps" / "robustness.yaml")
    assert [c.tag for c in sp.controllers] == ["nmpc", "baseline", "nmpc-robust"]
    assert set(sp.factors) == {"latency_s", "friction_scale", "fill_offset_m", "odom_pos_noise_m"}
    for ref in sp.scenarios:
        resolve_scenario(ref)
