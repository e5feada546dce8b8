"""``sloshless rl``: train, benchmark and evaluate the goal-conditioned arm policy.

- ``sloshless rl train``: one SAC run (``--method her`` for SAC + HER, ``sac`` for plain SAC) on
  ``KinovaReach-v0`` (``--env cup``: ``KinovaCupReach-v0``; ``--env water``: ``WaterCarry-v0``,
  the waiter task); saves an SB3 zip (no replay buffer) with its task settings inside.
- ``sloshless rl benchmark``: the study, both methods x several seeds at equal steps; writes the
  table, the learning-curve PNG and the JSON of all numbers (default into ``docs/rl/``).
- ``sloshless rl distill``: DAgger from the waiter teacher on ``WaterCarry-v0``; saves the water
  policy ``.npz`` (the ``rl-water`` controller's) with its settings inside.
- ``sloshless rl eval``: the shipped (or a given) policy on fresh seeded goals; ``--json``.
  ``--env water`` evaluates the water policy (rl-water) through the one loop, beside the NMPC.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from sloshless.app.commands._args import add_robot_option, robot_file, robot_model
from sloshless.controller.validation import error_path


def _fmt(exc: ValidationError) -> str:
    def one(e: Any) -> str:
        if not e["loc"] and e["type"] == "value_error":  # a model validator's: names its fields
            return str(e["msg"]).removeprefix("Value error, ")
        return f"{error_path(e['loc']) or 'config'}: {e['msg']}"

    return "; ".join(one(e) for e in exc.errors())


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rl", help="goal-conditioned RL for the arm: train, benchmark, eval")
    rl = p.add_subparsers(dest="rl_command", required=True, metavar="ACTION")

    def task_args(q: argparse.ArgumentParser) -> None:
        q.add_argument("--config", type=Path, help="YAML of TrainConfig fields (flags override)")
        q.add_argument("--env", choices=["reach", "cup", "water"],
                       help="reach: KinovaReach-v0 (default); cup: KinovaCupReach-v0; water: "
                       "WaterCarry-v0, the waiter task (its kinematic plant; evaluations count "
                       "spills)")
        q.add_argument("--max-steps", type=int,
                       help="steps per episode (reach 128 of 0.15625 s; water 1000 of 0.02 s)")
        q.add_argument("--steps", type=int, help="environment steps per run (default 40000)")
        q.add_argument("--action-mode", choices=["position", "velocity"])
        q.add_argument("--reward", choices=["sparse", "continuous"], dest="reward_type")
        q.add_argument("--threshold", type=float, dest="distance_threshold",
                       help="success radius, m (default 0.02)")
        q.add_argument("--tilt-weight", type=float, help="reward penalty per rad of tilt")
        q.add_argument("--tilt-source", choices=["tray", "water"],
                       help="tilt in the goals: tray (cup in the cup env) or water slosh angle")
        q.add_argument("--start", choices=["home", "random"], help="initial posture")
        q.add_argument("--eval-every", type=int, help="steps between evaluations (2500)")
        q.add_argument("--eval-episodes", type=int, help="fixed evaluation goals (50)")
        q.add_argument("--gradient-steps", type=int, help="gradient steps per update (1)")
        q.add_argument("--train-freq", type=int, help="env steps between updates (1)")
        q.add_argument("--batch-size", type=int, help="minibatch size (256)")
        add_robot_option(q)

    t = rl.add_parser("train", help="train one SAC run (with or without HER)")
    task_args(t)
    t.add_argument("--method", choices=["her", "sac"], help="her: SAC + HER (default); sac")
    t.add_argument("--seed", type=int, help="random seed (default 0)")
    t.add_argument("--out", type=Path, help="model zip (default out/rl/<method>_seed<k>.zip)")
    t.add_argument("--json", action="store_true", help="print the run's result as JSON")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=run_train)

    b = rl.add_parser("benchmark", help="the study: SAC+HER vs plain SAC, several seeds")
    task_args(b)
    b.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (0 1 2)")
    b.add_argument("--jobs", type=int, default=1, help="runs in parallel (processes)")
    b.add_argument("--out", type=Path, default=Path("docs/rl"), help="output folder (docs/rl)")
    b.add_argument("--models", type=Path, default=Path("out/rl/models"),
                   help="where each run's model zip goes (out/rl/models)")
    b.add_argument("--summarise-only", action="store_true",
                   help="only rebuild table, figure and JSON from the finished runs")
    b.add_argument("--json", action="store_true", help="print the study's summary (study.json "
                   "without its learning curves) as one JSON object instead of the table")
    b.set_defaults(func=run_benchmark)

    d = rl.add_parser("distill", help="DAgger: the water policy from the waiter teacher, or "
                      "the whole-body policy from the NMPC (--env wholebody)")
    d.add_argument("--env", choices=["water", "wholebody"], default="water",
                   help="water: the arm carries the cup (rl-water, default); wholebody: base "
                   "and arm from the NMPC on the twin (rl-wholebody)")
    d.add_argument("--rounds", type=int, help="DAgger rounds after the teacher's (water 8, "
                   "wholebody 6)")
    d.add_argument("--episodes", type=int, help="episodes per round (water 40, wholebody 30)")
    d.add_argument("--epochs", type=int, help="passes over the data per round (30, 20)")
    d.add_argument("--seed", type=int, help="random seed (0)")
    d.add_argument("--timeout", type=float, dest="timeout_s",
                   help="wholebody: time per training goal, s (8)")
    d.add_argument("--teacher-fill", type=float,
                   help="wholebody: the NMPC teacher plans each cup this much fuller, m (0.01: "
                   "room for the student's errors; 0: the plain NMPC)")
    d.add_argument("--out", type=Path, help="policy file (out/rl/water_carry_dagger.npz, "
                   "out/rl/wholebody_dagger.npz)")
    d.add_argument("--json", action="store_true", help="print the rounds as JSON")
    add_robot_option(d)
    d.set_defaults(func=run_distill)

    e = rl.add_parser("eval", help="evaluate a policy on fresh goals")
    e.add_argument("--episodes", type=int, default=50, help="episodes (50)")
    e.add_argument("--env", choices=["reach", "cup", "water", "wholebody"], default="reach",
                   help="reach: KinovaReach-v0 (default); cup: KinovaCupReach-v0; water: the "
                   "water policy on WaterCarry-v0 (twin) and through the loop, beside the NMPC; "
                   "wholebody: the whole-body policy on bench goals' random goals through the "
                   "loop, beside the NMPC (--seed 1 by default)")
    e.add_argument("--policy", type=Path,
                   help="SB3 zip, or the water policy .npz (default: the shipped one)")
    e.add_argument("--fill-height", type=float,
                   help="water env: the cup's water depth, m (default 0.07: 3 cm freeboard)")
    e.add_argument("--no-nmpc", action="store_true", help="water env: skip the NMPC's runs")
    e.add_argument("--seed", type=int, help="seed of the fresh goals (20000; wholebody 1)")
    e.add_argument("--threshold", type=float, help="success radius, m (default: the policy's)")
    e.add_argument("--json", action="store_true", help="print JSON")
    add_robot_option(e)
    e.set_defaults(func=run_eval)


# --------------------------------------------------------------------------- config
_TASK_FLAGS = ("action_mode", "reward_type", "distance_threshold", "tilt_weight", "tilt_source",
               "start", "max_steps")
_TRAIN_FLAGS = {"env": "env", "steps": "total_steps", "eval_every": "eval_every",
                "eval_episodes": "eval_episodes", "gradient_steps": "gradient_steps",
                "train_freq": "train_freq", "batch_size": "batch_size", "method": "method",
                "seed": "seed"}


def train_config(args: argparse.Namespace) -> Any:
    """The :class:`TrainConfig` of a YAML file plus the command-line flags."""
    from sloshless.controller.rl.train import TrainConfig

    data: dict[str, Any] = {}
    if getattr(args, "config", None) is not None:
        if not args.config.is_file():
            raise FileNotFoundError(f"--config: no such file {args.config}")
        loaded = yaml.safe_load(args.config.read_text()) or {}
        if not isinstance(loaded, dict):
            raise ValueError(f"--config: {args.config} must hold a mapping of TrainConfig fields")
        data.update(loaded)
    task = dict(data.get("task", {}))
    for flag in _TASK_FLAGS:
        if getattr(args, flag, None) is not None:
            task[flag] = getattr(args, flag)
    data["task"] = task
    for flag, field in _TRAIN_FLAGS.items():
        if getattr(args, flag, None) is not None:
            data[field] = getattr(args, flag)
    if getattr(args, "robot", None) is not None or "robot" not in data:
        from sloshless.controller.robot_description import DEFAULT_ROBOT_FILE

        path = robot_file(getattr(args, "robot", None))
        data["robot"] = None if path == DEFAULT_ROBOT_FILE else str(path.resolve())
    try:
        return TrainConfig.model_validate(data)
    except ValidationError as exc:
        raise ValueError(_fmt(exc)) from None


def _require_rl_extra() -> None:
    """Raises ValueError naming the missing package of the ``rl`` extra, if one is."""
    from sloshless.controller.rl.policy import missing_extra

    missing = missing_extra()
    if missing is not None:
        raise ValueError(f"the 'rl' extra is not installed ({missing} is missing): "
                         "pip install 'sloshless[rl]'")


def _command_line(args: argparse.Namespace) -> str:
    """The command line ``args`` were parsed from (:func:`sloshless.app.cli.main`), or, for a
    namespace made in Python, the command and its options as parsed."""
    given = getattr(args, "command_line", None)
    if given:
        return given
    options = {k: v for k, v in sorted(vars(args).items()) if k not in ("func", "command")}
    return f"{getattr(args, 'command', 'sloshless')} (from Python: {options})"


# --------------------------------------------------------------------------- train
def run_train(args: argparse.Namespace) -> int:
    from sloshless.controller.rl.policy import write_policy_meta
    from sloshless.controller.rl.train import train
    from sloshless.controller.rl.trained_robot import robot_record

    cfg = train_config(args)
    robot = robot_model(cfg.robot, "rl train")  # its file's warnings as the command's
    _require_rl_extra()
    out = args.out or Path("out/rl") / f"{cfg.method}_seed{cfg.seed}.zip"
    if out.suffix != ".zip":
        raise ValueError(f"--out: {out} must end in .zip")
    result = train(cfg, model_path=out, progress=not args.no_progress, robot=robot)
    write_policy_meta(out, {
        "task": cfg.task.model_dump(mode="json"),
        "train": cfg.model_dump(mode="json"),
        "robot": robot_record(robot),
        "command": _command_line(args),
        "final_eval": result.final,
        "wall_s": result.wall_s,
    })
    if args.json:
        print(result.to_json())
    else:
        s = result.final["success"]
        spills = ("" if cfg.env == "reach" else
                  f"; spilled {result.final['spills']} of {result.final['episodes']}")
        print(f"{cfg.method} seed {cfg.seed}: {cfg.total_steps} steps in {result.wall_s:.0f} s; "
              f"success within {cfg.task.episode_seconds:g} s: {s['0.05']:.2f} at 0.05 m, "
              f"{s['0.02']:.2f} at 0.02 m{spills}; model {out}")
    return 0


# --------------------------------------------------------------------------- benchmark
def run_benchmark(args: argparse.Namespace) -> int:
    from sloshless.controller.rl.benchmark import run_study, summarise_study

    cfg = train_config(args)
    if args.jobs < 1:
        raise ValueError("--jobs: must be at least 1")
    if len(set(args.seeds)) != len(args.seeds) or any(s < 0 for s in args.seeds):
        raise ValueError("--seeds: distinct non-negative integers")
    if args.summarise_only:
        from sloshless.controller.rl.benchmark import run_path

        paths = [run_path(args.out, m, s) for s in args.seeds for m in ("her", "sac")]
        lacking = [str(p) for p in paths if not p.exists()]
        if lacking:
            raise FileNotFoundError(f"--summarise-only: runs not finished: {', '.join(lacking)}")
    else:
        _require_rl_extra()
        paths = run_study(cfg, args.seeds, args.out, jobs=args.jobs, model_dir=args.models,
                          command=_command_line(args))
    # the training command (a --summarise-only run keeps the one study.json records)
    summary = summarise_study(paths, args.out,
                              command=None if args.summarise_only else _command_line(args))
    if args.json:
        for method in summary["methods"].values():
            method.pop("curves", None)  # in study.json and the figure
        print(json.dumps(summary, indent=1))
        return 0
    print((args.out / "table.md").read_text())
    print(f"wrote {args.out / 'study.json'}, {args.out / 'table.md'}, "
          f"{args.out / 'learning_curve.png'}")
    return 0


# --------------------------------------------------------------------------- eval
ENV_NAMES = {"reach": "sloshless/KinovaReach-v0", "cup": "sloshless/KinovaCupReach-v0"}


def run_distill(args: argparse.Namespace) -> int:
    from sloshless.controller.rl.distill import DistillConfig, distill

    wholebody = getattr(args, "env", "water") == "wholebody"
    _require_rl_extra()
    out = args.out or Path("out/rl") / ("wholebody_dagger.npz" if wholebody
                                        else "water_carry_dagger.npz")
    if out.suffix != ".npz":
        raise ValueError(f"--out: {out} must end in .npz")
    names = ("rounds", "episodes", "epochs", "seed") + (("timeout_s",) if wholebody else ())
    for dest, flag in (("timeout_s", "--timeout"), ("teacher_fill", "--teacher-fill")):
        if not wholebody and getattr(args, dest, None) is not None:
            raise ValueError(f"{flag}: only with --env wholebody")
    fields = {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}
    if wholebody and getattr(args, "teacher_fill", None) is not None:
        fields["teacher"] = {"robust": {"fill_m": args.teacher_fill}}
    robot = robot_model(args.robot, "rl distill")
    if wholebody:
        from sloshless.sims.wholebody_distill import WholeBodyDistillConfig, distill_wholebody

        config_class, run = WholeBodyDistillConfig, distill_wholebody
    else:
        config_class, run = DistillConfig, distill
    try:
        cfg = config_class.model_validate(fields)
    except ValidationError as exc:
        raise ValueError(_fmt(exc)) from None
    log = (lambda _: None) if args.json else (lambda m: print(m, file=sys.stderr))
    out.parent.mkdir(parents=True, exist_ok=True)
    # Each round's student is saved as it comes (a stopped run keeps its last round).
    policy, history = run(cfg, log=log, meta={"command": _command_line(args)},
                          checkpoint=lambda p: p.save(out), robot=robot)
    policy.save(out)
    if args.json:
        print(json.dumps({"out": str(out), "rounds": history}, indent=1))
    else:
        print(f"{'whole-body' if wholebody else 'water'} policy {out}: "
              f"{history[-1]['samples']} samples, {history[-1]['wall_s']} s")
    return 0


def run_wholebody_eval_command(args: argparse.Namespace) -> int:
    from tqdm.auto import tqdm

    from sloshless.controller.rl.wholebody_controller import (
        shipped_wholebody_policy_path,
        unavailable_reason,
    )
    from sloshless.sims.wholebody_distill import evaluate_wholebody

    if args.fill_height is not None or args.threshold is not None:
        raise ValueError("--fill-height and --threshold: not with --env wholebody (the default "
                         "cup, the loop's own criterion)")
    if args.policy is None and unavailable_reason() is not None:
        raise ValueError(f"--policy: {unavailable_reason()}")
    path = args.policy or shipped_wholebody_policy_path()
    if Path(path).suffix != ".npz":
        raise ValueError(f"--policy: {path} is not a whole-body policy (.npz)")
    seed = 1 if args.seed is None else args.seed
    bar = tqdm(total=args.episodes, desc="eval wholebody", disable=args.json, leave=False)
    try:
        out = evaluate_wholebody(str(path), args.episodes, seed,
                                 robot=robot_model(getattr(args, "robot", None), "rl eval"),
                                 nmpc=not args.no_nmpc, progress=lambda i, r: bar.update())
    finally:
        bar.close()
    out = {"env": "wholebody (bench goals' random goals)", "policy": str(path), **out}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k, v in out.items():
            if k != "per_goal":
                print(f"{k}: {v}")
    return 0


def run_water_eval_command(args: argparse.Namespace) -> int:
    from tqdm.auto import tqdm

    from sloshless.controller.cup import CupConfig
    from sloshless.controller.rl.water_policy import shipped_water_policy_path
    from sloshless.sims.water_eval import run_water_eval

    path = args.policy or shipped_water_policy_path()
    if Path(path).suffix != ".npz":
        raise ValueError(f"--policy: {path} is not a water policy (.npz); --env water "
                         "evaluates the rl-water controller's policy")
    cup = CupConfig() if args.fill_height is None else CupConfig(fill_height=args.fill_height)
    bar = tqdm(total=args.episodes, desc="eval water", disable=args.json, leave=False)
    try:
        out = run_water_eval(str(path), args.episodes, args.seed, cup, nmpc=not args.no_nmpc,
                             robot=robot_model(getattr(args, "robot", None), "rl eval"),
                             progress=lambda i, ep: bar.update())
    finally:
        bar.close()
    out = {"env": "sloshless/WaterCarry-v0", "policy": str(path), "seed": args.seed,
           "fill_height_m": cup.fill_height, "freeboard_m": cup.height - cup.fill_height, **out}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k, v in out.items():
            if k not in ("per_episode", "failures"):
                print(f"{k}: {v}")
        print(f"failures: {len(out['failures'])}")
    return 0


def run_eval(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm.auto import tqdm

    from sloshless.controller.rl.evaluate import THRESHOLDS, run_episode, summarise
    from sloshless.controller.rl.policy import load_policy, shipped_policy_path
    from sloshless.controller.rl.train import make_env, policy_fn
    from sloshless.controller.rl.trained_robot import check_trained_robot

    if args.episodes < 1:
        raise ValueError("--episodes: must be at least 1")
    if args.env == "wholebody":
        return run_wholebody_eval_command(args)
    if args.seed is None:
        args.seed = 20_000
    if args.env == "water":
        return run_water_eval_command(args)
    if args.fill_height is not None or args.no_nmpc:
        raise ValueError("--fill-height and --no-nmpc: only with --env water")
    if args.threshold is not None and args.threshold <= 0:
        raise ValueError("--threshold: must be positive (m)")
    path = args.policy or shipped_policy_path()
    robot = robot_model(getattr(args, "robot", None), "rl eval")
    model, task, trained_on = load_policy(path)
    check_trained_robot(trained_on, robot, int(np.prod(model.action_space.shape)),
                        f"policy {path}", "sloshless rl train --robot FILE")
    if args.threshold is not None:
        task = task.model_copy(update={"distance_threshold": args.threshold})
    thr = task.distance_threshold
    key = f"{thr:g}"
    thresholds = tuple(sorted(set(THRESHOLDS) | {thr}, reverse=True))
    env = make_env(args.env, task, robot)
    try:
        pol = policy_fn(model)
        results = [run_episode(pol, env, seed=args.seed + i, thresholds=thresholds)
                   for i in tqdm(range(args.episodes), desc=f"eval {args.env}",
                                 disable=args.json, leave=False)]
    finally:
        env.close()
    summ = summarise(results)
    out: dict[str, Any] = {
        "env": ENV_NAMES[args.env],
        "policy": str(path),
        "episodes": args.episodes,
        "seed": args.seed,
        "threshold_m": thr,
        "success_rate": summ.success[key],
        "final_success_rate": summ.final_success[key],
        "mean_final_distance_m": summ.mean_final_distance_m,
        "mean_time_s": summ.mean_time_s[key],
        "success_rate_by_threshold": summ.success,
        "mean_return": summ.mean_return,
        "collision_rate": summ.collision_rate,
    }
    if args.env == "cup":
        out["spilled_rate"] = summ.spilled_rate
        out["mean_final_tilt_deg"] = float(np.degrees(np.mean([r.final_tilt for r in results])))
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0
