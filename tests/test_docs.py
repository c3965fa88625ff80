"""The user's documentation: README size, links that resolve, the API pages the site must have,
and no development history in the text a user reads (the site itself is built by tox -e docs)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
USER_MARKDOWN = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted(DOCS.rglob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _slug(heading: str) -> str:
    """The anchor MkDocs' toc extension and GitHub give a heading (for the headings used here)."""
    text = re.sub(r"[`*]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return re.sub(r"\s+", "-", text)


def _anchors(path: Path) -> set[str]:
    return {_slug(m.group(1)) for m in re.finditer(r"^#+ (.*)$", path.read_text(),
                                                        re.MULTILINE)}


def _relative_links(path: Path):
    in_code = False
    for line in path.read_text().splitlines():
        if line.lstrip().startswith("```"):
            in_code = not in_code
            continue
        if in_code:
            continue
        for m in LINK.finditer(line):
            link = m.group(1)
            if not link.startswith(("http://", "https://", "mailto:")):
                yield link


def test_readme_is_short():
    n = len((ROOT / "README.md").read_text().splitlines())
    assert n <= 150, f"README.md has {n} lines, at most 150 expected"


@pytest.mark.parametrize("path", USER_MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(path):
    bad = []
    for link in _relative_links(path):
        target, _, anchor = link.partition("#")
        file = (path.parent / target).resolve() if target else path
        if not file.exists():
            bad.append(f"{link}: no such file")
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file):
            bad.append(f"{link}: no heading with anchor #{anchor}")
    assert not bad, f"{path.relative_to(ROOT)}: " + "; ".join(bad)


def _text_files():
    for top in ("README.md", "docs", "multipred", "simulation"):
        p = ROOT / top
        files = [p] if p.is_file() else [f for f in p.rglob("*") if f.is_file()]
        for f in files:
            if f.suffix in {".md", ".py", ".log", ".json", ".txt"} and "__pycache__" not in f.parts:
                yield f


def test_no_development_history_in_user_text():
    words = re.compile(r"\bsession\b|\bissue \d+|/root/|REFERENCE\.md", re.IGNORECASE)
    hits = []
    for f in _text_files():
        for i, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
            if words.search(line):
                hits.append(f"{f.relative_to(ROOT)}:{i}")
    assert not hits, "development history or unshipped references in: " + ", ".join(hits[:10])


def test_api_pages_cover_the_main_names():
    mkdocs = (ROOT / "mkdocs.yml").read_text()
    for page in re.findall(r"^\s*- (?:[^:\n]+: )?(\S+\.md)$", mkdocs, re.MULTILINE):
        assert (DOCS / page).exists(), f"mkdocs.yml lists {page}, which does not exist in docs/"
    api = "\n".join(p.read_text() for p in (DOCS / "api").glob("*.md"))
    directives = set(re.findall(r"^::: (\S+)$", api, re.MULTILINE))
    for name in ("multipred.pcn.model.MultiPredNet", "multipred.online", "multipred.runtime",
                 "simulation.suites.generate_suite", "multipred.data"):
        assert name in directives, f"no API page renders {name}"
    import multipred.data
    from multipred.online import OnlineLocaliser
    from multipred.runtime import load

    assert "Dataset" in multipred.data.__all__
    assert OnlineLocaliser.__doc__ and load.__doc__ and multipred.data.Dataset.__doc__
