"""Fuzzed scenario and payload files (sims.scenario): every input is a scenario whose numbers are
all finite, or one :class:`ScenarioError` line naming the file; never another exception."""

from __future__ import annotations

from pathlib import Path

import yaml
from hypothesis import example, given
from hypothesis import strategies as st

from sloshless.sims.loop import Scene
from sloshless.sims.scenario import (
    Scenario,
    ScenarioError,
    load_payload,
    load_scenario,
    parse_scenario,
    read_yaml,
    scenarios_dir,
)
from tests.fuzz.strategies import (
    FUZZ,
    assert_finite,
    assert_one_line,
    json_value,
    mutated,
    mutated_text,
)

#: Valid scenarios to mutate: one cup, a payload with a stack, static and thrown obstacles.
NAMES = ("straight-2m", "waiter", "pillar", "thrown-ball", "low-friction")
TEXTS = {n: (scenarios_dir() / f"{n}.yaml").read_text() for n in NAMES}
BASES = {n: read_yaml(scenarios_dir() / f"{n}.yaml") for n in NAMES}


def check_scenario(sc: Scenario) -> None:
    """What the loop takes from a valid scenario holds finite numbers only (the controller's
    own ``controller_config`` is validated by its config model when the controller is built)."""
    assert_finite(sc.model_copy(update={"controller_config": None}), "scenario")
    scene = Scene.from_scenario(sc)
    for payload in (scene.payload, scene.model):
        assert_finite(payload.contacts(), "contacts")
        assert_finite(payload.liquids(), "liquids")
    assert_finite(scene.observed_obstacles(0.5), "obstacles")


def _parse(data: object) -> None:
    try:
        sc = parse_scenario(data, source="fuzz.yaml")
    except ScenarioError as exc:
        assert assert_one_line(exc, ScenarioError).startswith("fuzz.yaml: ")
    else:
        check_scenario(sc)


@FUZZ
@given(st.sampled_from(NAMES).flatmap(lambda n: mutated(BASES[n], max_mutations=4)))
@example(data={**BASES["pillar"], "robot": {"a\nb": 1}})  # the unknown key broke the line
def test_mutated_scenarios_parse_or_get_one_line(data) -> None:
    _parse(data)


@FUZZ
@given(json_value)
def test_any_json_value_is_refused_in_one_line(data) -> None:
    _parse(data)


@FUZZ
@given(st.sampled_from(NAMES).flatmap(lambda n: mutated_text(TEXTS[n])))
@example(text="name: x\x1f\n")  # a reader error: was two lines (its position on the second)
def test_mutated_scenario_files_load_or_get_one_line(scratch: Path, text: str) -> None:
    path = scratch / "scenario.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        sc = load_scenario(path)
    except ScenarioError as exc:
        assert assert_one_line(exc, ScenarioError).startswith(str(path))
    else:
        check_scenario(sc)


@FUZZ
@given(st.sampled_from(["waiter", "straight-2m"]).flatmap(
    lambda n: mutated({"payload": BASES[n].get("payload")} if n == "waiter" else
                      {"cup": BASES[n]["cup"]}, max_mutations=3)))
@example(data={"payload": [{"name": "a\nb", "radius": 0.035, "height": 0.1, "mass": 0.05,
                             "friction": 0.5}]})  # the raw name broke the line; now quoted
@example(data={"payload": [{"name": "cup", "radius": 0.035, "height": 0.1, "mass": 0.05,
                             "friction": 0.5, "a\nb": 1}]})  # the unknown key broke the line
def test_mutated_payload_files_load_or_get_one_line(scratch: Path, data) -> None:
    path = scratch / "payload.yaml"
    path.write_text(yaml.safe_dump(data, allow_unicode=True), encoding="utf-8",
                    errors="surrogatepass")
    try:
        payload = load_payload(path)
    except ScenarioError as exc:
        assert assert_one_line(exc, ScenarioError).startswith(str(path))
    else:
        assert_finite(payload, "payload")
        assert_finite(payload.contacts(), "contacts")
