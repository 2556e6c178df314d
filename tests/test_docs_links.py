"""The README is a front page, and every relative link in it and in docs/ leads to a file.

The docs site's `--strict` build (make docs) checks the pages under docs/ as well, anchors
included, but needs the docs extra and a minute; this test checks the files of every link,
the README's too, in a fraction of a second.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"
README_MAX_LINES = 200

FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)
CODE_SPAN = re.compile(r"`[^`\n]*`")
# [text](target) and ![alt](target), the target up to an optional "title"
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
EXTERNAL = re.compile(r"^[a-z][a-z0-9+.-]*:", re.IGNORECASE)  # http:, https:, mailto:, ...


def relative_links(markdown: str) -> list[str]:
    """The link targets of a Markdown text that are paths, without their #anchors; links in
    code blocks and code spans are not links."""
    text = CODE_SPAN.sub("", FENCE.sub("", markdown))
    targets = []
    for target in LINK.findall(text):
        if EXTERNAL.match(target) or target.startswith("#"):
            continue
        targets.append(target.split("#", 1)[0])
    return targets


def broken_links(page: Path, root: Path = ROOT, docs: Path = DOCS) -> list[str]:
    """Each relative link of `page` that does not lead to a file, with the reason. A page
    under docs/ may link only inside docs/ (the site is built from that folder alone), and
    no page may link outside the repository."""
    problems = []
    for target in relative_links(page.read_text(encoding="utf-8")):
        path = (page.parent / target).resolve()
        if not path.is_relative_to(root):
            problems.append(f"{target}: outside the repository")
        elif page.is_relative_to(docs) and not path.is_relative_to(docs):
            problems.append(f"{target}: outside docs/, which the site cannot link to")
        elif not path.exists():
            problems.append(f"{target}: no such file")
    return problems


def pages() -> list[Path]:
    return [README, *sorted(DOCS.rglob("*.md"))]


def test_readme_is_a_front_page() -> None:
    lines = README.read_text(encoding="utf-8").count("\n")
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines (at most {README_MAX_LINES})"


@pytest.mark.parametrize("page", pages(), ids=lambda page: str(page.relative_to(ROOT)))
def test_every_relative_link_leads_to_a_file(page: Path) -> None:
    assert broken_links(page) == []


def test_the_pages_have_links_to_check() -> None:
    # a parser that found no links would pass every page above
    assert len(relative_links(README.read_text(encoding="utf-8"))) >= 10
    assert any(target.endswith(".png") for page in pages()
               for target in relative_links(page.read_text(encoding="utf-8")))


def test_a_broken_link_is_found(tmp_path: Path) -> None:
    docs = tmp_path / "docs"
    (docs / "figures").mkdir(parents=True)
    (docs / "here.md").write_text("# here\n")
    (docs / "figures" / "plot.png").write_bytes(b"")
    (tmp_path / "setup.py").write_text("")
    page = docs / "page.md"
    page.write_text(
        "[fine](here.md#a-section) ![fine](figures/plot.png) [web](https://example.org)\n"
        "[missing](gone.md) ![missing](figures/gone.png) [up](../setup.py)\n"
        "[away](../../elsewhere/notes.md)\n"
        "`[in code](nowhere.md)`\n\n```\n[in a block](nowhere.md)\n```\n")
    assert broken_links(page, root=tmp_path, docs=docs) == [
        "gone.md: no such file",
        "figures/gone.png: no such file",
        "../setup.py: outside docs/, which the site cannot link to",
        "../../elsewhere/notes.md: outside the repository",
    ]
