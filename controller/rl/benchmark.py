"""The study: SAC + HER (GC-RL) against plain SAC at equal environment steps, several seeds.

Each run is :func:`controller.rl.train.train` with the same settings except the method; runs go
sequentially or in parallel worker processes (one torch thread each) and each run's result is
written to ``<out>/runs/<method>_seed<k>.json`` as soon as it finishes, so an interrupted study
resumes where it stopped. :func:`summarise_study` then writes the table (Markdown, the seed's
Table 1 form), the learning-curve figure (PNG) and ``study.json`` with every number.
"""

from __future__ import annotations

import json
import multiprocessing as mp
from pathlib import Path
from typing import Any

import numpy as np

from sloshless.controller.rl.evaluate import THRESHOLDS
from sloshless.controller.rl.train import TrainConfig, TrainResult, train

METHOD_LABELS = {"her": "GC-RL (SAC + HER)", "sac": "General RL (plain SAC)"}
#: Success rates whose first evaluation reaching them the table gives (steps to 0.98, to 0.9).
STEP_TARGETS: tuple[float, ...] = (0.98, 0.9)
ENV_NAMES = {"reach": "KinovaReach-v0", "cup": "KinovaCupReach-v0", "water": "WaterCarry-v0"}


def run_path(out: Path, method: str, seed: int) -> Path:
    """Where one run's JSON goes."""
    return out / "runs" / f"{method}_seed{seed}.json"


