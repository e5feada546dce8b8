"""Sweep specs: a seeded, randomised robustness study as YAML (``sloshless sweep SPEC.yaml``).

Example (``sweeps/robustness.yaml`` is the shipped one)::

    name: robustness
    seed: 1
    samples: 40                       # factor draws; each runs every scenario x controller
    scenarios: [full-cup]             # shipped names or paths to scenario files
    controllers: [nmpc, baseline]     # or {name: nmpc, label: nmpc-dc, config: {...}}
    factors:                          # what is drawn per sample
      latency_s: {uniform: [0.0, 0.04]}
      friction_scale: {uniform: [0.7, 1.3]}
      fill_offset_m: {uniform: [-0.01, 0.01]}
      odom_pos_noise_m: {choice: [0.0, 0.005]}
    fixed: {arm_lag_s: 0.02}          # held the same in every run

Factors (each a number, ``{uniform: [lo, hi]}``, ``{normal: [mean, std]}`` or
``{choice: [...]}``):

- any field of :class:`sims.realism.RealismConfig` but ``seed`` (the twin's real-robot effects,
  in its units), set under the scenario's ``twin.realism``;
- ``latency_s``: the loop's round trip, s: half as state latency, half as command latency;
- model mismatch, through the scenario's ``model: {payload: ...}`` override (the controllers
  plan with the scenario's payload, the twin simulates the changed one):
  ``friction_scale`` (every object's friction with its support times this),
  ``fill_offset_m`` (every container's water this much higher, m; kept 2 mm below the rim and
  above 5 mm), ``mass_scale`` (every object's mass times this), ``damping_scale`` (every
  container's slosh damping ratio times this), ``offset_x_m`` / ``offset_y_m`` (every object
  standing on the tray moved by this in the tray frame, m).

``random_goal`` replaces each scenario's goals by one goal drawn per sample (world frame,
ranges in m and rad). Draws are seeded by ``(seed, sample, factor name)``: the same sample has
the same factors (and the same noise sequence in the twin) for every controller and scenario, so
the controllers are compared on paired runs, and adding a factor leaves the others' draws alone.
"""

from __future__ import annotations

import hashlib
import json
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import (
    Field,
    PositiveFloat,
    ValidationError,
    field_validator,
    model_validator,
)

from sloshless.controller.payload import Payload
from sloshless.controller.validation import FiniteFrozenModel
from sloshless.sims.loop import ReachCriteria
from sloshless.sims.realism import RealismConfig
from sloshless.sims.scenario import (
    ControllerName,
    Scenario,
    ScenarioError,
    format_validation_error,
    load_scenario,
    read_yaml,
    scenarios_dir,
)

#: Factors that change the truth against the controllers' model.
MISMATCH_FACTORS = ("friction_scale", "fill_offset_m", "mass_scale", "damping_scale",
                    "offset_x_m", "offset_y_m")
#: Factors that are the twin's real-robot effects.
REALISM_FACTORS = tuple(f for f in RealismConfig.model_fields if f != "seed")
FACTORS = ("latency_s", *REALISM_FACTORS, *MISMATCH_FACTORS)
_NEUTRAL = {"friction_scale": 1.0, "mass_scale": 1.0, "damping_scale": 1.0}


