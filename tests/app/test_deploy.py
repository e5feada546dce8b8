"""Dockerfile and compose.yaml agree with the code (the command exists and parses, the ports and
the health path match, the image runs as a non-root user, records go to a volume). The image is
built and run for real by tests/test_container.py where an engine is usable."""

from __future__ import annotations

import json
import re
import shlex
import tomllib
from pathlib import Path

import pytest
import yaml

from app.cli import build_parser
from app.main import create_app
from app.settings import HEALTH_PATH, Settings, load_settings

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = (ROOT / "Dockerfile").read_text()
COMPOSE = yaml.safe_load((ROOT / "compose.yaml").read_text())


def _instructions() -> list[tuple[str, str]]:
    text = re.sub(r"\\\n", " ", DOCKERFILE)
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def _last(word: str) -> str:
    return [rest for w, rest in _instructions() if w == word][-1]


def _exec_form(text: str) -> list[str]:
    return json.loads(text) if text.startswith("[") else shlex.split(text)


def _serve_args(argv: list[str]):
    assert argv[0] == "sloshless", argv
    return build_parser().parse_args(argv[1:])


def _arg_default(name: str) -> str:
    return next(rest.split("=", 1)[1] for w, rest in _instructions()
                if w == "ARG" and rest.startswith(f"{name}="))


def test_image_is_slim_python_and_non_root() -> None:
    froms = [rest.split()[0] for w, rest in _instructions() if w == "FROM"]
    assert froms and all(f == "${BASE_IMAGE}" for f in froms)
    assert _arg_default("BASE_IMAGE") == "python:3.11-slim"
    user = _last("USER")
    assert user not in ("root", "0")
    assert f"useradd --create-home --uid 1000 {user}" in DOCKERFILE


def test_the_console_script_is_the_package_entry_point() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["scripts"]["sloshless"] == "app.cli:main"
    assert 'pip install ".${EXTRAS:+[$EXTRAS]}"' in DOCKERFILE  # the package, its extras


def test_records_go_to_a_volume() -> None:
    assert "SLOSHLESS_DATA_DIR=/data" in DOCKERFILE and _last("VOLUME") == "/data"
    svc = COMPOSE["services"]["sloshless"]
    assert "sloshless-data:/data" in [v.split("#")[0].strip() for v in svc["volumes"]]
    assert "sloshless-data" in COMPOSE["volumes"]


def test_cmd_is_the_serve_command_and_exposes_its_ports() -> None:
    args = _serve_args(_exec_form(_last("CMD")))
    assert args.command == "serve" and args.func.__module__ == "app.commands.serve"
    exposed = {int(p) for p in _last("EXPOSE").split()}
    assert {args.port, args.viser_port} == exposed
    assert args.host == "0.0.0.0"


def test_healthcheck_hits_the_health_route_on_the_serve_port() -> None:
    args = _serve_args(_exec_form(_last("CMD")))
    hc = _last("HEALTHCHECK")
    assert f"http://127.0.0.1:{args.port}{HEALTH_PATH}" in hc
    app = create_app(Settings(viewer=False))
    assert HEALTH_PATH in app.openapi()["paths"]


def test_frontend_is_shipped_and_pointed_to() -> None:
    assert "COPY frontend /opt/sloshless/frontend" in DOCKERFILE
    assert "SLOSHLESS_FRONTEND_DIR=/opt/sloshless/frontend" in DOCKERFILE
    assert (ROOT / "frontend" / "index.html").is_file()


def test_compose_matches_the_image() -> None:
    svc = COMPOSE["services"]["sloshless"]
    args = _serve_args(svc["command"])
    assert svc["command"] == _exec_form(_last("CMD"))
    published = {int(p.split("#")[0].strip().split(":")[-1]) for p in svc["ports"]}
    assert published == {args.port, args.viser_port}
    assert svc["restart"] in ("always", "unless-stopped", "on-failure")
    hc = " ".join(svc["healthcheck"]["test"])
    assert f"http://127.0.0.1:{args.port}{HEALTH_PATH}" in hc
    assert svc["env_file"], "the token comes from an env file"


def test_the_image_needs_the_token_it_gets_from_the_env_file(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SLOSHLESS_TOKEN", raising=False)
    args = _serve_args(COMPOSE["services"]["sloshless"]["command"])
    with pytest.raises(ValueError, match="SLOSHLESS_TOKEN"):
        load_settings(host=args.host)
    monkeypatch.setenv("SLOSHLESS_TOKEN", "from-the-env-file")
    assert load_settings(host=args.host).token is not None


def test_every_copied_path_exists_and_is_not_docker_ignored() -> None:
    ignored = {line.strip() for line in (ROOT / ".dockerignore").read_text().splitlines()
               if line.strip() and not line.startswith("#")}
    assert ".env" in ignored and ".venv" in ignored  # the token and GBs stay out of the context
    for w, rest in _instructions():
        if w == "COPY" and "--from=" not in rest:
            *sources, _dest = rest.split()
            for src in sources:
                assert (ROOT / src).exists(), f"COPY {src}: no such path"
                assert src not in ignored, f"COPY {src} is excluded by .dockerignore"


def test_package_data_ships_every_data_file_of_the_packages() -> None:
    """The image installs a wheel (not the source tree): a data file no package-data glob
    matches would be missing there."""
    import fnmatch

    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]
    data = [p.relative_to(ROOT).as_posix() for pkg in ("app", "controller", "sims")
            for p in sorted((ROOT / pkg).rglob("*"))
            if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts]
    assert data, "expected the shipped URDF, robot.yaml and scenarios"
    for f in data:
        pkg, rel = f.split("/", 1)
        assert any(fnmatch.fnmatch(rel, g) for g in globs.get(pkg, [])), \
            f"{f} is not in [tool.setuptools.package-data] {pkg}: the image would lack it"
