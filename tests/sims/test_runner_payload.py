"""The issue's done criterion on the twin: the waiter's tray (a glass of water, a bottle, an
espresso on its saucer) carried with the NMPC, every object kept, reported by name."""

from __future__ import annotations

import pytest

from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import load_scenario, scenarios_dir

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def waiter():
    return run_scenario(load_scenario(scenarios_dir() / "waiter.yaml"))


def test_waiter_reaches_with_every_object_kept(waiter) -> None:
    assert waiter.all_reached and waiter.stop_reason == "goals done"
    assert [o.name for o in waiter.objects] == ["left", "bottle", "saucer", "espresso"]
    for o in waiter.objects:
        assert not o.spilled and not o.fell, o
        assert o.max_slip_m < 0.005 and o.max_tilt_deg < 2.0, o
    liquids = {o.name: o for o in waiter.objects}
    assert liquids["left"].min_spill_margin < 1.0 and liquids["espresso"].min_spill_margin < 1.0
    assert liquids["bottle"].min_spill_margin == 1.0  # no water to spill


def test_top_level_keys_hold_over_the_whole_payload(waiter) -> None:
    objs = waiter.objects
    assert waiter.min_spill_margin == pytest.approx(min(o.min_spill_margin for o in objs))
    assert waiter.max_cup_slip_m == pytest.approx(max(o.max_slip_m for o in objs))
    assert waiter.max_cup_tilt_deg == pytest.approx(max(o.max_tilt_deg for o in objs))
    assert waiter.spilled == any(o.spilled for o in objs)
    assert waiter.cup_fell == any(o.fell for o in objs)
