"""The documentation site's generated pages, built from the code on every ``mkdocs build``.

A MkDocs hook (``hooks:`` in ``mkdocs.yml``), not a plugin: MkDocs runs it from this file, so the
generated reference needs no package of its own and nothing is written into ``docs/``. It adds
these pages (:data:`GENERATED`) to the build:

- ``reference/cli.md``: every command and subcommand of the real argparse parser
  (:func:`app.cli.build_parser`), with its usage, options, defaults and help;
- ``reference/rest.md``: every route of the FastAPI app's OpenAPI spec (the app object is built,
  no server is started), its parameters, body and responses, the WebSocket routes with the
  messages they send (:data:`WS_MESSAGES`), and every schema they use;
- ``reference/settings.md``: every field of :class:`app.settings.Settings`, nested ones included,
  with its type, default, range, description and environment variable;
- ``reference/scenario.md``: every field of a scenario file (:class:`sims.scenario.Scenario`), of
  the payload objects, obstacles and twin settings it holds, and the shipped scenarios;
- ``reference/nmpc-config.md``: every field of :class:`controller.nmpc.config.NmpcConfig` (a
  scenario's ``controller_config``);
- ``reference/trajectory-file.md``: every field of the trajectory check's file
  (:class:`controller.trajectory_schema.TrajectoryCheckRequest`) and of its verdict
  (:class:`controller.trajectory_schema.CheckResult`);
- ``index.md``: the README, its links rewritten to the site's pages.

It also copies the repository files that pages link to outside ``docs/`` (``../examples/x.py``)
into the site under ``repo/`` and points the links there, so MkDocs checks those links too.

The ``*_reference`` functions return the Markdown, for the tests as for the build.
"""

from __future__ import annotations

import argparse
import inspect
import json
import posixpath
import re
import sys
import types
import typing
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from mkdocs.plugins import event_priority

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # `mkdocs build` from a checkout without the package installed
    sys.path.insert(0, str(ROOT))

#: Where each WebSocket route's messages are described: path -> (direction, model path).
WS_MESSAGES: dict[str, tuple[str, str]] = {
    "/ws/telemetry": ("server to client, one JSON text frame per telemetry period",
                      "sloshless.app.schemas.TelemetryFrame"),
}

#: The generated pages: site path -> the name of the function here that returns its Markdown.
GENERATED: dict[str, str] = {
    "reference/cli.md": "cli_reference",
    "reference/rest.md": "rest_reference",
    "reference/settings.md": "settings_reference",
    "reference/scenario.md": "scenario_reference",
    "reference/nmpc-config.md": "nmpc_config_reference",
    "reference/trajectory-file.md": "trajectory_file_reference",
}

NOTE = ("!!! note \"Generated\"\n    This page is generated from {what} when the site is built "
        "(`docs/hooks/reference.py`); edit the code, not this page.\n")


# --- small Markdown helpers ------------------------------------------------------------------


def cell(text: object) -> str:
    """``text`` fit for one Markdown table cell: one line, pipes escaped."""
    s = " ".join(str(text).split())
    return s.replace("|", "\\|")


def code(text: object) -> str:
    """``text`` as inline code (backticks inside it survive), fit for a table cell."""
    s = " ".join(str(text).split()).replace("|", "\\|")
    fence = "``" if "`" in s else "`"
    pad = " " if s.startswith("`") or s.endswith("`") else ""
    return f"{fence}{pad}{s}{pad}{fence}"


def rst_to_md(text: str | None) -> str:
    """A docstring's reStructuredText bits as Markdown: ``x`` to `x`, :role:`x` to `x`
    (``~a.b.x``: `x`), as ``griffe_roles.py`` does for the Python API page."""
    if not text:
        return ""
    text = re.sub(r":(?:py:)?(?:class|func|meth|mod|data|attr|obj|exc|const):`(~?)([^`]+)`",
                  lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`",
                  text)
    return re.sub(r"``([^`]+)``", r"`\1`", text)


def first_sentence(text: str) -> str:
    """The first sentence of ``text``'s first paragraph, without its full stop."""
    para = " ".join(text.strip().split("\n\n")[0].split())
    return re.split(r"(?<=\.)\s+(?=[A-Z`(])", para, maxsplit=1)[0].rstrip(".")


