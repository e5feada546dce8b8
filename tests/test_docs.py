"""The README and the docs pages: the README stays short, and every relative link in them (and
every ``#anchor`` into a Markdown page) points at something that exists. No network.

The reference pages that the site's build generates (``docs/hooks/reference.py``, ``GENERATED``)
are not files: a link to one counts as resolved here, and the site's strict build
(tests/test_docs_site.py) checks its anchors."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
README_MAX_LINES = 200

#: ``[text](target)`` and ``![alt](target)``; the target up to the first space or ``)``.
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^\s*(```|~~~)")
EXTERNAL = re.compile(r"^[a-z][a-z0-9+.\-]*:", re.IGNORECASE)  # http:, https:, mailto:, ...
HOOK = ROOT / "docs" / "hooks" / "reference.py"


def generated_pages() -> set[Path]:
    """The pages the site's build generates, as paths under docs/ (read from the hook's
    ``GENERATED`` without importing it: that would import the whole service)."""
    for node in ast.parse(HOOK.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", "") == "GENERATED":
            return {(ROOT / "docs" / uri).resolve() for uri in ast.literal_eval(node.value)}
    raise AssertionError(f"no GENERATED in {HOOK}")


def doc_pages() -> list[Path]:
    """README.md and every Markdown page under docs/."""
    return [README, *sorted((ROOT / "docs").rglob("*.md"))]


def prose(text: str) -> str:
    """``text`` without its fenced code blocks and inline code spans (links in code are code)."""
    lines, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            lines.append(re.sub(r"`[^`]*`", "", line))
    return "\n".join(lines)


def links(page: Path) -> list[str]:
    """The link targets in ``page``'s prose."""
    return LINK.findall(prose(page.read_text(encoding="utf-8")))


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    """The heading anchors of a Markdown page."""
    found = set()
    for line in prose(page.read_text(encoding="utf-8")).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            found.add(slug(m.group(1)))
    return found


def shown(path: Path) -> str:
    """``path`` relative to the repository where it lies inside it."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def broken_links(page: Path) -> list[str]:
    """``page``'s relative links that do not resolve, each as ``target: why``."""
    bad, generated = [], generated_pages()
    for target in links(page):
        if EXTERNAL.match(target):
            continue
        path_part, _, fragment = target.partition("#")
        dest = (page.parent / path_part).resolve() if path_part else page
        if dest in generated:
            continue
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif fragment and dest.suffix == ".md" and fragment not in anchors(dest):
            bad.append(f"{target}: no heading #{fragment} in {shown(dest)}")
    return bad


def test_the_readme_is_short():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES})"


@pytest.mark.parametrize("page", doc_pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page: Path):
    assert broken_links(page) == []


def test_the_readme_links_into_the_docs():
    targets = {t.partition("#")[0] for t in links(README)}
    pages = {str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md")}
    assert pages <= targets, f"docs pages the README does not link: {sorted(pages - targets)}"


def test_the_link_check_finds_broken_links(tmp_path: Path):
    (tmp_path / "other.md").write_text("# A heading\n\ntext\n", encoding="utf-8")
    page = tmp_path / "page.md"
    page.write_text(
        "[ok](other.md) [ok too](other.md#a-heading) [web](https://example.org/x)\n"
        "[gone](missing.md) [no anchor](other.md#nowhere) ![img](pics/none.png)\n"
        f"[generated]({ROOT / 'docs' / 'reference' / 'cli.md'}#anything)\n"
        "```\n[in code](also-missing.md)\n```\n`[inline](inline-missing.md)`\n",
        encoding="utf-8")
    assert broken_links(page) == [
        "missing.md: no such file",
        f"other.md#nowhere: no heading #nowhere in {(tmp_path / 'other.md').resolve()}",
        "pics/none.png: no such file",
    ]
