"""The runner gives the NMPC the cup-tray friction the twin really simulates (low-friction bug)."""

from __future__ import annotations

import pytest

import sims.runner as runner
from sims.scenario import load_scenario, scenarios_dir


@pytest.fixture()
def low_friction():
    return load_scenario(scenarios_dir() / "low-friction.yaml")


def test_nmpc_gets_the_twins_contact_friction(low_friction):
    cfg = runner.controller_config_for(low_friction, "nmpc")
    assert cfg["contact_friction"] == pytest.approx(0.5 * 0.3)


def test_baseline_config_is_untouched(low_friction):
    assert runner.controller_config_for(low_friction, "baseline") == low_friction.controller_config


def test_the_scenarios_config_goes_to_its_own_controller_only(low_friction):
    sc = low_friction.model_copy(update={"controller_config": {"horizon_s": 1.5}})
    assert runner.controller_config_for(sc, "nmpc") == {"horizon_s": 1.5,
                                                        "contact_friction": pytest.approx(0.15)}
    assert runner.controller_config_for(sc, "baseline") is None


def test_an_explicit_contact_friction_wins(low_friction):
    sc = low_friction.model_copy(update={"controller_config": {"contact_friction": 0.1}})
    assert runner.controller_config_for(sc, "nmpc") == {"contact_friction": 0.1}


def test_run_scenario_passes_it_to_the_controller(low_friction, monkeypatch):
    seen = {}

    def fake_make(name, robot, cup, config):
        seen[name] = config
        raise ValueError("stop here")

    monkeypatch.setattr(runner, "make_controller", fake_make)
    with pytest.raises(ValueError, match="stop here"):
        runner.run_scenario(low_friction, "nmpc", robot=object())
    with pytest.raises(ValueError, match="stop here"):
        runner.run_scenario(low_friction, "baseline", robot=object())
    assert seen["nmpc"]["contact_friction"] == pytest.approx(0.15)
    assert seen["baseline"] is None
