"""The twin with several objects: own bodies, own water, stacks as contacts, per-object reports."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command
from sloshless.controller.kinematics import default_model
from sloshless.controller.payload import Payload
from sloshless.sims.config import TwinConfig
from sloshless.sims.twin import Twin, body_friction


@pytest.fixture(scope="module")
def robot():
    return default_model()


def accelerate(twin: Twin, acc: float, steps: int, v_max: float = 2.0) -> None:
    dt = twin.config.control_dt
    for k in range(steps):
        twin.apply(Command(min(acc * dt * (k + 1), v_max), 0.0, np.zeros(6)))
        twin.step()


def stack(espresso_mu: float, saucer_mu: float = 0.4, fill: float | None = 0.045) -> Payload:
    return Payload.model_validate([
        dict(name="saucer", radius=0.065, height=0.012, mass=0.15, friction=saucer_mu,
             position=[0.065, 0.0]),
        dict(name="espresso", radius=0.03, height=0.07, mass=0.08, friction=espresso_mu,
             on="saucer", position=[0.0, 0.0], fill_height=fill),
    ])


def test_body_friction_gives_each_contact_its_coefficient() -> None:
    pl = Payload.model_validate([
        dict(name="a", shape="box", size=[0.1, 0.1, 0.02], mass=0.2, friction=0.8),
        dict(name="b", radius=0.04, height=0.02, mass=0.1, friction=0.5, on="a"),
        dict(name="c", radius=0.02, height=0.05, mass=0.05, friction=0.3, on="b"),
    ])
    mu = body_friction(pl)
    assert mu[0] == pytest.approx(0.8)  # times the tray link's tray_friction
    assert mu[0] * mu[1] == pytest.approx(0.5)  # b on a
    assert mu[1] * mu[2] == pytest.approx(0.3)  # c on b


def test_a_stacked_object_slides_at_its_own_coefficient_unscaled_by_the_tray(robot) -> None:
    """Espresso on a grippy saucer, mu 0.3 on the saucer, tray_friction 0.5 (rigid water): it
    holds at 2 m/s^2 (< 0.3 g = 2.9; it would slide with 0.3 * 0.5) and slides off the saucer
    at 4 m/s^2 (it would hold with 0.3 times the saucer's body coefficient 1.6 = 0.48)."""
    out = {}
    for acc in (2.0, 4.0):
        cfg = TwinConfig(water=False, tray_friction=0.5)
        with Twin(robot, stack(0.3, saucer_mu=1.6), cfg) as twin:
            accelerate(twin, acc, 40)
            out[acc] = {o.name: o for o in twin.metrics().objects}
    assert out[2.0]["espresso"].max_slip_m < 1e-4
    assert out[4.0]["espresso"].max_slip_m > 0.03
    assert out[4.0]["saucer"].max_slip_m < 1e-4  # 1.6 * 0.5 = 0.8 on the tray: it holds


def test_two_cups_each_with_its_own_water_the_outer_spills_in_a_turn(robot) -> None:
    """Turning on the spot at 2.4 rad/s: the cup farther from the axis (centripetal w^2 r)
    spills, the inner one keeps its water."""
    pl = Payload.model_validate([
        dict(name="outer", radius=0.035, height=0.10, mass=0.05, friction=0.8,
             position=[0.09, 0.0], fill_height=0.08),
        dict(name="inner", radius=0.035, height=0.10, mass=0.05, friction=0.8,
             position=[-0.09, 0.0], fill_height=0.08),
    ])
    with Twin(robot, pl) as twin:
        tel = twin.telemetry()
        radius = {o.name: float(np.hypot(*o.p_world[:2])) for o in tel.objects}
        assert radius["outer"] > radius["inner"] + 0.15
        assert all(o.liquid and o.slosh_deg < 0.05 for o in tel.objects)
        for k in range(300):
            twin.apply(Command(0.0, min(2.4, 2.4 * (k + 1) / 100), np.zeros(6)))
            twin.step()
        m = twin.metrics()
    by = {o.name: o for o in m.objects}
    assert by["outer"].spilled and by["outer"].min_spill_margin < 0.0
    assert not by["inner"].spilled and by["inner"].min_spill_margin > 0.1
    assert by["outer"].max_slosh_deg > by["inner"].max_slosh_deg + 5.0
    # the top-level fields over the whole payload
    assert m.spilled and m.min_spill_margin == pytest.approx(by["outer"].min_spill_margin)
    assert m.max_slosh_deg == pytest.approx(by["outer"].max_slosh_deg)
    assert not m.cup_fell


def test_a_stack_rides_a_gentle_move(robot) -> None:
    with Twin(robot, stack(0.35)) as twin:
        tel = twin.telemetry()
        saucer, espresso = tel.objects
        assert espresso.p_tray == pytest.approx([0.065, 0.0, 0.012], abs=2e-4)  # on the saucer
        ramp = [min(0.5, 0.005 * (k + 1)) for k in range(100)]
        for v in ramp + [0.5] * 100 + ramp[::-1] + [0.0] * 100:  # 0.5 m/s^2 up and down
            twin.apply(Command(v, 0.0, np.zeros(6)))
            twin.step()
        m = twin.metrics()
    for o in m.objects:
        assert o.max_slip_m < 1e-4 and o.max_tilt_deg < 0.5 and not o.fell and not o.spilled
    assert m.objects[1].min_spill_margin < 0.95  # its water did move


def test_a_yanked_saucer_leaves_the_espresso_behind(robot) -> None:
    """6 m/s^2 with the espresso at mu 0.1 on its saucer: the saucer (mu 1.0) rides along, the
    espresso slides off it (fell, reported by name) and its water pours out."""
    with Twin(robot, stack(0.1, saucer_mu=1.0)) as twin:
        accelerate(twin, 6.0, 30)
        for _ in range(50):
            twin.step()
        m = twin.metrics()
        tel = twin.telemetry()
    saucer, espresso = m.objects
    assert saucer.name == "saucer" and not saucer.fell and saucer.max_slip_m < 1e-3
    assert espresso.name == "espresso" and espresso.fell and espresso.spilled
    assert espresso.max_slip_m > 0.065  # beyond the saucer's rim
    assert m.cup_fell and m.fell_t is not None and m.spilled
    assert tel.objects[1].fell and not tel.objects[0].fell
    assert tel.cup_fell is False  # the first object's snapshot: the saucer


def test_every_object_is_reported_by_name_and_to_dict_is_json(robot) -> None:
    pl = Payload.model_validate([
        dict(name="cup", radius=0.035, height=0.10, mass=0.05, friction=0.5,
             position=[-0.08, 0.05], fill_height=0.07),
        dict(name="bottle", radius=0.035, height=0.255, mass=0.827, friction=0.26,
             position=[-0.08, -0.06]),
        dict(name="box", shape="box", size=[0.08, 0.06, 0.05], mass=0.3, friction=0.5,
             position=[0.07, 0.0]),
    ])
    with Twin(robot, pl) as twin:
        for _ in range(100):
            twin.apply(Command.zero())
            twin.step()
        tel, m = twin.telemetry(), twin.metrics()
    assert [o.name for o in tel.objects] == ["cup", "bottle", "box"]
    assert [o.name for o in m.objects] == ["cup", "bottle", "box"]
    for o, place in zip(tel.objects, pl.placements(), strict=True):
        assert o.p_tray == pytest.approx(place, abs=2e-4)
        assert o.slip_m < 1e-4 and o.tilt_deg < 0.05 and not o.fell
    assert [o.liquid for o in tel.objects] == [True, False, False]
    assert tel.p_tray_cup == pytest.approx(tel.objects[0].p_tray)  # the first object
    assert m.max_cup_slip_m == pytest.approx(max(o.max_slip_m for o in m.objects))
    d = json.loads(json.dumps(tel.to_dict()))
    assert d["objects"][2]["name"] == "box" and len(d["objects"][2]["quat_world_wxyz"]) == 4
    assert json.loads(json.dumps(m.to_dict()))["objects"][1]["name"] == "bottle"


def test_set_payload_and_bad_payloads(robot) -> None:
    with Twin(robot, CupConfig()) as twin:
        assert twin.payload.names == ["cup"]
        with pytest.raises(ValueError, match=r"payload\[1\] \(b\): position: overlaps 'a'"):
            twin.set_payload([
                dict(name="a", radius=0.03, height=0.1, mass=0.1, friction=0.5),
                dict(name="b", radius=0.03, height=0.1, mass=0.1, friction=0.5,
                     position=[0.03, 0.0]),
            ])
        assert twin.payload.names == ["cup"]  # nothing changed
        twin.set_payload(stack(0.35))
        assert [o.name for o in twin.telemetry().objects] == ["saucer", "espresso"]
        twin.reset((0.0, 0.0, 0.0), twin.state().q, payload=CupConfig(fill_height=0.05))
        assert twin.payload.names == ["cup"] and twin.cup.fill_height == 0.05


def test_an_object_placed_inside_the_arm_is_refused_naming_it_and_nothing_changes(
        tmp_path) -> None:
    """The Gen3 with its tray 5 cm beyond the flange (instead of the shipped 15 cm): the
    waiter's glass stands in the wrist. Reset and set_payload say so in one line and keep the
    payload there was, instead of the glass being knocked off as the twin settles."""
    import warnings

    from sloshless.controller.kinematics import RobotModel
    from sloshless.controller.robot_description import (
        ROBOTS_DIR,
        RobotFileWarning,
        load_robot_description,
    )
    from sloshless.sims.scenario import load_scenario, scenarios_dir

    text = (ROBOTS_DIR / "jackal-gen3.yaml").read_text()
    assert "xyz: [0.0, 0.0, 0.15]" in text
    text = text.replace("xyz: [0.0, 0.0, 0.15]", "xyz: [0.0, 0.0, 0.05]").replace(
        "urdf: gen3/", f"urdf: {ROBOTS_DIR / 'gen3'}/")
    (tmp_path / "gen3-short.yaml").write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)  # its meshes are not vendored
        gen3 = RobotModel(load_robot_description(tmp_path / "gen3-short.yaml"))
    waiter = load_scenario(scenarios_dir() / "waiter.yaml").payload
    with Twin(gen3, CupConfig()) as twin:
        twin.reset((0.0, 0.0, 0.0), gen3.home)
        with pytest.raises(ValueError, match=r"payload: 'left' stands \d+ mm deep in the "
                                             r"robot's link \w+ where it is placed"):
            twin.set_payload(waiter)
        assert [o.name for o in twin.metrics().objects] == ["cup"]  # the one cup, still
        with pytest.raises(ValueError, match="'left' stands"):
            twin.reset((0.0, 0.0, 0.0), gen3.home, payload=waiter)
        assert [o.name for o in twin.metrics().objects] == ["cup"]