def anchor(*parts: str) -> str:
    """An id for a heading: lower case, runs of other characters as one hyphen."""
    return re.sub(r"[^a-z0-9]+", "-", "-".join(parts).lower()).strip("-")


def table(head: Iterable[str], rows: Iterable[Iterable[object]]) -> str:
    """A Markdown table."""
    head = list(head)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


# --- the CLI ---------------------------------------------------------------------------------


def _subcommands(parser: argparse.ArgumentParser
                 ) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """``(name, help, parser)`` of each subcommand of ``parser``, in --help order."""
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            out += [(name, helps.get(name, ""), sub) for name, sub in action.choices.items()]
    return out


def cli_commands(parser: argparse.ArgumentParser | None = None
                 ) -> Iterator[tuple[str, str, argparse.ArgumentParser]]:
    """Every command of the ``sloshless`` parser, depth first: ``(prog, help, parser)``, the
    top-level parser first (``prog`` is the full command line, ``sloshless sim run``)."""
    if parser is None:
        from sloshless.app.cli import build_parser

        parser = build_parser()

    def walk(p: argparse.ArgumentParser, help_: str):
        yield p.prog, help_, p
        for _, h, sub in _subcommands(p):
            yield from walk(sub, h)

    yield from walk(parser, parser.description or "")


def _usage(parser: argparse.ArgumentParser) -> str:
    fmt = argparse.HelpFormatter(parser.prog, width=96)
    fmt.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups, prefix="")
    return fmt.format_help().strip()


def _option_rows(parser: argparse.ArgumentParser) -> list[list[str]]:
    fmt = argparse.HelpFormatter(parser.prog)
    rows = []
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction | argparse._SubParsersAction):
            continue
        if a.help == argparse.SUPPRESS:
            continue
        if a.option_strings:
            name = ", ".join(a.option_strings)
            takes = a.nargs != 0
            meta = fmt._format_args(a, a.dest.upper()) if takes and not a.choices else ""
        else:
            name, meta = a.metavar or a.dest, fmt._format_args(a, a.dest)
            if meta == name:
                meta = ""
        choices = ", ".join(map(str, a.choices)) if a.choices else ""
        default = ""
        if (a.option_strings and a.nargs != 0 and a.default not in (None, argparse.SUPPRESS)
                and not isinstance(a, argparse._AppendAction)):
            default = code(a.default if not isinstance(a.default, list | tuple)
                           else " ".join(map(str, a.default)))
        helptext = fmt._expand_help(a) if a.help else ""
        rows.append([code(name), code(meta) if meta else "", cell(choices), default,
                     cell(helptext)])
    return rows


def cli_reference() -> str:
    """The ``sloshless`` command line, from its parser."""
    commands = list(cli_commands())
    out = ["# Command-line reference\n", NOTE.format(what="the `sloshless` parser (`app.cli`)"),
           "Every command takes `--help`. The guide: [the `sloshless` command](../cli.md).\n",
           table(["command", "what"],
                 [[f"[{code(prog)}](#{anchor(prog)})", cell(h)] for prog, h, _ in commands[1:]])]
    for prog, help_, p in commands:
        depth = prog.count(" ")
        out.append(f"{'#' * (2 if depth <= 1 else 3)} `{prog}` {{#{anchor(prog)}}}\n")
        if help_ and depth:
            out.append(f"{cell(help_)[0].upper()}{cell(help_)[1:]}.\n")
        if p.description and depth:
            out.append(p.description.strip() + "\n")
        out.append(f"```text\n{_usage(p)}\n```\n")
        subs = _subcommands(p)
        if subs and depth:
            out.append(table(["subcommand", "what"],
                             [[f"[{code(n)}](#{anchor(prog, n)})", cell(h)] for n, h, _ in subs]))
        rows = _option_rows(p)
        if rows:
            out.append(table(["argument", "value", "choices", "default", "what"], rows))
        if p.epilog:
            out.append(p.epilog.strip() + "\n")
    return "\n".join(out)


# --- JSON Schema (OpenAPI components and WebSocket messages) -----------------------------------


def _ref_name(ref: str) -> str:
    return ref.rsplit("/", 1)[-1]


