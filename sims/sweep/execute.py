"""Running a sweep: one closed-loop run per (sample, scenario, controller) on Ray, one Parquet
row per run, resumable.

Every run is :func:`sims.runner.run_scenario` (the one loop) on the scenario that
:func:`sims.sweep.spec.scenario_for` makes of the sample. The runs are Ray tasks: by default on
a local Ray started for the sweep (``address="local"``: a new one on this machine, never an
existing cluster; its node address is 127.0.0.1), or on the cluster at ``address``
(``ray://head:10001`` or ``auto``), whose nodes need sloshless installed with its ``scale``
extra. Rows go to ``OUT/rows/part-NNNNNN.parquet`` as they come back (a batch at most every
:data:`FLUSH_EVERY` rows or :data:`FLUSH_S` seconds, written to a temporary name and renamed);
a sweep started again on the same ``OUT`` skips the runs whose rows are there. ``OUT/spec.json``
records the spec: a folder written by another spec is refused.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sloshless.sims.sweep.spec import FACTORS, SweepSpec, draw_factors, resolve_scenario, run_seed

FLUSH_EVERY = 16
FLUSH_S = 20.0

#: Columns of a row besides the factors (which are float columns named as the factor).
RESULT_COLUMNS: dict[str, str] = {
    "key": "string", "sample": "int64", "scenario": "string", "controller": "string",
    "seed": "int64", "spilled": "bool", "fell": "bool", "reached": "bool",
    "reach_time_s": "float64", "min_spill_margin": "float64", "max_slosh_deg": "float64",
    "max_cup_slip_m": "float64", "max_tray_acc_mps2": "float64", "stop_reason": "string",
    "solve_ms_p50": "float64", "solve_ms_p99": "float64", "fallbacks": "int64",
    "sim_time_s": "float64", "wall_time_s": "float64", "error": "string",
}


class SweepError(ValueError):
    """A sweep that cannot start or go on; one line."""


@dataclass(frozen=True)
class Job:
    """One run: sample ``sample`` of scenario number ``scenario`` with controller number
    ``controller`` of the spec."""

    sample: int
    scenario: int
    controller: int

    def key(self, spec: SweepSpec, scenario_names: list[str]) -> str:
        """The row's key: ``scenario/controller/sample``."""
        return f"{scenario_names[self.scenario]}/{spec.controllers[self.controller].tag}/" \
               f"{self.sample}"


def run_job(spec: SweepSpec, job: Job, base_dir: str | None = None) -> dict[str, Any]:
    """The row of one run (the run's failure is a row with ``error`` set, never an exception
    here)."""
    from sloshless.controller.kinematics import default_model
    from sloshless.sims.loop import MPC_CONTROLLERS, Scene, build_controller
    from sloshless.sims.runner import run_scenario
    from sloshless.sims.sweep.spec import scenario_for

    entry = spec.controllers[job.controller]
    factors = draw_factors(spec, job.sample)
    row: dict[str, Any] = {
        "sample": job.sample, "controller": entry.tag, "seed": run_seed(spec, job.sample),
        **{f: float(factors.get(f, math.nan)) for f in columns_of(spec)},
        "spilled": False, "fell": False, "reached": False, "reach_time_s": math.nan,
        "min_spill_margin": math.nan, "max_slosh_deg": math.nan, "max_cup_slip_m": math.nan,
        "max_tray_acc_mps2": math.nan, "stop_reason": "", "solve_ms_p50": math.nan,
        "solve_ms_p99": math.nan, "fallbacks": 0, "sim_time_s": math.nan,
        "wall_time_s": math.nan, "error": "",
    }
    ref = spec.scenarios[job.scenario]
    row["scenario"] = Path(ref).stem if ref.endswith((".yaml", ".yml")) else ref
    row["key"] = f"{row['scenario']}/{entry.tag}/{job.sample}"
    try:
        base = resolve_scenario(ref, Path(base_dir) if base_dir else None)
        scenario = scenario_for(spec, base, job.sample)
        robot = default_model()
        scene = Scene.from_scenario(scenario)
        ctrl = None
        config = entry.config if entry.config is not None else scene.config_for(entry.name)
        if entry.name in MPC_CONTROLLERS:
            config = _without_time_budget(config)
        if config is not None:
            ctrl = build_controller(entry.name, robot, scene, config)
        res = run_scenario(scenario, entry.name, robot=robot, controller=ctrl,
                           criteria=spec.criteria)
    except Exception as exc:  # a failed run is a row: the sweep goes on
        row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0][:500]
        if not isinstance(exc, ValueError):
            row["error"] += " | " + traceback.format_exc(limit=3).splitlines()[-1][:200]
        return row
    times = [g.time_s for g in res.goals if g.reached and g.time_s is not None]
    row.update(
        spilled=bool(res.spilled), fell=bool(res.cup_fell), reached=bool(res.all_reached),
        reach_time_s=float(sum(times)) if res.all_reached else math.nan,
        min_spill_margin=float(res.min_spill_margin), max_slosh_deg=float(res.max_slosh_deg),
        max_cup_slip_m=float(res.max_cup_slip_m), max_tray_acc_mps2=float(res.max_tray_acc_mps2),
        stop_reason=res.stop_reason, solve_ms_p50=float(res.solve_ms_p50),
        solve_ms_p99=float(res.solve_ms_p99), fallbacks=int(res.controller_fallbacks),
        sim_time_s=float(res.sim_time_s), wall_time_s=float(res.wall_time_s),
    )
    return row


