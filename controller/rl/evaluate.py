"""Evaluating a reaching policy on a fixed, seeded set of episodes.

Success follows the seed's Table 1: the tray comes within the threshold of the goal within the
episode's 20 s of simulated time (128 steps of 0.15625 s). Also reported: whether it is still
within the threshold at the end (``final_success``), the time of the first arrival, the final
distance and, for the cup task, whether water spilled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

#: Thresholds of the study's table, m.
THRESHOLDS: tuple[float, ...] = (0.05, 0.02)

PolicyFn = Callable[[dict[str, np.ndarray]], np.ndarray]


@dataclass(frozen=True)
class EvalEpisode:
    """One fixed evaluation episode: a tray goal and a start posture.

    Attributes:
        goal: tray goal in the arm base frame, m.
        q0: start posture, rad.
    """

    goal: tuple[float, float, float]
    q0: tuple[float, ...]


def fixed_episodes(env: Any, n: int, seed: int) -> list[EvalEpisode]:
    """``n`` episodes drawn by resetting ``env`` with seeds ``seed, seed + 1, ...``."""
    out = []
    for i in range(n):
        env.reset(seed=seed + i)
        base = env.unwrapped
        q, _ = base.joint_state
        out.append(EvalEpisode(tuple(base.goal.tolist()), tuple(q.tolist())))
    return out


@dataclass
class EpisodeResult:
    """Outcome of one episode.

    Attributes:
        first_hit_s: per threshold (m, as text), time of the first arrival within it, s
            (None: never within the episode).
        final_distance: tray-goal distance at the end, m.
        final_tilt: tilt at the end, rad.
        episode_return: sum of rewards.
        steps: steps run.
        spilled: water spilled at some point (cup task), else False.
        collisions: steps undone because of a collision.
        cup_slip_m: how far the cup had slid on the tray at the end, m (cup tasks; else 0).
        cup_fell: the cup fell (cup tasks; else False).
    """

    first_hit_s: dict[str, float | None]
    final_distance: float
    final_tilt: float
    episode_return: float
    steps: int
    spilled: bool = False
    collisions: int = 0
    cup_slip_m: float = 0.0
    cup_fell: bool = False


def run_episode(policy: PolicyFn, env: Any, episode: EvalEpisode | None = None,
                seed: int | None = None,
                thresholds: tuple[float, ...] = THRESHOLDS) -> EpisodeResult:
    """Run one episode of ``policy`` (observation dict -> action) in ``env``.

    Args:
        policy: observation dict -> action.
        env: a reach or cup environment.
        episode: a fixed goal and start (None: the env draws them, seeded by ``seed``).
        seed: reset seed.
        thresholds: distances whose first arrival times are recorded, m.
    """
    options = None if episode is None else {"goal": episode.goal, "q": episode.q0}
    obs, info = env.reset(seed=seed, options=options)
    dt = env.unwrapped.task.dt
    hits: dict[str, float | None] = {f"{t:g}": None for t in thresholds}
    total, steps, spilled, collisions = 0.0, 0, False, 0
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        total += float(reward)
        spilled = spilled or bool(info.get("spilled", False))
        collisions += int(info.get("collision", False))
        for t in thresholds:
            key = f"{t:g}"
            if hits[key] is None and info["distance"] <= t:
                hits[key] = steps * dt
        done = terminated or truncated
    return EpisodeResult(hits, float(info["distance"]), float(info["tilt"]), total, steps,
                         spilled, collisions, float(info.get("cup_slip_m", 0.0)),
                         bool(info.get("cup_fell", False)))


@dataclass
class EvalSummary:
    """Aggregate over episodes (rates in [0, 1]).

    Attributes:
        success: per threshold (m, as text), fraction reached within the episode.
        final_success: per threshold, fraction within it at the end.
        mean_time_s: per threshold, mean first-arrival time of the successful episodes, s.
        mean_final_distance_m: mean final distance, m.
        mean_return: mean episode return.
        spilled_rate: fraction of episodes that spilled (cup and water tasks; 0 otherwise).
        spills: number of episodes that spilled.
        clean_success: per threshold, fraction reached within the episode without a spill in
            it (the waiter task's success; equal to ``success`` where nothing spilled).
        collision_rate: fraction of episodes with a collision.
        episodes: number of episodes.
        per_episode: the episodes' results.
    """

    success: dict[str, float]
    final_success: dict[str, float]
    mean_time_s: dict[str, float | None]
    mean_final_distance_m: float
    mean_return: float
    spilled_rate: float
    collision_rate: float
    episodes: int
    spills: int = 0
    clean_success: dict[str, float] = field(default_factory=dict)
    per_episode: list[EpisodeResult] = field(default_factory=list, repr=False)

    def to_dict(self, per_episode: bool = False) -> dict[str, Any]:
        out = asdict(self)
        if not per_episode:
            out.pop("per_episode")
        return out


def summarise(results: list[EpisodeResult]) -> EvalSummary:
    """Aggregate episode results."""
    if not results:
        raise ValueError("episodes: need at least one")
    success, final, times, clean = {}, {}, {}, {}
    for key in results[0].first_hit_s:
        t = float(key)
        hit = [r.first_hit_s[key] for r in results if r.first_hit_s[key] is not None]
        success[key] = len(hit) / len(results)
        clean[key] = float(np.mean([r.first_hit_s[key] is not None and not r.spilled
                                    for r in results]))
        final[key] = float(np.mean([r.final_distance <= t for r in results]))
        times[key] = float(np.mean(hit)) if hit else None
    return EvalSummary(
        success=success,
        final_success=final,
        mean_time_s=times,
        mean_final_distance_m=float(np.mean([r.final_distance for r in results])),
        mean_return=float(np.mean([r.episode_return for r in results])),
        spilled_rate=float(np.mean([r.spilled for r in results])),
        collision_rate=float(np.mean([r.collisions > 0 for r in results])),
        episodes=len(results),
        spills=int(sum(r.spilled for r in results)),
        clean_success=clean,
        per_episode=results,
    )


def evaluate(policy: PolicyFn, env: Any, episodes: list[EvalEpisode]) -> EvalSummary:
    """Run ``policy`` on each fixed episode and aggregate."""
    return summarise([run_episode(policy, env, ep) for ep in episodes])