def schema_type(s: dict[str, Any], link: Callable[[str], str]) -> str:
    """A JSON schema as a short type: ``number``, ``[number, number, number]``,
    ``list[GoalResponse]``, ``"ok" | "degraded"``; ``link`` turns a schema name into a link."""
    if "$ref" in s:
        return link(_ref_name(s["$ref"]))
    if "const" in s:
        return code(json.dumps(s["const"]))
    if "enum" in s:
        return " \\| ".join(code(json.dumps(v)) for v in s["enum"])
    for key in ("anyOf", "oneOf", "allOf"):
        if key in s:
            return " \\| ".join(schema_type(x, link) for x in s[key])
    t = s.get("type")
    if isinstance(t, list):
        return " \\| ".join(schema_type({**s, "type": x}, link) for x in t)
    if t == "array":
        if "prefixItems" in s:
            items = [schema_type(x, link) for x in s["prefixItems"]]
            return "[" + ", ".join(items) + "]"
        inner = schema_type(s.get("items", {}), link)
        n_min, n_max = s.get("minItems"), s.get("maxItems")
        if n_min is not None and n_min == n_max:
            return f"[{inner} × {n_min}]"
        return f"list[{inner}]"
    if t == "object" and "additionalProperties" in s and not s.get("properties"):
        extra = s["additionalProperties"]
        value = schema_type(extra, link) if isinstance(extra, dict) else "any"
        return f"map[string, {value}]"
    if t == "string" and s.get("format"):
        return f"string ({s['format']})"
    return t or "any"


def schema_bounds(s: dict[str, Any]) -> str:
    """A field schema's range and length limits, as ``> 0, ≤ 5``."""
    marks = {"exclusiveMinimum": ">", "minimum": "≥", "exclusiveMaximum": "<", "maximum": "≤"}
    found = [f"{m} {s[k]:.6g}" if isinstance(s[k], float) else f"{m} {s[k]}"
             for k, m in marks.items() if k in s]
    for k, m in (("minLength", "length ≥"), ("maxLength", "length ≤"), ("minItems", "items ≥"),
                 ("maxItems", "items ≤")):
        if k in s and not (k.endswith("Items") and s.get("minItems") == s.get("maxItems")):
            found.append(f"{m} {s[k]}")
    if "pattern" in s:
        found.append(f"matches {code(s['pattern'])}")
    for key in ("anyOf", "oneOf"):
        for sub in s.get(key, []):
            b = schema_bounds(sub)
            if b:
                found.append(b)
    return ", ".join(found)


def schema_section(name: str, s: dict[str, Any], link: Callable[[str], str]) -> str:
    """One object schema as a heading, its description and a table of its properties."""
    out = [f"### {name} {{#{anchor('schema', name)}}}\n"]
    if s.get("description"):
        out.append(rst_to_md(s["description"]).strip() + "\n")
    props = s.get("properties")
    if props:
        required = set(s.get("required", []))
        rows = []
        for key, p in props.items():
            default = code(json.dumps(p["default"])) if "default" in p else ""
            bounds = schema_bounds(p)
            rows.append([code(key), schema_type(p, link) + (f"<br>{cell(bounds)}" if bounds
                                                             else ""),
                         "yes" if key in required else "", default,
                         cell(rst_to_md(p.get("description")))])
        out.append(table(["field", "type, range", "required", "default", "what"], rows))
    elif "enum" in s or "type" in s:
        out.append(f"Type: {schema_type(s, link)}.\n")
    return "\n".join(out)


def _body_and_responses(op: dict[str, Any], link: Callable[[str], str]) -> list[str]:
    out = []
    params = op.get("parameters", [])
    if params:
        out.append(table(["parameter", "in", "type", "required", "what"], [
            [code(p["name"]), p["in"], schema_type(p.get("schema", {}), link),
             "yes" if p.get("required") else "", cell(rst_to_md(p.get("description")))]
            for p in params]))
    body = op.get("requestBody")
    if body:
        for ctype, media in body.get("content", {}).items():
            req = "required" if body.get("required") else "optional"
            out.append(f"**Body** ({ctype}, {req}): "
                       f"{schema_type(media.get('schema', {}), link)}\n")
    rows = []
    for status, resp in op.get("responses", {}).items():
        models = [schema_type(m.get("schema", {}), link)
                  for m in resp.get("content", {}).values()]
        rows.append([code(status), cell(resp.get("description", "")), " ".join(models)])
    out.append(table(["status", "meaning", "body"], rows))
    return out


