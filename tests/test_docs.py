"""The README and docs/: the README stays short, its commands are the ones CI runs, and every relative link resolves."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
PAGES = [README, *sorted((REPO / "docs").glob("*.md"))]
README_MAX_BYTES = 12_000

FENCE = re.compile(r"^```.*?^```[ \t]*$", re.S | re.M)
LINK = re.compile(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")  # [text](target) and ![alt](target)
EXTERNAL = ("http://", "https://", "mailto:")


def relative_links(text: str) -> list[str]:
    """Link targets of a Markdown text outside fenced code, without external links, pure anchors or #fragments."""
    targets = []
    for target in LINK.findall(FENCE.sub("", text)):
        if target.startswith(EXTERNAL) or target.startswith("#"):
            continue
        targets.append(target.split("#", 1)[0])
    return targets


def first_code_block_commands() -> list[str]:
    """The non-comment, non-empty lines of the README's first fenced code block."""
    match = FENCE.search(README.read_text(encoding="utf-8"))
    assert match is not None, "README.md has no fenced code block"
    lines = match.group(0).splitlines()[1:-1]
    return [line.strip() for line in lines if line.strip() and not line.strip().startswith("#")]


def test_readme_is_at_most_12_kb():
    size = len(README.read_bytes())
    assert size <= README_MAX_BYTES, f"README.md is {size} bytes, over {README_MAX_BYTES}; move detail to docs/"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(page: Path):
    links = relative_links(page.read_text(encoding="utf-8"))
    missing = [t for t in links if not (page.parent / t).exists()]
    assert not missing, f"{page.relative_to(REPO)}: links to missing files {missing}"


def test_link_parser_finds_relative_links_and_skips_the_rest():
    text = ("[a](docs/a.md#x) ![f](../report/f.png) [w](https://e.org/x) [m](mailto:a@b) [s](#here)\n"
            "```\n[c](in_code.md)\n```\n")
    assert relative_links(text) == ["docs/a.md", "../report/f.png"]


def test_readme_opens_with_the_main_and_test_commands():
    commands = first_code_block_commands()
    assert len(commands) == 2, f"expected two commands in README's first code block, got {commands}"
    assert any("python train/babble.py" in c for c in commands), commands
    assert any("python -m pytest" in c for c in commands), commands


def test_readme_test_command_is_the_one_ci_runs():
    test_line = next(c for c in first_code_block_commands() if "python -m pytest" in c)
    test_command = test_line.split("&&")[-1].strip()
    assert shlex.split(test_command)[:3] == ["python", "-m", "pytest"], test_command
    ci_lines = [line.strip() for line in (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()]
    assert test_command in ci_lines, f".ci/run does not run the README's test command {test_command!r}"
