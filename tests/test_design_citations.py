"""Every citation of the design resolves to a section of docs/design.md, and nothing cites
notes outside the repository.

Code and docs cite a section of the design by its anchor: ``docs/design.md#call-stack`` in
Python files, a relative Markdown link (``design.md#call-stack``, ``../docs/design.md#...``)
in Markdown. The anchors are the ``<a id="..."></a>`` lines of docs/design.md, each on the
line before its heading (GitHub and mkdocs both render them). The files scanned are the
checkout's tracked .py and .md files (``git ls-files``; a walk that skips virtualenvs and
build folders where git is not available).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "design.md"
"""The design page, docs/design.md."""
SELF = Path(__file__).resolve()

ANCHOR = re.compile(r'^<a id="([^"]*)"></a>$')
KEBAB = re.compile(r"[a-z0-9]+(?:-[a-z0-9]+)*")
CITATION = re.compile(r"((?:[\w.-]+/)*)design\.md#([\w-]*)")
"""A cited path ending in design.md (group 1: the folders before it) and its anchor."""
MARKDOWN_LINK = re.compile(r"\]\(((?:[\w.-]+/)*)design\.md#[\w-]*\)")
"""A Markdown link to the design (group 1: the folders of its target)."""
LOCAL_LINK = re.compile(r"\]\(#([^)\s]*)\)")
"""A Markdown link to an anchor of the same page."""
OLD_CITATION = re.compile(r"\bDESI[G]N\b")
"""The notes' old section numbers (the word in capitals, then "2.3") and their file name
(the pattern is spelled so that a search for the word does not find this file)."""
OUTSIDE = re.compile(r"\.\./shared|shared/(?:DESI[G]N|STYLE|paper)")
"""The developers' reference notes, which live outside the repository."""
SKIPPED_FOLDERS = {".git", ".venv", "venv", "build", "dist", "node_modules", "site",
                   ".cache", ".pytest_cache", ".mypy_cache", ".ruff_cache"}


def tracked_files() -> list[Path]:
    """The checkout's .py and .md files (this test itself left out: it spells the patterns)."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z", "--", "*.py", "*.md"], cwd=ROOT,
                                capture_output=True, check=True).stdout
        paths = [ROOT / name for name in listed.decode().split("\0") if name]
    except (OSError, subprocess.CalledProcessError):
        paths = [path for path in ROOT.rglob("*") if path.suffix in (".py", ".md")
                 and not SKIPPED_FOLDERS & set(path.relative_to(ROOT).parts)
                 and not any(part.endswith(".egg-info") for part in path.parts)]
    return sorted(path for path in paths if path.is_file() and path.resolve() != SELF)


def defined_anchors(text: str) -> tuple[set[str], list[str]]:
    """The anchors a design page defines, and what is wrong with their form."""
    anchors: set[str] = set()
    problems: list[str] = []
    lines = text.splitlines()
    for number, line in enumerate(lines, start=1):
        match = ANCHOR.match(line)
        if match is None:
            continue
        name = match.group(1)
        if not KEBAB.fullmatch(name):
            problems.append(f"design.md:{number}: anchor {name!r} is not a kebab-case name")
        if name in anchors:
            problems.append(f"design.md:{number}: anchor {name!r} is defined twice")
        following = lines[number] if number < len(lines) else ""
        if not following.startswith("#"):
            problems.append(f"design.md:{number}: anchor {name!r} is not on the line before "
                            f"a heading")
        anchors.add(name)
    return anchors, problems


def citation_problems(relative: str, text: str, anchors: set[str],
                      design: Path = PAGE, root: Path = ROOT) -> list[str]:
    """What is wrong with the design citations in one file's ``text`` (``relative``: its path
    from the root)."""
    problems = []
    is_python = relative.endswith(".py")
    for number, line in enumerate(text.splitlines(), start=1):
        where = f"{relative}:{number}"
        for match in CITATION.finditer(line):
            folders, anchor = match.groups()
            if anchor not in anchors:
                problems.append(f"{where}: cites design.md#{anchor}, which docs/design.md "
                                f"does not define")
            if is_python and folders != "docs/":
                problems.append(f"{where}: cite the design as docs/design.md#{anchor}")
        if not is_python:
            for match in MARKDOWN_LINK.finditer(line):
                folders = match.group(1)
                target = (root / relative).parent.joinpath(folders, "design.md").resolve()
                if target != design:
                    problems.append(f"{where}: the link to {folders}design.md does not lead "
                                    f"to docs/design.md from this file")
        if (root / relative).resolve() == design:
            for match in LOCAL_LINK.finditer(line):
                if match.group(1) not in anchors:
                    problems.append(f"{where}: links to #{match.group(1)}, which this page "
                                    f"does not define")
        if OLD_CITATION.search(line):
            problems.append(f"{where}: an old citation of the notes: {line.strip()[:80]}")
        if OUTSIDE.search(line):
            problems.append(f"{where}: refers to notes outside the repository: "
                            f"{line.strip()[:80]}")
    return problems


def test_design_defines_its_anchors_in_one_form() -> None:
    anchors, problems = defined_anchors(PAGE.read_text(encoding="utf-8"))
    assert not problems, "\n".join(problems)
    assert {"call-stack", "model-updates", "lspi", "wire-protocols"} <= anchors


def test_every_design_citation_resolves() -> None:
    anchors, _ = defined_anchors(PAGE.read_text(encoding="utf-8"))
    files = tracked_files()
    assert ROOT / "tactile_rl" / "markov_model.py" in files  # the scan sees the code
    problems = []
    cited = 0
    for path in files:
        text = path.read_text(encoding="utf-8")
        cited += len(CITATION.findall(text))
        problems += citation_problems(path.relative_to(ROOT).as_posix(), text, anchors)
    assert not problems, f"{len(problems)} problems:\n" + "\n".join(problems)
    assert cited >= 90  # the code and docs cite the design about a hundred times


def test_the_checks_catch_what_they_are_for() -> None:
    anchors = {"call-stack", "lspi"}
    assert citation_problems("tactile_rl/x.py", "# rules (docs/design.md#call-stack)",
                             anchors) == []
    assert citation_problems("docs/x.md", "[design](design.md#lspi)", anchors) == []
    assert citation_problems("checkpoints/README.md", "[d](../docs/design.md#lspi)",
                             anchors) == []
    broken = {
        "tactile_rl/x.py": "# rules (docs/design.md#call-stak)",  # no such anchor
        "envs/x.py": "# rules (design.md#call-stack)",  # not the code's form
        "docs/y.md": "[design](docs/design.md#lspi)",  # a path that leads nowhere
        "trainers/z.py": "# the call stack (DESI" "GN 2.1)",  # an old citation
        "docs/z.md": "see ../shar" "ed/README.md",  # outside the repository
        "tests/z.py": "# from the paper in shar" "ed/paper/",
    }
    for relative, text in broken.items():
        assert citation_problems(relative, text, anchors), (relative, text)
    _, problems = defined_anchors('<a id="Call_Stack"></a>\n## Call stack\n'
                                  '<a id="lspi"></a>\ntext, not a heading\n')
    assert len(problems) == 2