class Distribution(FiniteFrozenModel):
    """One factor's distribution: exactly one of ``uniform``, ``normal``, ``choice``."""

    uniform: tuple[float, float] | None = Field(None, description="[low, high]")
    normal: tuple[float, PositiveFloat] | None = Field(None, description="[mean, std]")
    choice: list[float] | None = Field(None, min_length=1, max_length=100,
                                       description="values drawn with equal probability")

    @model_validator(mode="after")
    def _one(self) -> Distribution:
        given = [k for k in ("uniform", "normal", "choice") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform, normal, choice")
        if self.uniform is not None and not self.uniform[0] <= self.uniform[1]:
            raise ValueError("uniform: low must not exceed high")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        """One value."""
        if self.uniform is not None:
            return float(rng.uniform(*self.uniform))
        if self.normal is not None:
            return float(rng.normal(*self.normal))
        return float(self.choice[int(rng.integers(len(self.choice)))])

    @property
    def bounds(self) -> tuple[float, float]:
        """The range values fall in (a normal's: mean +- 2 std)."""
        if self.uniform is not None:
            return self.uniform
        if self.normal is not None:
            return (self.normal[0] - 2 * self.normal[1], self.normal[0] + 2 * self.normal[1])
        return (min(self.choice), max(self.choice))


class ControllerEntry(FiniteFrozenModel):
    """A controller of the study; ``label`` names it in the rows (default: ``name``)."""

    name: ControllerName
    label: str | None = Field(None, min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_.\-]+$")
    config: dict[str, Any] | None = Field(None, description="passed to the controller")

    @property
    def tag(self) -> str:
        """Its name in rows and plots."""
        return self.label or self.name


class RandomGoal(FiniteFrozenModel):
    """One goal drawn per sample, uniformly in these ranges (world frame)."""

    x: tuple[float, float] = Field(description="m")
    y: tuple[float, float] = Field(description="m")
    z: tuple[float, float] = Field((0.75, 0.85), description="m")
    yaw: tuple[float, float] = Field((0.0, 0.0), description="rad")
    timeout: PositiveFloat = Field(25.0, le=3600.0, description="s")


class SweepSpec(FiniteFrozenModel):
    """A robustness study (module docstring)."""

    name: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.\-]+$")
    description: str = Field("", max_length=4000)
    seed: int = Field(0, ge=0, le=2**32 - 1)
    samples: int = Field(ge=1, le=100_000, description="factor draws")
    scenarios: list[str] = Field(min_length=1, max_length=50,
                                 description="shipped scenario names or scenario file paths")
    controllers: list[ControllerEntry] = Field(min_length=1, max_length=10)
    factors: dict[str, Distribution] = Field(default_factory=dict)
    fixed: dict[str, float] = Field(default_factory=dict, description="factors held constant")
    random_goal: RandomGoal | None = None
    duration: PositiveFloat | None = Field(None, le=3600.0,
                                           description="s of simulated time per run (override)")
    criteria: ReachCriteria = ReachCriteria()

    @field_validator("controllers", mode="before")
    @classmethod
    def _names(cls, v: Any) -> Any:
        return [{"name": c} if isinstance(c, str) else c for c in v] if isinstance(v, list) else v

    @model_validator(mode="after")
    def _known(self) -> SweepSpec:
        for name in (*self.factors, *self.fixed):
            if name not in FACTORS:
                raise ValueError(f"factor {name!r} is unknown (one of: {', '.join(FACTORS)})")
        both = set(self.factors) & set(self.fixed)
        if both:
            raise ValueError(f"factor {sorted(both)[0]!r} is both drawn and fixed")
        tags = [c.tag for c in self.controllers]
        if len(set(tags)) != len(tags):
            raise ValueError("controllers: two entries with the same label")
        return self

    def digest(self) -> str:
        """A short hash of what decides each row but the controllers and the number of samples
        (a results folder can take more samples or more controllers: the draws of a sample do
        not depend on either)."""
        data = self.model_dump(mode="json", exclude={"controllers", "samples", "description"})
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]

    def controller_digests(self) -> dict[str, str]:
        """A short hash of each controller entry, by label."""
        return {c.tag: hashlib.sha256(c.model_dump_json().encode()).hexdigest()[:16]
                for c in self.controllers}


class SweepSpecError(ValueError):
    """A spec that cannot be used; the message names the file and the field."""


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec (read like scenario files: :func:`read_yaml`).

    Raises:
        SweepSpecError: unreadable, bad YAML or a field that does not validate.
    """
    try:
        data = read_yaml(path)
    except ScenarioError as exc:
        raise SweepSpecError(str(exc)) from None
    if not isinstance(data, dict):
        raise SweepSpecError(f"{path}: expected a mapping of fields at the top level")
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise SweepSpecError(f"{path}: {format_validation_error(exc)}") from None


def _rng(seed: int, sample: int, what: str) -> np.random.Generator:
    return np.random.default_rng([seed, sample, zlib.crc32(what.encode())])


def draw_factors(spec: SweepSpec, sample: int) -> dict[str, float]:
    """The factor values of ``sample`` (drawn and fixed), by name."""
    out = {k: float(v) for k, v in spec.fixed.items()}
    for name, dist in spec.factors.items():
        out[name] = dist.draw(_rng(spec.seed, sample, name))
    return out


def run_seed(spec: SweepSpec, sample: int) -> int:
    """The twin's noise seed of ``sample`` (the same for every controller and scenario)."""
    return int(np.random.SeedSequence([spec.seed, sample]).generate_state(1, np.uint64)[0]
               & 0x7FFF_FFFF_FFFF_FFFF)