def _without_time_budget(config: dict[str, Any] | None) -> dict[str, Any]:
    """``config`` with the solver's wall-clock time budget off unless it sets one: a run's row
    must not depend on how loaded the machine is (a late solve would fall back); solve times
    are the benches' business (``sloshless bench mpc``)."""
    config = dict(config or {})
    solver = dict(config.get("solver") or {})
    solver.setdefault("time_budget_ms", None)
    config["solver"] = solver
    return config


def columns_of(spec: SweepSpec) -> list[str]:
    """The factor columns of the spec's rows (drawn and fixed), in :data:`FACTORS` order."""
    have = set(spec.factors) | set(spec.fixed)
    return [f for f in FACTORS if f in have]


def _schema(spec: SweepSpec):
    import pyarrow as pa

    types = {"string": pa.string(), "int64": pa.int64(), "bool": pa.bool_(),
             "float64": pa.float64()}
    fields = [pa.field(k, types[t]) for k, t in RESULT_COLUMNS.items()]
    fields[5:5] = [pa.field(f, pa.float64()) for f in columns_of(spec)]
    return pa.schema(fields)


class RowStore:
    """The Parquet rows of a sweep in ``out/rows/`` (module docstring).

    Raises:
        SweepError: ``out`` holds the rows of another spec, or cannot be written.
    """

    def __init__(self, out: Path, spec: SweepSpec) -> None:
        self.out, self.spec = Path(out), spec
        self.rows_dir = self.out / "rows"
        self.schema = _schema(spec)
        try:
            self.rows_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SweepError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
        stamp = self.out / "spec.json"
        mine = {"digest": spec.digest(), "controllers": spec.controller_digests(),
                "spec": json.loads(spec.model_dump_json())}
        if stamp.exists():
            try:
                theirs = json.loads(stamp.read_text())
            except (OSError, ValueError):
                theirs = {}
            if theirs.get("digest") != mine["digest"]:
                raise SweepError(f"--out {out}: holds the rows of another spec (only samples "
                                 f"and controllers may be added); give another --out")
            for tag, digest in theirs.get("controllers", {}).items():
                if mine["controllers"].get(tag, digest) != digest:
                    raise SweepError(f"--out {out}: controller {tag!r} has changed since its "
                                     f"rows were written; give it another label or --out")
            mine["controllers"] = {**theirs.get("controllers", {}), **mine["controllers"]}
        stamp.write_text(json.dumps(mine, indent=1))
        self._n_parts = len(list(self.rows_dir.glob("part-*.parquet")))

    def table(self):
        """Every row written so far (a ``pyarrow.Table``, possibly empty)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        parts = sorted(self.rows_dir.glob("part-*.parquet"))
        if not parts:
            return self.schema.empty_table()
        return pa.concat_tables([pq.read_table(p, schema=self.schema) for p in parts])

    def done_keys(self) -> set[str]:
        """Keys of the runs already written."""
        return set(self.table().column("key").to_pylist())

    def write(self, rows: list[dict[str, Any]]) -> None:
        """Append ``rows`` as one new part (atomically)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not rows:
            return
        table = pa.Table.from_pylist(rows, schema=self.schema)
        self._n_parts += 1
        final = self.rows_dir / f"part-{self._n_parts:06d}.parquet"
        while final.exists():
            self._n_parts += 1
            final = self.rows_dir / f"part-{self._n_parts:06d}.parquet"
        tmp = final.with_suffix(".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, final)


def jobs_of(spec: SweepSpec) -> Iterator[Job]:
    """Every run of the spec, sample by sample."""
    for s in range(spec.samples):
        for i in range(len(spec.scenarios)):
            for c in range(len(spec.controllers)):
                yield Job(s, i, c)


def _remote_job(spec_json: str, job: Job, base_dir: str | None) -> dict[str, Any]:
    import os as _os

    _os.environ.setdefault("OMP_NUM_THREADS", "1")
    return run_job(SweepSpec.model_validate_json(spec_json), job, base_dir)


def start_ray(address: str | None, num_cpus: int | None) -> None:
    """Connect to the cluster at ``address``, or start a local Ray on this machine (``None``).

    Raises:
        SweepError: Ray is not installed, or the cluster cannot be reached.
    """
    try:
        import ray
    except ImportError:
        raise SweepError("Ray is not installed: pip install 'sloshless[scale]'") from None
    if ray.is_initialized():
        return
    kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False,
                                  configure_logging=False)
    try:
        if address is None:
            ray.init(address="local", num_cpus=num_cpus or os.cpu_count(),
                     _node_ip_address="127.0.0.1", **kwargs)
        else:
            ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = address or "a local Ray"
        raise SweepError(f"cannot start Ray ({where}): {str(exc).splitlines()[0]}") from None


