"""The documentation site: ``mkdocs build --strict`` passes, and the generated reference covers
every CLI command and option, every REST and WebSocket route, every setting, every scenario field
and every NMPC config field. A broken link, a missing anchor or a Python API entry that no longer
exists fails the build (checked on small sites of their own). No network.

The coverage tests walk the parser, the OpenAPI spec and the pydantic models themselves and look
for each name in the built HTML, so a reference that stops listing something fails here."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import typing
from pathlib import Path

import pytest
import yaml
from pydantic import BaseModel

ROOT = Path(__file__).resolve().parent.parent
HOOK = ROOT / "docs" / "hooks" / "reference.py"


def load_hook():
    """The site's hook module (docs/hooks/reference.py), imported from its file."""
    spec = importlib.util.spec_from_file_location("docs_hooks_reference", HOOK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ref = load_hook()


def mkdocs_build(config: Path, site: Path) -> subprocess.CompletedProcess:
    """``mkdocs build --strict`` of ``config`` into ``site`` (not ``-q``: that hides the
    warnings, and strict mode only fails on the warnings it sees)."""
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "-f", str(config), "-d", str(site)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The site, built once for this module."""
    out = tmp_path_factory.mktemp("site")
    done = mkdocs_build(ROOT / "mkdocs.yml", out)
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stdout}\n{done.stderr}"
    return out


def page(site: Path, uri: str) -> str:
    """The built HTML of the page whose source is ``uri`` (``reference/cli.md``)."""
    return (site / uri.removesuffix(".md") / "index.html").read_text(encoding="utf-8")


def section(html: str, start_id: str, next_ids: list[str]) -> str:
    """The part of ``html`` from the element with ``start_id`` to the next of ``next_ids``."""
    start = html.index(f'id="{start_id}"')
    ends = [i for i in (html.find(f'id="{n}"', start + 1) for n in next_ids) if i > 0]
    return html[start:min(ends, default=len(html))]


def test_the_site_builds_strictly_with_every_page(site: Path):
    for uri in [*ref.GENERATED, "index.md", "reference/python.md", "getting-started.md"]:
        assert (site / uri.removesuffix(".md") / "index.html").is_file() or (
            uri == "index.md" and (site / "index.html").is_file()), uri
    home = (site / "index.html").read_text(encoding="utf-8")
    assert 'href="reference/cli/"' in home  # the README, its docs/ links made site links
    assert (site / "repo" / "examples" / "carry_a_cup.py").is_file()  # a link out of docs/


def test_every_cli_command_and_option_is_in_the_reference(site: Path):
    from sloshless.app.cli import build_parser

    html = page(site, "reference/cli.md")
    commands = list(ref.cli_commands(build_parser()))
    ids = [ref.anchor(prog) for prog, _, _ in commands]
    assert len(commands) > 20  # sloshless, its commands and their subcommands
    for (prog, _, parser), id_ in zip(commands, ids, strict=True):
        part = section(html, id_, [i for i in ids if i != id_])
        assert f"<code>{prog}</code>" in part
        for action in parser._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"<code>{flag}" in part, f"{prog} {flag}"


def test_every_rest_and_websocket_route_is_in_the_reference(site: Path):
    from sloshless.app.main import create_app
    from sloshless.app.settings import Settings

    html = page(site, "reference/rest.md")
    app = create_app(Settings(viewer=False))
    spec = app.openapi()
    n = 0
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            n += 1
            assert f'id="{ref.anchor(method.upper(), path)}"' in html, f"{method} {path}"
            for media in op.get("requestBody", {}).get("content", {}).values():
                name = media["schema"]["$ref"].rsplit("/", 1)[-1]
                assert f'href="#{ref.anchor("schema", name)}"' in html
    assert n >= 20
    for name in spec["components"]["schemas"]:
        assert f'id="{ref.anchor("schema", name)}"' in html, name
    ws = [r for r in ref._websocket_routes(app.routes)]
    assert [p for p, _ in ws] == ["/ws/telemetry"]
    part = section(html, ref.anchor("ws", "/ws/telemetry"), ["schemas"])
    assert 'href="#schema-telemetryframe"' in part


def test_a_websocket_route_without_a_message_schema_fails_the_reference():
    from fastapi import FastAPI, WebSocket

    app = FastAPI()

    @app.websocket("/ws/other")
    async def other(websocket: WebSocket) -> None:
        """Something new."""

    with pytest.raises(ValueError, match="/ws/other has no message schema"):
        ref.websocket_routes(app)


def field_paths(model: type[BaseModel], prefix: str = "", seen: set | None = None,
                list_roots: dict[type, str] | None = None) -> list[str]:
    """Every field path of ``model``, dotted, ``[]`` after a list of models; a model met again
    is not walked again (the reference links to its first section)."""
    seen = set() if seen is None else seen
    list_roots = list_roots or {}
    seen.add(model)
    out = []
    for name, f in model.model_fields.items():
        full = f"{prefix}.{f.alias or name}" if prefix else (f.alias or name)
        out.append(full)
        args = typing.get_args(f.annotation)
        is_list = typing.get_origin(f.annotation) in (list, tuple) or any(
            typing.get_origin(a) in (list, tuple) for a in args)
        inner = [a for a in (f.annotation, *args, *(x for a in args for x in typing.get_args(a)))
                 if isinstance(a, type) and issubclass(a, BaseModel)]
        for m in dict.fromkeys(inner):
            if m in list_roots:
                (m,) = [a for a in typing.get_args(m.model_fields[list_roots[m]].annotation)
                        if isinstance(a, type) and issubclass(a, BaseModel)]
                sub = f"{full}[]"
            else:
                sub = f"{full}[]" if is_list else full
            if m not in seen:
                out += field_paths(m, sub, seen, list_roots)
    return out


def test_every_setting_is_in_the_reference_with_its_environment_variable(site: Path):
    from sloshless.app.settings import ENV_PREFIX, Settings

    html = page(site, "reference/settings.md")
    paths = field_paths(Settings)
    assert {"host", "rosbridge.url", "rosbridge.mocap.obstacles[].offset",
            "recording.keep_days"} <= set(paths)
    for path in paths:
        assert f"<code>{path}</code>" in html, path
        if "[]" not in path:
            env = ENV_PREFIX + path.replace(".", "__").upper()
            assert f"<code>{env}</code>" in html, env


def test_every_scenario_field_is_in_the_reference(site: Path):
    from sloshless.controller.payload import Payload
    from sloshless.sims.scenario import Scenario, shipped_scenarios

    html = page(site, "reference/scenario.md")
    paths = field_paths(Scenario, list_roots={Payload: "objects"})
    assert {"goals[].position", "payload[].fill_height", "obstacles[].velocity",
            "twin.realism.seed", "robot.base.yaw"} <= set(paths)
    for path in paths:
        assert f"<code>{path}</code>" in html, path
    for scenario in shipped_scenarios():
        assert f"<code>{scenario.stem}</code>" in html, scenario.stem


def test_every_nmpc_config_field_is_in_the_reference(site: Path):
    from sloshless.controller.nmpc.config import NmpcConfig

    html = page(site, "reference/nmpc-config.md")
    paths = field_paths(NmpcConfig)
    assert len(paths) > 40
    for path in paths:
        assert f"<code>{path}</code>" in html, path


def test_every_trajectory_file_and_verdict_field_is_in_the_reference(site: Path):
    from sloshless.controller.cup import CupConfig
    from sloshless.controller.payload import Payload, PayloadObject
    from sloshless.controller.trajectory_schema import CheckResult, TrajectoryCheckRequest

    html = page(site, "reference/trajectory-file.md")
    # the payload and the cup are documented on the scenario page
    paths = field_paths(TrajectoryCheckRequest, seen={PayloadObject, CupConfig},
                        list_roots={Payload: "objects"}) + field_paths(CheckResult)
    assert {"joint_trajectory.points[].time_from_start.nanosec", "options.mu_margin",
            "violations[].kind", "payload"} <= set(paths)
    for path in paths:
        assert f"<code>{path}</code>" in html, path
    assert 'href="../scenario/#payload"' in html


def small_site(tmp_path: Path, pages: dict[str, str], plugins: list | None = None) -> Path:
    """A site of ``pages`` with the real config's validation and markdown settings."""
    real = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    docs = tmp_path / "docs"
    docs.mkdir()
    for name, text in pages.items():
        (docs / name).write_text(text, encoding="utf-8")
    config = {"site_name": "t", "docs_dir": str(docs), "strict": True,
              "validation": real["validation"],
              "markdown_extensions": real["markdown_extensions"],
              "nav": list(pages)}
    if plugins is not None:
        config["plugins"] = plugins
    path = tmp_path / "mkdocs.yml"
    path.write_text(yaml.safe_dump(config), encoding="utf-8")
    return path


def test_a_broken_link_or_anchor_fails_the_build(tmp_path: Path):
    config = small_site(tmp_path, {
        "index.md": "# Home\n\n## Part\n\n[ok](other.md#a-heading) [self](#part)\n",
        "other.md": "# A heading\n\n[gone](missing.md) [no anchor](index.md#nowhere)\n"})
    done = mkdocs_build(config, tmp_path / "site")
    assert done.returncode != 0
    assert "'missing.md'" in done.stderr and "'#nowhere'" in done.stderr
    assert "a-heading" not in done.stderr and "#part" not in done.stderr


def test_a_python_api_entry_that_is_gone_fails_the_build(tmp_path: Path):
    real = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    plugins = [p for p in real["plugins"] if isinstance(p, dict) and "mkdocstrings" in p]
    python = plugins[0]["mkdocstrings"]["handlers"]["python"]
    python["paths"] = [str(ref.package_view(ROOT, tmp_path / "view")), str(ROOT)]
    python["options"]["extensions"] = [str(ROOT / e) for e in python["options"]["extensions"]]
    config = small_site(tmp_path, {"index.md": "# API\n\n::: sloshless.sims.scenario.Scenario\n"
                                   "\n::: sloshless.sims.scenario.no_such_loader\n"},
                        plugins=plugins)
    done = mkdocs_build(config, tmp_path / "site")
    assert done.returncode != 0
    assert "sloshless.sims.scenario.no_such_loader" in done.stderr
    assert "sloshless.sims.scenario.Scenario" not in done.stderr  # the real one is found
