"""A Griffe extension for the Python API page: the docstrings' reStructuredText bits (the code
uses Sphinx roles and double backticks in Google-style docstrings) as Markdown code spans, so
mkdocstrings shows ``:func:`~sims.scenario.load_scenario``` as `load_scenario`, not the raw
role. Loaded by mkdocs.yml (``extensions:`` of the python handler)."""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|obj|exc|const):`(~?)([^`]+)`")
LITERAL = re.compile(r"``([^`]+)``")


def markdown(text: str) -> str:
    """``text`` with Sphinx roles and ````literals```` as Markdown code spans; ``~a.b.C`` keeps
    only ``C``, as Sphinx shows it."""
    text = ROLE.sub(lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`",
                    text)
    return LITERAL.sub(r"`\1`", text)


class SphinxRoles(griffe.Extension):
    """Rewrites every loaded object's docstring with :func:`markdown`."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)
