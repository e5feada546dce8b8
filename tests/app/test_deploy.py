"""Dockerfile and compose.yaml agree with the code (the command exists and parses, the ports and
the health path match, the image runs as a non-root user, records go to a volume). The image is
built and run for real by tests/test_container.py where an engine is usable."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

from sloshless.app.cli import build_parser
from sloshless.app.main import create_app
from sloshless.app.settings import HEALTH_PATH, Settings, load_settings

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
    assert project["scripts"]["sloshless"] == "sloshless.app.cli:main"
    assert 'pip install ".${EXTRAS:+[$EXTRAS]}"' in DOCKERFILE  # the package, its extras


def test_records_go_to_a_volume() -> None:
    assert "SLOSHLESS_DATA_DIR=/data" in DOCKERFILE and _last("VOLUME") == "/data"
    svc = COMPOSE["services"]["sloshless"]
    assert "sloshless-data:/data" in [v.split("#")[0].strip() for v in svc["volumes"]]
    assert "sloshless-data" in COMPOSE["volumes"]


def test_cmd_is_the_serve_command_and_exposes_its_ports() -> None:
    args = _serve_args(_exec_form(_last("CMD")))
    assert args.command == "serve" and args.func.__module__ == "sloshless.app.commands.serve"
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


def test_the_wheel_ships_one_package_with_every_data_file(tmp_path) -> None:
    """The image installs a wheel (not the source tree), built here from a copy of the sources:
    it holds one top-level package, ``sloshless`` (the layers under it, nothing called ``app``
    beside a user's own), every data file of the layers (a file no package-data glob matches
    would be missing there) and the console script."""
    import shutil
    import zipfile

    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md", "LICENSE", "sloshless", "app",
                 "controller", "sims"):
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        elif (ROOT / name).exists():
            shutil.copy(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(tmp_path / "dist"), str(src)],
                   check=True, capture_output=True, text=True)
    (wheel,) = (tmp_path / "dist").glob("sloshless-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        entry_points = zf.read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
    assert {n.split("/")[0] for n in names} == {"sloshless", wheel.name.split("-py3")[0]
                                                 + ".dist-info"}, sorted(names)[:20]
    data = [p.relative_to(ROOT).as_posix() for pkg in ("app", "controller", "sims")
            for p in sorted((ROOT / pkg).rglob("*"))
            if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts]
    assert data, "expected the shipped URDF, robot.yaml and scenarios"
    missing = [f for f in data if f"sloshless/{f}" not in names]
    assert not missing, f"not in the wheel (add to [tool.setuptools.package-data]): {missing}"
    assert "sloshless = sloshless.app.cli:main" in entry_points, entry_points
