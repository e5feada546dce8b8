"""``sloshless report``: the results page (docs/results.md) rendered from the benches' stored
JSON.

The results directory (default ``docs/results/``) holds one ``NAME.json`` per stored bench run
(:class:`StoredRun`: the command line it ran with, the date, the commit, the machine and the JSON
the command printed). Each section of the page is a Jinja2 template under
``app/commands/report_templates/`` that reads the runs it names and prints their numbers; the
prose (what a bench measures, how to read it) is in the templates, never a figure. A section
whose runs are not all stored is an error naming them (:data:`SECTIONS`): no figure is typed
by hand.

``--run NAMES`` first re-runs the named stored runs (``all``: every one) with their stored
command lines and stores their new JSON; ``--add NAME COMMAND`` runs a new command line and
stores its JSON as the run ``NAME``; ``--check`` renders and compares with the page instead
of writing it (exit 1 when they differ), so the page cannot drift from the JSON.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError

from sloshless.app.commands._args import error

#: Where the section templates live.
TEMPLATES_DIR = Path(__file__).resolve().parent / "report_templates"

#: The page's sections, in order: (section, the stored runs it reads; a trailing ``?`` marks
#: one it reads where stored). A section is ``SECTION.md.j2`` rendered from its runs; one
#: whose runs are not all stored cannot be rendered. A template reads a run named ``a-b`` as
#: ``a_b``.
SECTIONS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("header", ()),
    ("transport", ("optimal", "transport?")),
    ("goals", ("goals",)),
    ("estop", ("estop",)),
    ("fallback", ("fallback",)),
    ("speed", ("speed",)),
    ("mpc", ("mpc",)),
    ("obstacles", ("obstacles", "obstacles-warning?")),
    ("robots", ("goals-gen3?", "mpc-gen3?", "estop-gen3?", "goals-omni?", "mpc-omni?",
                "estop-omni?", "goals-table?", "mpc-table?")),
    ("sweep", ("sweep",)),
    ("telemetry", ("telemetry",)),
    ("load", ("load-thread", "load-process", "load-soak?")),
    ("models", ("slosh-2", "slosh-6", "check-gentle", "check-violent")),
    ("retime", ("retime", "retime-gen3?", "retime-omni?")),
    ("rl", ("rl", "rl-cup?", "rl-water?", "rl-study?")),
)

#: Commands a stored run may be re-run with (its first word after any ``VAR=value``).
PROGRAM = "sloshless"


class StoredRun(BaseModel):
    """One stored run: ``docs/results/NAME.json``.

    Attributes:
        command: the exact command line it ran with (``VAR=value`` prefixes allowed), e.g.
            ``sloshless bench goals --json --no-progress --n 100 --seed 1``.
        date: the day it ran, ``YYYY-MM-DD`` (UTC).
        commit: the repository's commit when it started (short hash; ``-dirty`` appended
            where the working tree's tracked files differed from it), where known.
        machine: the machine it ran on (``cpu``, ``cores``, ``machine``,
            ``load_average_1min``), as the benches print it; ``None`` for a command whose
            figures do not depend on the machine (a model's response).
        output: the JSON object the command printed (``machine`` included where it printed one).
        trimmed: what was left out of ``output`` to keep the file small (the page does not use
            it), in words; ``None`` where nothing was.
        note: anything else about the run the page should say (e.g. where ``machine`` came
            from when the command printed none), in words.
    """

    model_config = ConfigDict(extra="forbid")

    command: str
    date: dt.date
    commit: str | None = None
    machine: dict[str, Any] | None = None
    output: dict[str, Any]
    trimmed: str | None = None
    note: str | None = None


class ReportError(ValueError):
    """A results directory, stored run or ``--run`` name that cannot be used (one line)."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report", help="render docs/results.md from the benches' stored JSON",
        description="Render the results page from the stored bench runs (one NAME.json per run "
        "in the results directory), optionally re-running some first; --check compares instead "
        "of writing.",
    )
    p.add_argument("--results-dir", metavar="DIR", default="docs/results",
                   help="the stored runs, one NAME.json each (default docs/results)")
    p.add_argument("--out", metavar="FILE", default="docs/results.md",
                   help="the page to write (default docs/results.md)")
    p.add_argument("--run", metavar="NAMES",
                   help="comma-separated stored runs to re-run first with their stored command "
                   "lines, their new JSON stored (all: every stored run)")
    p.add_argument("--add", nargs=2, metavar=("NAME", "COMMAND"),
                   help="run COMMAND (one sloshless command line, quoted; VAR=value prefixes "
                   "allowed) and store its JSON as a new run NAME, the machine recorded, then "
                   "render")
    p.add_argument("--check", action="store_true",
                   help="write nothing: exit 1 when FILE differs from what the stored runs render")
    p.set_defaults(func=run_report)


