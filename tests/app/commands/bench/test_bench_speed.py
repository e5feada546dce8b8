"""``sloshless bench speed``: the tick's split and the real-time factors, per scenario and
variant; bad variants are one-line errors."""

from __future__ import annotations

import json

import pytest

from sloshless.app.cli import main


@pytest.mark.parametrize("spec, words", [
    ("nojson", ["NAME=JSON", "nojson"]),
    ("x={bad", ["--variant x", "not JSON"]),
    ("x=[1]", ["--variant x", "JSON object"]),
    ("default={}", ["'default'", "taken"]),
])
def test_bad_variant_is_one_line(capsys, spec, words):
    assert main(["bench", "speed", "--scenarios", "straight-2m", "--variant", spec]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    for w in words:
        assert w in err


def test_a_variant_that_is_no_solver_configuration_is_named(capsys):
    assert main(["bench", "speed", "--scenarios", "straight-2m", "--no-baseline",
                 "--variant", 'x={"hpipm_options": {"mu_zero": 1}}']) == 2
    err = capsys.readouterr().err
    assert "mu_zero" in err and "Traceback" not in err


@pytest.mark.slow
def test_bench_speed_splits_the_tick_and_measures_both_variants(capsys):
    assert main(["bench", "speed", "--json", "--scenarios", "straight-2m", "--variant",
                 'hpipm-defaults={"qp_mu0": 10, "qp_mu_tol": 1e-8}']) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["variants"]) == {"default", "hpipm-defaults"}
    for v in out["variants"].values():
        (row,) = v["scenarios"]
        assert row["scenario"] == "straight-2m" and row["all_reached"] and not row["spilled"]
        assert row["ticks"] > 100 and row["qp_iterations_mean"] > 0
        assert 0 < row["tick_ms_p50"] <= row["tick_ms_p99"] <= row["tick_ms_max"]
        # the QP is part of a solved tick (the tick's percentiles also count the ticks that
        # only hold at the goal, shorter); the tick runs in two phases: its stage functions in
        # the preparation before it
        assert 0 < row["qp_ms_p50"] <= row["tick_ms_max"] and row["python_ms_p50"] >= 0
        assert row["prepared_share"] > 0.9
        assert 0 < row["stage_ms_p50"] <= row["ahead_ms_p50"]
        assert row["twin_ms_per_sim_s"] > 0 and row["realtime_factor"] > 0
        assert v["summary"]["failures"] == 0 and v["summary"]["all_ok"]
    assert out["variants"]["hpipm-defaults"]["solver"] == {"qp_mu0": 10, "qp_mu_tol": 1e-8}
    # HPIPM's own starting point and tolerance take more interior-point iterations
    assert (out["variants"]["hpipm-defaults"]["summary"]["qp_iterations_mean"]
            > out["variants"]["default"]["summary"]["qp_iterations_mean"])
    (base,) = out["baseline"]["scenarios"]
    assert base["all_reached"] and base["realtime_factor"] > 0
    assert set(out["targets_met"]) == {"tick_p50_ms", "tick_p99_ms", "realtime_factor_nmpc",
                                       "realtime_factor_baseline"}
    assert out["machine"]["cores"] >= 1
