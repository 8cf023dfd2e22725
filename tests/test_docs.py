"""The README stays a short front door and the sources speak of why, not of history: the README
fits on a few screens, its quick start is the two blocks that ``nox -s fresh`` runs, and no
"issue N" is left in the code, the config or the docs (history lives in CHANGELOG.md)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
HOOKS = ROOT / "docs" / "hooks.py"
MAX_README_LINES = 150
QUICK_START_BLOCKS = [
    "pip install uv==0.13.15 && uv run --locked slcli run scenario=offset_attachment\n",
    "pip install uv==0.13.15 && uv run --locked --only-group nox nox -s tests\n",
]
#: "issue 17", "Issue 7", "issues 16/17", "issue #3": a reference to the tracker's history, also
#: when a docstring or a comment wraps between the word and the number.
ISSUE_REFERENCE = re.compile(r"\bissues?[\s#]*[0-9]", re.IGNORECASE)
TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".json", ".csv", ".txt", ".toml", ".cfg"}


def _quick_start_blocks(readme: str) -> list[str]:
    """The blocks as tools/fresh.py (``nox -s fresh``) reads and runs them."""
    spec = importlib.util.spec_from_file_location("fresh", ROOT / "tools" / "fresh.py")
    assert spec is not None and spec.loader is not None
    fresh = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fresh)
    blocks: list[str] = fresh.quick_start_blocks(readme)
    return blocks


def test_readme_is_short() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines"


def test_readme_quick_start_is_the_two_blocks_fresh_runs() -> None:
    assert _quick_start_blocks(README.read_text()) == QUICK_START_BLOCKS


def _issue_references(paths: list[Path], root: Path = ROOT) -> list[str]:
    """``file:line: text`` of every line of the text files under ``paths`` naming an issue."""
    found = []
    for path in paths:
        files = sorted(path.rglob("*")) if path.is_dir() else [path]
        for file in files:
            if file.suffix not in TEXT_SUFFIXES or not file.is_file():
                continue
            text = file.read_text(errors="replace")
            lines = text.splitlines()
            for match in ISSUE_REFERENCE.finditer(text):
                number = text.count("\n", 0, match.start()) + 1
                found.append(f"{file.relative_to(root)}:{number}: {lines[number - 1].strip()}")
    return found


#: Everything a reader of the project reads: code, config, docs, tests, tools.
SOURCES = [
    ROOT / name
    for name in ("slcli", "conf", "docs", "tests", "tools", "benchmarks", "hydra_plugins")
] + [README, ROOT / "noxfile.py"]
#: A pointer from a comment or docstring into the docs site, or into a README section.
DOCS_PAGE = re.compile(r"\bdocs/[\w/.-]+?\.md\b")
README_SECTION = re.compile(r'README "([^"]+)"')


def _text_files(paths: list[Path]) -> list[Path]:
    files = []
    for path in paths:
        for file in sorted(path.rglob("*")) if path.is_dir() else [path]:
            if file.suffix in TEXT_SUFFIXES and file.is_file() and file != Path(__file__):
                files.append(file)
    return files


def test_no_issue_numbers_in_code_config_or_docs() -> None:
    """A comment says why, not when: "(issue 17)" means nothing to a reader of the code."""
    found = _issue_references(_text_files(SOURCES))
    assert not found, "\n".join(found)


def test_pointers_into_the_docs_lead_somewhere() -> None:
    """A comment that sends the reader to ``docs/<page>.md`` or to a README section names a page
    that exists and a section heading the README has."""
    headings = {
        line.lstrip("#").strip() for line in README.read_text().splitlines() if line.startswith("#")
    }
    # the reference pages docs/hooks.py generates at build time (its PAGES table)
    generated = set(re.findall(r'^    "([\w/-]+\.md)": \w+,$', HOOKS.read_text(), re.MULTILINE))
    assert generated, "no generated pages found in docs/hooks.py"
    broken = []
    for file in _text_files(SOURCES):
        text = file.read_text(errors="replace")
        for page in DOCS_PAGE.findall(text):
            if not (ROOT / page).is_file() and page.removeprefix("docs/") not in generated:
                broken.append(f"{file.relative_to(ROOT)}: {page}")
        for section in README_SECTION.findall(text):
            if not any(heading.startswith(section) for heading in headings):
                broken.append(f"{file.relative_to(ROOT)}: README {section!r}")
    assert not broken, "\n".join(broken)


def test_the_issue_check_finds_a_reference(tmp_path: Path) -> None:
    """The pattern catches the forms the history used, and not words that merely end in it."""
    (tmp_path / "a.py").write_text("x = 1  # issue 17\ny = 2  # Issues 16/17\nz = 3  # tissue 4\n")
    (tmp_path / "b.yaml").write_text("k: 1  # see issue #3\n")
    (tmp_path / "c.py").write_text(
        '"""A damaged rotor, issue\n    17: the rows."""\n# the tissue\n# 4\n'
    )
    assert _issue_references([tmp_path], root=tmp_path) == [
        "a.py:1: x = 1  # issue 17",
        "a.py:2: y = 2  # Issues 16/17",
        "b.yaml:1: k: 1  # see issue #3",
        'c.py:1: """A damaged rotor, issue',
    ]


def test_readme_links_lead_to_files() -> None:
    """The README is read on the forge, outside the docs site: its relative links name files of
    the tree (the site's strict build checks the docs pages' own links)."""
    targets = re.findall(r"\]\(([^)#\s]+)", README.read_text())
    missing = [t for t in targets if "://" not in t and not (ROOT / t).exists()]
    assert targets and not missing, missing