def load_runs(results_dir: Path) -> dict[str, StoredRun]:
    """Every ``NAME.json`` in ``results_dir`` as name -> :class:`StoredRun`.

    Raises:
        ReportError: no such directory, a file that is not JSON or not a stored run.
    """
    if not results_dir.is_dir():
        raise ReportError(f"--results-dir: no directory {str(results_dir)!r}")
    runs = {}
    for path in sorted(results_dir.glob("*.json")):
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ReportError(f"{path}: not JSON ({exc.msg}, line {exc.lineno})") from None
        try:
            runs[path.stem] = StoredRun.model_validate(data)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"]) or "the file"
            raise ReportError(f"{path}: not a stored run ({where}: {first['msg']})") from None
    return runs


def machine_line(machine: dict[str, Any] | None) -> str:
    """The machine in words: ``AMD EPYC, 2 cores, x86_64, load average 4.1 (1 min)``."""
    if not machine:
        return "any (the figures do not depend on the machine)"
    parts = [str(machine.get("cpu") or "unknown CPU")]
    if machine.get("cores"):
        parts.append(f"{machine['cores']} cores")
    if machine.get("machine"):
        parts.append(str(machine["machine"]))
    load = machine.get("load_average_1min")
    parts.append(f"load average {load:.1f} (1 min)" if load is not None
                 else "load average not recorded")
    return ", ".join(parts)