def _run_one(args: tuple[dict[str, Any], str, str | None, int, str]) -> str:
    cfg_dict, out, model_dir, position, command = args
    cfg = TrainConfig.model_validate(cfg_dict)
    model_path = None
    if model_dir is not None:
        model_path = Path(model_dir) / f"{cfg.method}_seed{cfg.seed}.zip"
    result = train(cfg, model_path=model_path, progress=True, position=position)
    if model_path is not None:
        from sloshless.controller.rl.policy import write_policy_meta

        write_policy_meta(model_path, {
            "task": cfg.task.model_dump(mode="json"), "train": cfg.model_dump(mode="json"),
            "command": command, "final_eval": result.final, "wall_s": result.wall_s,
        })
    path = run_path(Path(out), cfg.method, cfg.seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(result.to_json())
    return str(path)


def run_study(
    base: TrainConfig,
    seeds: list[int],
    out: Path,
    methods: tuple[str, ...] = ("her", "sac"),
    jobs: int = 1,
    model_dir: Path | None = None,
    command: str = "",
) -> list[Path]:
    """Train every (method, seed) not already in ``out/runs`` and return all run files.

    Args:
        base: settings shared by all runs (method and seed are replaced).
        seeds: the seeds.
        out: output folder (``out/runs/*.json``).
        methods: ``her`` and/or ``sac``.
        jobs: worker processes (1: in this process).
        model_dir: where each run's SB3 zip goes (None: not saved).
        command: the command line, recorded in each model zip.
    """
    todo = []
    for seed in seeds:
        for method in methods:
            if not run_path(out, method, seed).exists():
                cfg = base.model_copy(update={"method": method, "seed": seed})
                todo.append(cfg.model_dump(mode="json"))
    args = [(cfg, str(out), None if model_dir is None else str(model_dir), i % max(jobs, 1),
             command) for i, cfg in enumerate(todo)]
    if jobs <= 1 or len(args) <= 1:
        for a in args:
            _run_one(a)
    else:
        with mp.get_context("spawn").Pool(jobs, maxtasksperchild=1) as pool:
            for _ in pool.imap_unordered(_run_one, args):
                pass
    return [run_path(out, m, s) for s in seeds for m in methods]


def load_runs(paths: list[Path]) -> list[TrainResult]:
    """Read run JSON files."""
    out = []
    for p in paths:
        d = json.loads(Path(p).read_text())
        out.append(TrainResult(**d))
    return out


def _curves(runs: list[TrainResult], key: str) -> tuple[np.ndarray, np.ndarray]:
    steps = np.array([h["steps"] for h in runs[0].history])
    vals = np.array([[h[key] for h in r.history][: len(steps)] for r in runs])
    return steps, vals


def summarise_study(paths: list[Path], out: Path, command: str | None = None) -> dict[str, Any]:
    """Write ``study.json``, ``table.md`` and ``learning_curve.png`` into ``out``; return the
    summary.

    Args:
        paths: the run files.
        out: the folder.
        command: the command line that trained the runs, recorded in ``study.json`` and under
            the table; None: the one ``out/study.json`` already records, if any.
    """
    if command is None and (out / "study.json").is_file():
        command = json.loads((out / "study.json").read_text()).get("command")
    runs = load_runs(paths)
    by_method: dict[str, list[TrainResult]] = {}
    for r in runs:
        by_method.setdefault(r.config["method"], []).append(r)
    base = runs[0].config
    task = base["task"]
    env = base.get("env", "reach")
    spills = env != "reach" and "spills" in runs[0].history[0]
    summary: dict[str, Any] = {
        "env": env,
        "budget_steps": base["total_steps"],
        "episode_steps": task["max_steps"],
        "step_s": task["dt"],
        "episode_s": task["max_steps"] * task["dt"],
        "eval_episodes": base["eval_episodes"],
        "eval_seed": base["eval_seed"],
        "task": task,
        "methods": {},
    }
    if command:
        summary["command"] = command
    for method, rs in by_method.items():
        m: dict[str, Any] = {"seeds": [r.config["seed"] for r in rs],
                             "wall_s": [r.wall_s for r in rs],
                             "steps_per_s": [r.steps_per_s for r in rs],
                             "env_steps": int(sum(r.config["total_steps"] for r in rs))}
        kinds = ("success", "final_success") + (("clean_success",) if spills else ())
        for t in THRESHOLDS:
            key = f"{t:g}"
            for kind in kinds:
                vals = [r.final[kind][key] for r in rs]
                m[f"{kind}_{key}"] = {"mean": float(np.mean(vals)), "std": float(np.std(vals)),
                                      "per_seed": vals}
            # first evaluation at which the success rate reached the target (steps), per seed
            steps, curve = _curves(rs, f"success_{key}")
            for target in STEP_TARGETS:
                m[f"steps_to_{target:g}_{key}"] = [
                    int(steps[np.argmax(c >= target)]) if np.any(c >= target) else None
                    for c in curve]
        dist = [r.final["mean_final_distance_m"] for r in rs]
        m["mean_final_distance_m"] = {"mean": float(np.mean(dist)), "std": float(np.std(dist)),
                                      "per_seed": dist}
        curve_keys = ["success_0.05", "success_0.02", "final_success_0.02", "mean_return"]
        if spills:
            rate = [r.final["spilled_rate"] for r in rs]
            m["spilled_rate"] = {"mean": float(np.mean(rate)), "std": float(np.std(rate)),
                                 "per_seed": rate}
            m["spills"] = [int(r.final["spills"]) for r in rs]
            curve_keys += ["clean_success_0.02", "spilled_rate", "mean_final_distance_m"]
        m["curves"] = {
            key: {"steps": _curves(rs, key)[0].tolist(),
                  "per_seed": _curves(rs, key)[1].tolist()}
            for key in curve_keys
        }
        summary["methods"][method] = m
    summary["total_env_steps"] = int(sum(m["env_steps"] for m in summary["methods"].values()))
    out.mkdir(parents=True, exist_ok=True)
    (out / "study.json").write_text(json.dumps(summary, indent=1))
    (out / "table.md").write_text(markdown_table(summary))
    plot_learning_curves(summary, out / "learning_curve.png")
    return summary


def markdown_table(summary: dict[str, Any]) -> str:
    """The seed's Table 1, extended: success within the episode's 20 s at 0.05 m and 0.02 m, the
    final distance and the steps until 0.98 and 0.9; with spills (the cup and water envs) also
    the spills and the success without a spill."""
    methods = [m for m in ("her", "sac") if m in summary["methods"]]
    head = "| | " + " | ".join(METHOD_LABELS[m] for m in methods) + " |"
    sep = "|---|" + "---|" * len(methods)
    rows = [head, sep]

    def cell(m: str, key: str) -> str:
        v = summary["methods"][m][key]
        return f"{v['mean']:.2f} ± {v['std']:.2f}"

    secs = summary["episode_s"]
    for t in THRESHOLDS:
        key = f"{t:g}"
        rows.append(f"| Success rate within {secs:g} s, {key} m | "
                    + " | ".join(cell(m, f"success_{key}") for m in methods) + " |")
    rows.append(f"| Still within 0.02 m at {secs:g} s | "
                + " | ".join(cell(m, "final_success_0.02") for m in methods) + " |")
    spills = "spilled_rate" in summary["methods"][methods[0]]
    if spills:
        for t in THRESHOLDS:
            key = f"{t:g}"
            rows.append(f"| Reached {key} m within {secs:g} s without a spill | "
                        + " | ".join(cell(m, f"clean_success_{key}") for m in methods) + " |")
        rows.append("| Episodes that spilled (fraction) | "
                    + " | ".join(cell(m, "spilled_rate") for m in methods) + " |")
        rows.append("| Spills (per seed, of "
                    f"{summary['eval_episodes']} episodes) | " + " | ".join(
                        ", ".join(str(k) for k in summary["methods"][m]["spills"])
                        for m in methods) + " |")
        rows.append("| Mean final distance, m | " + " | ".join(
            f"{summary['methods'][m]['mean_final_distance_m']['mean']:.3f} ± "
            f"{summary['methods'][m]['mean_final_distance_m']['std']:.3f}" for m in methods)
            + " |")
    else:
        rows.append("| Mean final distance, m | " + " | ".join(
            f"{summary['methods'][m]['mean_final_distance_m']['mean']:.3f}" for m in methods)
            + " |")

    def firsts(m: str, target: str, key: str) -> str:
        return ", ".join("—" if s is None else f"{s:,}"
                         for s in summary["methods"][m][f"steps_to_{target}_{key}"])

    targets = [f"{x:g}" for x in STEP_TARGETS
               if f"steps_to_{x:g}_0.02" in summary["methods"][methods[0]]]
    for target in targets:
        for t in THRESHOLDS:
            key = f"{t:g}"
            rows.append(f"| Steps until {target} at {key} m (per seed; —: not within the "
                        "budget) | " + " | ".join(firsts(m, target, key) for m in methods) + " |")
    n_seeds = len(summary["methods"][methods[0]]["seeds"])
    episodes = (f"{summary['budget_steps'] / summary['episode_steps']:.0f} episodes of "
                f"{summary['episode_steps']} steps of {summary['step_s']:g} s")
    if spills:  # a spill ends an episode: more, shorter ones
        episodes = (f"episodes of at most {summary['episode_steps']} steps of "
                    f"{summary['step_s']:g} s, a spill ending one: at least "
                    f"{summary['budget_steps'] / summary['episode_steps']:.0f}")
    note = (f"\nReward: {summary['task']['reward_type']}. "
            f"After {summary['budget_steps']:,} environment steps per run "
            f"({episodes}), mean ± std over "
            f"{n_seeds} seeds, each evaluated deterministically on the same "
            f"{summary['eval_episodes']} fixed goals and start postures (seed "
            f"{summary['eval_seed']}).\n")
    if "total_env_steps" in summary:
        note += (f"\nTotal environment steps, all {len(methods) * n_seeds} runs: "
                 f"{summary['total_env_steps']:,} (evaluations not counted).\n")
    if summary.get("command"):
        note += f"\nMade by `{summary['command']}`.\n"
    return "\n".join(rows) + "\n" + note


def plot_learning_curves(summary: dict[str, Any], path: Path) -> None:
    """Success rate (0.05 m, 0.02 m) and evaluation return against steps, mean ± std."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"her": "tab:blue", "sac": "tab:orange"}
    panels = [("success_0.05", "success rate (0.05 m)"), ("success_0.02", "success rate (0.02 m)"),
              ("mean_return", "evaluation return")]
    first = next(iter(summary["methods"].values()))
    if "spilled_rate" in first["curves"]:
        panels = [("success_0.05", "success rate (0.05 m)"),
                  ("clean_success_0.02", "reached 0.02 m without a spill"),
                  ("spilled_rate", "fraction of episodes that spilled"),
                  ("mean_final_distance_m", "mean final distance, m"),
                  ("mean_return", "evaluation return")]
    fig, axes = plt.subplots(1, len(panels), figsize=(14 if len(panels) == 3 else 22, 4.2))
    for ax, (key, label) in zip(axes, panels, strict=True):
        for method, m in summary["methods"].items():
            c = m["curves"][key]
            steps = np.array(c["steps"])
            vals = np.array(c["per_seed"], dtype=float)
            mean, std = vals.mean(axis=0), vals.std(axis=0)
            ax.plot(steps, mean, color=colours.get(method), label=METHOD_LABELS[method])
            ax.fill_between(steps, mean - std, mean + std, color=colours.get(method), alpha=0.2)
        ax.set_xlabel("environment steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if "success" in key or key == "spilled_rate":
            ax.set_ylim(-0.02, 1.02)
    axes[0].legend(loc="lower right")
    n = len(next(iter(summary["methods"].values()))["seeds"])
    env = ENV_NAMES[summary.get("env", "reach")]
    fig.suptitle(f"{env}, {summary['task']['reward_type']} reward: SAC with and without "
                 f"HER, mean ± std over {n} seeds (success within {summary['episode_s']:g} s, "
                 f"{summary['eval_episodes']} fixed evaluation goals)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