def run_sweep(spec: SweepSpec, out: str | Path, *, address: str | None = None,
              num_cpus: int | None = None, progress: bool = True,
              base_dir: str | Path | None = None,
              on_row: Callable[[dict[str, Any]], None] | None = None) -> RowStore:
    """Run every job of ``spec`` not yet in ``out`` on Ray; returns the store of all rows.

    Args:
        spec: the study.
        out: the results folder (rows, spec stamp).
        address: a Ray cluster; ``None`` starts a local Ray with ``num_cpus`` CPUs (default:
            this machine's cores).
        progress: a tqdm bar on stderr.
        base_dir: where scenario paths in the spec are relative to (the spec's folder).
        on_row: called with each row as it arrives.

    Raises:
        SweepError: bad ``out``, Ray missing or unreachable, or a scenario that cannot load.
    """
    import ray
    from tqdm import tqdm

    from sloshless.sims.scenario import ScenarioError

    for ref in spec.scenarios:  # fail before any run: one clear line
        try:
            resolve_scenario(ref, Path(base_dir) if base_dir else None)
        except ScenarioError as exc:
            raise SweepError(str(exc)) from None
    store = RowStore(Path(out), spec)
    done = store.done_keys()
    names = [Path(r).stem if r.endswith((".yaml", ".yml")) else r for r in spec.scenarios]
    todo = [j for j in jobs_of(spec) if j.key(spec, names) not in done]
    total = spec.samples * len(spec.scenarios) * len(spec.controllers)
    bar = tqdm(total=total, initial=total - len(todo), unit="run", file=sys.stderr,
               disable=not progress, dynamic_ncols=True, mininterval=0.5)
    if not todo:
        bar.close()
        return store
    start_ray(address, num_cpus)
    remote = ray.remote(num_cpus=1, max_retries=1)(_remote_job)
    spec_json = spec.model_dump_json()
    bdir = str(base_dir) if base_dir is not None else None
    slots = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    pending: list[Any] = []
    buffer: list[dict[str, Any]] = []
    last_flush = time.monotonic()
    it = iter(todo)
    stop = _Interrupt()
    try:
        while not stop.requested:
            while len(pending) < slots:
                job = next(it, None)
                if job is None:
                    break
                pending.append(remote.remote(spec_json, job, bdir))
            if not pending:
                break
            ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
            for ref in ready:
                row = ray.get(ref)
                buffer.append(row)
                bar.set_postfix_str(row["key"], refresh=False)
                bar.update(1)
                if on_row is not None:
                    on_row(row)
            if len(buffer) >= FLUSH_EVERY or time.monotonic() - last_flush >= FLUSH_S:
                store.write(buffer)
                buffer, last_flush = [], time.monotonic()
    finally:
        stop.restore()
        store.write(buffer)  # an interrupted sweep keeps what came back
        bar.close()
        for ref in pending:
            ray.cancel(ref, force=True)
    if stop.requested:
        raise KeyboardInterrupt
    return store


class _Interrupt:
    """Ctrl-C (SIGINT) while the sweep waits on Ray: noted, so the loop stops between rows and
    writes what came back (Ray's wait does not give Python the signal)."""

    def __init__(self) -> None:
        self.requested = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._on_signal)

    def _on_signal(self, signum, frame) -> None:
        self.requested = True

    def restore(self) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None