def num(value: Any, digits: int = 2, unit: str = "") -> str:
    """``value`` with ``digits`` decimals (``—`` for ``None``), ``unit`` appended."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.{digits}f}{unit}"


def _environment():
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES_DIR),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False)
    env.filters["num"] = num
    env.filters["yesno"] = lambda v: "—" if v is None else ("yes" if v else "no")
    env.globals["machine_line"] = machine_line
    return env


def render(runs: dict[str, StoredRun]) -> str:
    """The results page from ``runs`` (see :data:`SECTIONS`).

    Raises:
        ReportError: a section whose runs are not all stored, a stored run whose output its
            template cannot read (a missing key), or a section with no template yet.
    """
    import jinja2

    env = _environment()
    parts = []
    for section, names in SECTIONS:
        keys = [n.rstrip("?") for n in names]
        missing = [n for n in names if not n.endswith("?") and n not in runs]
        if missing:
            raise ReportError(f"section {section} needs the stored run(s) {', '.join(missing)}: "
                              f"store one with `sloshless report --add NAME COMMAND`")
        template = f"{section}.md.j2"
        if not (TEMPLATES_DIR / template).is_file():
            raise ReportError(f"no template {template} renders the stored runs "
                              f"{', '.join(keys)} yet")
        try:
            context = {k.replace("-", "_"): runs.get(k) for k in keys}
            parts.append(env.get_template(template).render(**context))
        except jinja2.UndefinedError as exc:
            raise ReportError(f"{template}: a stored run lacks a figure ({exc.message})") \
                from None
    return "\n".join(p.strip("\n") + "\n" for p in parts)


def _git_commit() -> str | None:
    """The short hash of HEAD, ``-dirty`` appended where tracked files differ from it (the run
    then ran on code no commit holds); ``None`` outside a repository."""
    try:
        done = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    commit = done.stdout.strip()
    if not commit:
        return None
    return f"{commit}-dirty" if status.returncode == 0 and status.stdout.strip() else commit


def rerun(name: str, stored: StoredRun, results_dir: Path) -> StoredRun:
    """Run ``stored``'s command line again (``sloshless`` as this interpreter's
    ``python -m sloshless.app.cli``, ``VAR=value`` prefixes as environment), store its JSON as
    ``results_dir/NAME.json`` and return the new run.

    Raises:
        ReportError: a command line that is not a ``sloshless`` command, a command that exits
            2 (bad input) or prints no JSON object.
    """
    words = shlex.split(stored.command)
    env = dict(os.environ)
    while words and "=" in words[0] and not words[0].startswith("-"):
        key, _, value = words.pop(0).partition("=")
        env[key] = value
    if not words or words[0] != PROGRAM:
        raise ReportError(f"--run {name}: the stored command is not a {PROGRAM} command: "
                          f"{stored.command!r}")
    commit = _git_commit()  # the code the command imports: HEAD as it starts
    print(f"report: running {stored.command}", file=sys.stderr)
    done = subprocess.run([sys.executable, "-m", "sloshless.app.cli", *words[1:]], env=env,
                          stdout=subprocess.PIPE, text=True)
    if done.returncode == 2:  # a usage or input error (1 may be a verdict with its JSON)
        raise ReportError(f"--run {name}: {stored.command!r} exited 2 (bad input)")
    output = None
    try:  # the whole of stdout one JSON object (printed indented, e.g. rl eval --json) ...
        output = json.loads(done.stdout)
    except json.JSONDecodeError:  # ... or the last line that is one (a bench's)
        for line in reversed(done.stdout.splitlines()):
            try:
                output = json.loads(line)
                break
            except json.JSONDecodeError:
                continue
    if not isinstance(output, dict):
        raise ReportError(f"--run {name}: {stored.command!r} printed no JSON object (exit "
                          f"{done.returncode})")
    from sloshless.app.commands.bench._report import machine

    new = StoredRun(command=stored.command, date=dt.datetime.now(dt.UTC).date(),
                    commit=commit,
                    machine=(output.get("machine") or machine()) if stored.machine else None,
                    output=output)
    write_run(results_dir / f"{name}.json", new)
    return new


def write_run(path: Path, run: StoredRun) -> None:
    """``run`` as compact JSON (one line, no spaces), a newline at the end."""
    path.write_text(json.dumps(run.model_dump(mode="json", exclude_none=True),
                               separators=(",", ":")) + "\n", encoding="utf-8")


def add_run(name: str, command: str, runs: dict[str, StoredRun],
            results_dir: Path) -> StoredRun:
    """Run ``command`` and store its JSON as the new run ``results_dir/NAME.json`` (as
    :func:`rerun` does, the machine recorded).

    Raises:
        ReportError: a name that is not a file stem (``[a-z0-9-]``) or is stored already (re-run
            it with ``--run``), or what :func:`rerun` raises.
    """
    if not name or not all(c.islower() or c.isdigit() or c == "-" for c in name):
        raise ReportError(f"--add: the name must be lower-case letters, digits and '-': {name!r}")
    if name in runs:
        raise ReportError(f"--add: {name!r} is stored already: re-run it with --run {name}")
    placeholder = StoredRun(command=command, date=dt.datetime.now(dt.UTC).date(), output={},
                            machine={"cpu": "to be recorded"})
    return rerun(name, placeholder, results_dir)


def run_names(spec: str, runs: dict[str, StoredRun]) -> list[str]:
    """``--run``'s names (``all``: every stored run).

    Raises:
        ReportError: no name, or a name with no stored run (it has no command line to re-run).
    """
    names = [n.strip() for n in spec.split(",") if n.strip()]
    if names == ["all"]:
        return sorted(runs)
    if not names:
        raise ReportError("--run: name at least one stored run, or all")
    for n in names:
        if n not in runs:
            raise ReportError(f"--run: no stored run {n!r} (stored: {', '.join(sorted(runs))})")
    return names


def run_report(args: argparse.Namespace) -> int:
    try:
        import jinja2  # noqa: F401
    except ImportError:
        return error("report", "needs jinja2: pip install -e '.[docs]'")
    results_dir, out = Path(args.results_dir), Path(args.out)
    try:
        runs = load_runs(results_dir)
        if args.check and (args.run is not None or args.add is not None):
            raise ReportError(f"{'--run' if args.run is not None else '--add'} and --check: "
                              "give one")
        if args.add is not None:
            name, command = args.add
            runs[name] = add_run(name, command, runs, results_dir)
        if args.run is not None:
            for name in run_names(args.run, runs):
                runs[name] = rerun(name, runs[name], results_dir)
        if args.add is not None or args.run is not None:
            runs = load_runs(results_dir)  # with any run stored beside this one meanwhile
        page = render(runs)
    except ReportError as exc:
        return error("report", str(exc))
    if args.check:
        current = out.read_text(encoding="utf-8") if out.is_file() else None
        if current != page:
            print(f"sloshless report: {out} differs from what {results_dir}/*.json render: run "
                  f"sloshless report", file=sys.stderr)
            return 1
        return 0
    out.write_text(page, encoding="utf-8")
    print(f"report: wrote {out} from {len(runs)} stored runs", file=sys.stderr)
    return 0