def resolve_scenario(ref: str, base_dir: Path | None = None) -> Scenario:
    """A shipped scenario by name, or a scenario file (relative to ``base_dir`` or the cwd).

    Raises:
        ScenarioError: no such scenario, or a bad file.
    """
    if ref.endswith((".yaml", ".yml")):
        p = Path(ref)
        if not p.is_absolute() and base_dir is not None and not p.exists():
            p = base_dir / p
        return load_scenario(p)
    path = scenarios_dir() / f"{ref}.yaml"
    if not path.exists():
        raise ScenarioError(f"scenario {ref!r}: no shipped scenario of that name")
    return load_scenario(path)


def _truth_payload(payload: Payload, f: dict[str, float]) -> Payload:
    objs = []
    for o in payload.objects:
        upd: dict[str, Any] = {}
        if "friction_scale" in f:
            upd["friction"] = min(2.0, max(1e-3, o.friction * f["friction_scale"]))
        if "mass_scale" in f:
            upd["mass"] = min(5.0, max(1e-4, o.mass * f["mass_scale"]))
        if o.liquid and "fill_offset_m" in f:
            upd["fill_height"] = float(np.clip(o.fill_height + f["fill_offset_m"], 0.005,
                                               o.height_m - 0.002))
        if o.liquid and "damping_scale" in f:
            from sloshless.controller.slosh import SloshParams

            zeta = SloshParams.from_cup(o.as_cup()).damping_ratio
            upd["damping_ratio"] = float(np.clip(zeta * f["damping_scale"], 1e-4, 0.99))
        if o.on is None and ("offset_x_m" in f or "offset_y_m" in f):
            upd["position"] = (o.position[0] + f.get("offset_x_m", 0.0),
                               o.position[1] + f.get("offset_y_m", 0.0))
        objs.append(o.model_copy(update=upd) if upd else o)
    return Payload.model_validate([ob.model_dump() for ob in objs])


def scenario_for(spec: SweepSpec, base: Scenario, sample: int) -> Scenario:
    """``base`` with ``sample``'s factors: the real-robot effects in ``twin.realism`` (seeded
    per sample), the mismatch in the truth payload (the controllers keep planning with
    ``base``'s model payload), the drawn goal and the duration override.

    Raises:
        ScenarioError: the changed scenario does not validate (e.g. a moved object off the
            tray); the message names the sample.
    """
    f = draw_factors(spec, sample)
    realism = {k: max(0.0, v) for k, v in f.items() if k in REALISM_FACTORS}
    if "latency_s" in f:
        half = max(0.0, f["latency_s"]) / 2
        realism["state_latency_s"] = realism.get("state_latency_s", 0.0) + half
        realism["command_latency_s"] = realism.get("command_latency_s", 0.0) + half
    data = base.model_dump(exclude={"cup", "payload", "model"})
    model = base.model_payload()
    data["twin"]["realism"] = {**data["twin"].get("realism", {}), **realism,
                               "seed": run_seed(spec, sample)}
    mismatch = {k: v for k, v in f.items() if k in MISMATCH_FACTORS}
    if any(v != _NEUTRAL.get(k, 0.0) for k, v in mismatch.items()):
        try:
            truth = _truth_payload(base.payload, mismatch)  # the twin scales it by tray_friction
        except ValidationError as exc:
            raise ScenarioError(f"sample {sample} of scenario {base.name!r}: "
                                f"{format_validation_error(exc)}") from None
        data["payload"] = [o.model_dump() for o in truth.objects]
        data["model"] = {"payload": [o.model_dump() for o in model.objects]}
    else:
        data["payload"] = [o.model_dump() for o in base.payload.objects]
        if base.model.payload is not None:
            data["model"] = {"payload": [o.model_dump() for o in base.model.payload.objects]}
    if spec.random_goal is not None:
        g = spec.random_goal
        rng = _rng(spec.seed, sample, "random_goal")
        data["goals"] = [{"position": [float(rng.uniform(*g.x)), float(rng.uniform(*g.y)),
                                       float(rng.uniform(*g.z))],
                          "yaw": float(rng.uniform(*g.yaw)), "timeout": g.timeout}]
    if spec.duration is not None:
        data["duration"] = spec.duration
    data["name"] = base.name
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(f"sample {sample} of scenario {base.name!r}: "
                            f"{format_validation_error(exc)}") from None


def total_latency(factors: dict[str, float]) -> float:
    """The loop's round-trip latency of a run's factors, s."""
    return (factors.get("latency_s", 0.0) + factors.get("state_latency_s", 0.0)
            + factors.get("command_latency_s", 0.0))