def openapi_spec(token: str | None = None) -> dict[str, Any]:
    """The service's OpenAPI spec, from the app object (no server, no runtime started), for
    default settings with ``token`` (None: without one)."""
    from sloshless.app.main import create_app
    from sloshless.app.settings import Settings

    return create_app(Settings(viewer=False, token=token)).openapi()


def _auto_summary(op: dict[str, Any]) -> bool:
    """Whether ``op``'s summary is FastAPI's default, the function's name title-cased."""
    name = op.get("operationId", "").split("_api_")[0]
    return op.get("summary", "") == name.replace("_", " ").title()


def route_blurb(op: dict[str, Any]) -> str:
    """One line on what an operation does: its summary, or where that is only the function's
    name, its description's first sentence."""
    desc = rst_to_md(op.get("description", "")).strip()
    if desc and _auto_summary(op):
        return first_sentence(desc)
    return op.get("summary", "")


def routes(spec: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    """``(METHOD, path, operation)`` of every operation in ``spec``, in its order."""
    return [(m.upper(), path, op) for path, ops in spec["paths"].items()
            for m, op in ops.items() if isinstance(op, dict)]


def _websocket_routes(routes: Iterable[Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """``(path, route)`` of every WebSocket route in ``routes``, inside included routers too
    (FastAPI keeps an included router as one route that holds the original router)."""
    from starlette.routing import WebSocketRoute

    for r in routes:
        inner = getattr(r, "original_router", None)
        if inner is not None:
            ctx = getattr(r, "include_context", None)
            yield from _websocket_routes(inner.routes, prefix + getattr(ctx, "prefix", ""))
        elif isinstance(r, WebSocketRoute):
            yield prefix + r.path, r


def websocket_routes(app: Any) -> list[tuple[str, str, str, str]]:
    """``(path, doc, direction, model path)`` of every WebSocket route of ``app``.

    Raises:
        ValueError: a WebSocket route that :data:`WS_MESSAGES` does not describe.
    """
    out = []
    for path, r in _websocket_routes(app.routes):
        if path not in WS_MESSAGES:
            raise ValueError(f"WebSocket route {path} has no message schema in "
                             "docs/hooks/reference.py WS_MESSAGES")
        direction, model = WS_MESSAGES[path]
        out.append((path, inspect.getdoc(r.endpoint) or "", direction, model))
    return out


def _import(path: str) -> Any:
    module, _, name = path.rpartition(".")
    return getattr(__import__(module, fromlist=[name]), name)


def rest_reference() -> str:
    """The REST routes and WebSocket messages, from the app's OpenAPI spec and schemas."""
    from sloshless.app.main import create_app
    from sloshless.app.settings import Settings

    app = create_app(Settings(viewer=False, token=None))
    spec = app.openapi()
    guarded = {(m, p) for m, p, op in routes(openapi_spec(token="x" * 16)) if op.get("security")}
    schemas: dict[str, dict[str, Any]] = dict(spec.get("components", {}).get("schemas", {}))
    ws = websocket_routes(app)
    for _, _, _, model in ws:
        js = _import(model).model_json_schema(mode="serialization",
                                              ref_template="#/components/schemas/{model}")
        for name, sub in js.pop("$defs", {}).items():
            schemas.setdefault(name, sub)
        schemas.setdefault(_import(model).__name__, js)

    def link(name: str) -> str:
        return f"[{name}](#{anchor('schema', name)})"

    info = spec.get("info", {})
    out = ["# REST and WebSocket reference\n",
           NOTE.format(what="the service's OpenAPI spec and its message models"),
           f"{info.get('title', '')} {info.get('version', '')}. The guide, with errors, the "
           "token and a client: [REST and WebSocket API](../api.md). A running service serves "
           "this spec at `/openapi.json`.\n",
           rst_to_md(info.get("description", "")).strip() + "\n",
           "## Routes\n",
           table(["route", "what"], [
               [f"[{code(f'{m} {p}')}](#{anchor(m, p)})", cell(route_blurb(op))]
               for m, p, op in routes(spec)] + [
               [f"[{code(f'WebSocket {p}')}](#{anchor('ws', p)})",
                cell(first_sentence(rst_to_md(d)))] for p, d, _, _ in ws])]
    for method, path, op in routes(spec):
        out.append(f"### `{method} {path}` {{#{anchor(method, path)}}}\n")
        if op.get("summary") and not _auto_summary(op):
            out.append(f"**{op['summary']}.**\n")
        out.append("Needs the token when the service has one.\n" if (method, path) in guarded
                   else "Needs no token.\n")
        if op.get("description"):
            out.append(rst_to_md(op["description"]).strip() + "\n")
        out += _body_and_responses(op, link)
    out.append("## WebSocket\n")
    for path, doc, direction, model in ws:
        name = _import(model).__name__
        out.append(f"### `WebSocket {path}` {{#{anchor('ws', path)}}}\n")
        out.append(rst_to_md(doc).strip() + "\n")
        out.append(f"Messages ({direction}): {link(name)}.\n")
    out.append("## Schemas\n")
    out.append("Request and response bodies and WebSocket messages. SI units (m, rad, s) except "
               "fields named `*_deg` and `*_ms`; world frame z up; quaternions `[w, x, y, z]`.\n")
    for name in sorted(schemas):
        out.append(schema_section(name, schemas[name], link))
    return "\n".join(out)


# --- pydantic models (settings, scenario files, NMPC config) -----------------------------------


def _models_in(annotation: Any) -> list[type]:
    """The pydantic model classes inside a type (``X | None``, ``list[X]``, ``tuple[X, ...]``)."""
    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def type_name(annotation: Any) -> str:
    """A type annotation as a short name: ``float``, ``"sim" | "rosbridge"``,
    ``[float, float, float]``, ``list[TrackedObstacle]``, ``float | None``."""
    from pydantic import SecretStr

    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is type(None):
        return "null"
    if origin is typing.Annotated:
        return type_name(args[0])
    if origin is typing.Literal:
        return " \\| ".join(json.dumps(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return " \\| ".join(type_name(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list[{type_name(args[0])}]"
        return "[" + ", ".join(type_name(a) for a in args) + "]"
    if origin in (list, set, frozenset):
        return f"list[{type_name(args[0])}]" if args else "list"
    if origin is dict:
        return f"map[{type_name(args[0])}, {type_name(args[1])}]" if args else "map"
    if annotation is SecretStr:
        return "str (secret)"
    if annotation is Any:
        return "any"
    if isinstance(annotation, type):
        return {"PosixPath": "path", "Path": "path"}.get(annotation.__name__, annotation.__name__)
    return str(annotation).replace("typing.", "")


def _constraints(metadata: Iterable[Any]) -> list[str]:
    marks = {"gt": ">", "ge": "≥", "lt": "<", "le": "≤", "min_length": "length ≥",
             "max_length": "length ≤", "pattern": "matches"}
    found = []
    for m in metadata:
        for attr, mark in marks.items():
            v = getattr(m, attr, None)
            if v is not None and not callable(v):
                shown = f"{v:.6g}" if isinstance(v, float) else v
                found.append(f"{mark} {code(v) if attr == 'pattern' else shown}")
    return found


def field_bounds(field: Any) -> str:
    """A pydantic field's range: its own constraints and those of its (optional) type."""
    found = _constraints(field.metadata)
    ann = field.annotation
    arms = typing.get_args(ann) if typing.get_origin(ann) in (typing.Union,
                                                               types.UnionType) else (ann,)
    for arm in arms:
        if typing.get_origin(arm) is typing.Annotated:
            found += _constraints(typing.get_args(arm)[1:])
    return ", ".join(dict.fromkeys(found))


def field_default(field: Any) -> str:
    """A field's default as YAML would write it (``required`` when it has none)."""
    from pydantic import BaseModel
    from pydantic_core import PydanticUndefined

    if field.default_factory is not None:
        value = field.default_factory()
    elif field.default is PydanticUndefined:
        return "required"
    else:
        value = field.default
    if isinstance(value, BaseModel):
        return "see below"
    if hasattr(value, "get_secret_value"):
        return "(secret)"
    if isinstance(value, Path):
        value = str(value)
    if isinstance(value, tuple):
        value = list(value)
    return code(json.dumps(value, default=str))


class ModelDoc:
    """Renders pydantic models as reference sections, each model class once: a later field of
    the same model links to the first section.

    Args:
        env_prefix: the environment variable prefix of a pydantic-settings model (each field
            shows its variable), or None.
        list_roots: models that a file writes as a plain list of another model
            (``Payload`` -> its ``objects``), by class.
        elsewhere: models documented on other pages: class -> link.
        id_prefix: put before every heading id (two models on one page).
    """

    def __init__(self, env_prefix: str | None = None,
                 list_roots: dict[type, str] | None = None,
                 elsewhere: dict[type, str] | None = None, id_prefix: str = "") -> None:
        self.env_prefix = env_prefix
        self.id_prefix = id_prefix
        self.list_roots = list_roots or {}
        self.elsewhere = elsewhere or {}
        self.done: dict[type, str] = {}

    def link(self, model: type, path: str) -> str:
        if model in self.elsewhere:
            return self.elsewhere[model]
        return f"[{model.__name__}](#{self.id(self.done.get(model, path))})"

    def id(self, path: str) -> str:
        """The heading id of the section at ``path``."""
        return anchor(self.id_prefix, path) if self.id_prefix else anchor(path)

    def _item(self, model: type) -> type:
        """The model a field of type ``model`` documents: a list root's item, else itself."""
        if model in self.list_roots:
            (item,) = _models_in(model.model_fields[self.list_roots[model]].annotation)
            return item
        return model

    def render(self, model: type, path: str, title: str | None = None, level: int = 2
               ) -> list[str]:
        """``model``'s section at field path ``path`` (``""``: the root), then the sections of
        the models its fields hold that have none yet."""
        if model in self.list_roots:
            return self.render(self._item(model), f"{path}[]", title, level)
        self.done[model] = path or model.__name__
        heading = title or f"`{path}`"
        out = [f"{'#' * level} {heading} {{#{self.id(self.done[model])}}}\n"]
        doc = model.__dict__.get("__doc__")
        if doc:
            first = inspect.cleandoc(doc).split("\n\n")[0]
            out.append(f"`{model.__name__}`: " + rst_to_md(first) + "\n")
        head = ["field" if self.env_prefix is None else "field, environment variable",
                "type, range", "default", "what"]
        rows, nested = [], []
        for name, f in model.model_fields.items():
            key = f.alias or name
            full = f"{path}.{key}" if path else key
            origins = {typing.get_origin(f.annotation)} | {
                typing.get_origin(a) for a in typing.get_args(f.annotation)}
            is_list = bool(origins & {list, tuple})
            kind = type_name(f.annotation)
            for m in _models_in(f.annotation):
                target = self._item(m)
                sub = f"{full}[]" if is_list or m in self.list_roots else full
                if target not in self.done and target not in self.elsewhere:
                    nested.append((target, sub))
                    self.done[target] = sub
                shown = self.link(target, sub)
                if m in self.list_roots:
                    shown = f"list[{shown}]"
                kind = re.sub(rf"\b{m.__name__}\b", shown, kind)
            what = f.description
            if not what and len(inner := _models_in(f.annotation)) == 1:
                what = first_sentence(inspect.cleandoc(
                    self._item(inner[0]).__dict__.get("__doc__") or ""))
            name_cell = code(full)
            if self.env_prefix is not None and "[]" not in full:
                name_cell += "<br>" + code(self.env_prefix + full.replace(".", "__").upper())
            bounds = field_bounds(f)
            rows.append([name_cell, kind + (f"<br>{cell(bounds)}" if bounds else ""),
                         field_default(f), cell(rst_to_md(what))])
        out.append(table(head, rows))
        for m, sub in nested:
            out += self.render(m, sub, level=min(level + 1, 4))
        return out


def settings_reference() -> str:
    """The deployment settings, from :class:`app.settings.Settings`."""
    from sloshless.app.settings import CONFIG_FILE_ENV, ENV_PREFIX, Settings

    doc = ModelDoc(env_prefix=ENV_PREFIX)
    body = doc.render(Settings, "", title="`Settings`")
    page = ["# Settings reference\n", NOTE.format(what="`app.settings.Settings`"),
            f"The deployment settings of `sloshless serve`: the `serve` command's flags, then "
            f"environment variables (`{ENV_PREFIX}<FIELD>`, nested fields joined by `__`), then "
            f"the YAML file named by `{CONFIG_FILE_ENV}` or `serve --config`. Where they come "
            "from and an example: [settings](../settings.md). A list or a block (`cors_origins`, "
            "`rosbridge.mocap.obstacles`, `arena`) takes JSON in its environment variable.\n",
            *body]
    return "\n".join(page)


def scenario_reference() -> str:
    """The scenario file format, from :class:`sims.scenario.Scenario`."""
    from sloshless.controller.nmpc.config import NmpcConfig
    from sloshless.controller.payload import Payload
    from sloshless.sims.scenario import MAX_SCENARIO_BYTES, Scenario, read_yaml, shipped_scenarios

    doc = ModelDoc(list_roots={Payload: "objects"},
                   elsewhere={NmpcConfig: "[NmpcConfig](nmpc-config.md)"})
    body = doc.render(Scenario, "", title="Scenario file")
    shipped = []
    for path in shipped_scenarios():
        data = read_yaml(path)
        shipped.append([code(path.stem), cell(data.get("description", ""))])
    page = ["# Scenario file reference\n",
            NOTE.format(what="`sims.scenario.Scenario` and the models it holds"),
            "A scenario is a YAML file (at most "
            f"{MAX_SCENARIO_BYTES // 1024} KiB; YAML 1.2 booleans, no aliases, tags or duplicate "
            "keys; unknown keys are errors). The guide, with an example: "
            "[write a scenario](../scenarios.md). Field paths are dotted; `[]` marks a list's "
            "items. A payload file (`--payload FILE`, `PUT /api/payload`) is the list "
            "`payload[]` on its own, or a mapping with `payload:` or `cup:`. "
            "`controller_config` takes the fields of [NmpcConfig](nmpc-config.md) for the "
            "NMPC.\n", *body,
            "## The shipped scenarios {#shipped-scenarios}\n",
            "In `sims/scenarios/`; a name stands for its file wherever a scenario is asked "
            "for.\n", table(["scenario", "description"], shipped)]
    return "\n".join(page)


def nmpc_config_reference() -> str:
    """The NMPC's settings, from :class:`controller.nmpc.config.NmpcConfig`."""
    from sloshless.controller.nmpc.config import NmpcConfig

    doc = ModelDoc()
    body = doc.render(NmpcConfig, "", title="`NmpcConfig`")
    page = ["# NMPC configuration reference\n",
            NOTE.format(what="`controller.nmpc.config.NmpcConfig`"),
            "A scenario's `controller_config` for the NMPC: any of these fields, nested as "
            "below, override the defaults ([scenario file](scenario.md)). SI units unless the "
            "name says otherwise.\n", *body]
    return "\n".join(page)


def trajectory_file_reference() -> str:
    """The trajectory check's file and verdict, from :mod:`controller.trajectory_schema`."""
    from sloshless.controller.cup import CupConfig
    from sloshless.controller.payload import Payload, PayloadObject
    from sloshless.controller.trajectory_schema import CheckResult, TrajectoryCheckRequest

    elsewhere = {PayloadObject: "[PayloadObject](scenario.md#payload)",
                 CupConfig: "[CupConfig](scenario.md#cup)"}
    request = ModelDoc(list_roots={Payload: "objects"}, elsewhere=elsewhere)
    verdict = ModelDoc(id_prefix="verdict")
    page = ["# Trajectory file reference\n",
            NOTE.format(what="`controller.trajectory_schema`"),
            "What `sloshless check-trajectory FILE.json` and `POST /api/trajectories/check` "
            "read, and the verdict they answer. The guide, with an example: "
            "[check a MoveIt trajectory](../trajectory-check.md). A file may also be the "
            "`joint_trajectory` on its own (`joint_names` and `points` at the top level).\n",
            *request.render(TrajectoryCheckRequest, "", title="The file"),
            *verdict.render(CheckResult, "", title="The verdict")]
    return "\n".join(page)


# --- the README as the home page, links out of docs/ -------------------------------------------

LINK = re.compile(r"(!?\[[^\]]*\]\()(\s*<?)([^)\s>]+)")
EXTERNAL = re.compile(r"^[a-z][a-z0-9+.\-]*:|^#", re.IGNORECASE)


def _outside_targets(text: str, page_dir: Path, docs_dir: Path) -> Iterator[tuple[str, Path]]:
    """``(target, path)`` of each relative link in ``text`` to an existing file of the
    repository outside ``docs_dir``."""
    for m in LINK.finditer(text):
        target = m.group(3)
        if EXTERNAL.match(target):
            continue
        dest = (page_dir / target.partition("#")[0]).resolve()
        if (dest.is_file() and dest.is_relative_to(ROOT) and not dest.is_relative_to(docs_dir)):
            yield target, dest


def rewrite_links(text: str, src_uri: str, page_dir: Path, docs_dir: Path) -> str:
    """``text`` with links to repository files outside ``docs/`` pointed at their copies under
    ``repo/``, and links into ``docs/`` (the README's) made relative to the site."""
    here = posixpath.dirname(src_uri)

    def fix(m: re.Match) -> str:
        target = m.group(3)
        if EXTERNAL.match(target):
            return m.group(0)
        path, hash_, frag = target.partition("#")
        dest = (page_dir / path).resolve()
        if dest.is_relative_to(docs_dir):
            site = dest.relative_to(docs_dir).as_posix()
        elif dest.is_file() and dest.is_relative_to(ROOT):
            site = "repo/" + dest.relative_to(ROOT).as_posix()
        else:
            return m.group(0)
        return m.group(1) + m.group(2) + posixpath.relpath(site, here or ".") + hash_ + frag

    return LINK.sub(fix, text)


# --- the MkDocs hook ---------------------------------------------------------------------------

#: The folders that install as ``sloshless.<folder>`` (setup.py).
LAYERS = ("app", "controller", "sims")


def package_view(root: Path, into: Path) -> Path:
    """A directory holding ``sloshless/`` as it installs: its ``__init__.py`` and the layer
    folders (symbolic links into ``root``), for mkdocstrings to read statically (the checkout
    keeps the layers beside ``sloshless/``, not in it); the directory to search."""
    pkg = into / "sloshless"
    pkg.mkdir(parents=True, exist_ok=True)
    for name in ("__init__.py", *LAYERS):
        link, target = pkg / name, (root / "sloshless" / name if name.endswith(".py")
                                    else root / name)
        if not link.is_symlink():
            link.symlink_to(target)
    return into


@event_priority(100)  # before mkdocstrings' own on_config reads its handlers' options
def on_config(config: Any) -> Any:
    """mkdocstrings searches :func:`package_view` first, so ``::: sloshless.sims.x`` finds the
    code of ``sims/x.py``."""
    import tempfile

    view = package_view(ROOT, Path(tempfile.mkdtemp(prefix="sloshless-docs-")))
    handler = config["plugins"]["mkdocstrings"].config["handlers"].setdefault("python", {})
    handler["paths"] = [str(view), *handler.get("paths", [])]
    return config


def on_files(files: Any, config: Any) -> Any:
    """Add the generated pages, the README as ``index.md``, and copies of the repository files
    that pages link to outside ``docs/``."""
    from mkdocs.structure.files import File

    docs_dir = Path(config["docs_dir"]).resolve()
    for src_uri, func in GENERATED.items():
        files.append(File.generated(config, src_uri, content=globals()[func]()))
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    files.append(File.generated(config, "index.md",
                                content=rewrite_links(readme, "index.md", ROOT, docs_dir)))
    sources = [(ROOT, readme)] + [(Path(f.abs_src_path).parent, Path(f.abs_src_path).read_text(
        encoding="utf-8")) for f in files if f.is_documentation_page() and f.abs_src_path]
    copied = set()
    for page_dir, text in sources:
        for _, dest in _outside_targets(text, page_dir, docs_dir):
            uri = "repo/" + dest.relative_to(ROOT).as_posix()
            if uri not in copied:
                copied.add(uri)
                files.append(File.generated(config, uri, abs_src_path=str(dest)))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Point a hand-written page's links out of ``docs/`` at the copies :func:`on_files`
    made."""
    if not page.file.abs_src_path:
        return markdown
    docs_dir = Path(config["docs_dir"]).resolve()
    return rewrite_links(markdown, page.file.src_uri, Path(page.file.abs_src_path).parent,
                         docs_dir)
