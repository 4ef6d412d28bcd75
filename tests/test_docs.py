"""The documentation describes the software as it is: no development diary in tracked files,
a README short enough to be a manual, and commands and paths in it that exist."""

from __future__ import annotations

import glob
import re
import subprocess
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
README = REPO_ROOT / "README.md"
README_MAX_LINES = 250
TEXT_SUFFIXES = (".md", ".py", ".yaml", ".yml", ".sh", ".ipynb", ".toml")
#: Where history belongs.
HISTORY_FILES = {"CHANGELOG.md"}
NARRATION_ALLOWED = HISTORY_FILES

_ORDINAL = (r"first|second|third|fourth|fifth|sixth|seventh|eighth|ninth|tenth|eleventh|"
            r"twelfth|thirteenth|fourteenth|fifteenth|sixteenth|seventeenth|eighteenth|"
            r"nineteenth|twentieth|\d+(?:st|nd|rd|th)")
#: Development narration: numbered stints of work and releases, mentions of the current
#: one, before/after notes (the examples below the patterns show each). Their key words are
#: spelled with a one-letter class here ("sess[i]on") and an escape in the examples
#: ("\u0069"), so that this file, checked like any other, does not read as narration.
NARRATION = [
    re.compile(rf"\b(?:{_ORDINAL})[\s-]+(?:sess[i]on|releas[e]|work per[i]od)s?\b", re.I),
    re.compile(r"\bsess[i]on\s+\d+", re.I),
    # a numbered results folder named in prose; as a path it may stay.
    re.compile(r"(?<![/\w])releas[e]\d+\b(?!/)", re.I),
    re.compile(r"\b(?:this|that|last|previous|next|earlier|later|the)\s+"
               r"(?:sess[i]on|work per[i]od)\b", re.I),
    re.compile(r"\b(?:previous|last|earlier)\s+releas[e]\b", re.I),
    re.compile(r"\bw[a]s:", re.I),
    re.compile(r"\bunt[i]l we f[i]xed\b", re.I),
]

#: Lines in files whose owners rewrite them separately: (path, text on the line). An entry
#: whose line is gone is ignored; remove it then.
PENDING: set[tuple[str, str]] = set()


def _tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=REPO_ROOT, capture_output=True,
                             text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return out.splitlines()


def _tracked_text_files() -> list[str]:
    return [f for f in _tracked_files() if f.endswith(TEXT_SUFFIXES)
            and f not in NARRATION_ALLOWED and (REPO_ROOT / f).is_file()]


def _narration(line: str) -> str | None:
    for pattern in NARRATION:
        m = pattern.search(line)
        if m:
            return m.group(0)
    return None


def test_narration_patterns():
    for text in ("the eleventh sess\u0069on's table", "fourth releas\u0065",
                 "Until the 13th sess\u0069on", "model card, \"Seventh sess\u0069on\"",
                 "measured in sess\u0069on 12", "the releas\u00656 tables", "(w\u0061s: 7 of 27)",
                 "did not fit this sess\u0069on", "unt\u0069l we fixed it"):
        assert _narration(text), text
    for text in ("benchmarks/results/releas\u00656/ holds the tables", "`releas\u00656/`",
                 "@pytest.fixture(scope=\"sess\u0069on\")", "pytest_collection_modifyitems(sess\u0069on,",
                 "a Meshcat sess\u0069on", "it w\u0061s measured", "releas\u0065d checkpoints"):
        assert _narration(text) is None, text


def test_no_development_narration():
    found = []
    for name in _tracked_text_files():
        try:
            text = (REPO_ROOT / name).read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            hit = _narration(line)
            if hit and not any(p == name and s in line for p, s in PENDING):
                found.append(f"{name}:{number}: {hit!r} in {line.strip()[:100]}")
    assert not found, ("describe the software as it is (history goes to CHANGELOG.md):\n"
                       + "\n".join(found))


def test_readme_is_a_short_manual():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


def _code_spans(markdown: str) -> list[str]:
    """Fenced blocks and inline code of a Markdown text."""
    fenced = re.findall(r"^```[^\n]*\n(.*?)^```", markdown, flags=re.M | re.S)
    rest = re.sub(r"^```[^\n]*\n.*?^```", "", markdown, flags=re.M | re.S)
    return fenced + re.findall(r"`([^`\n]+)`", rest)


def _subcommands(parser) -> dict:
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


def test_readme_commands_are_registered():
    from miscgrasp_drake.cli import build_parser

    top = _subcommands(build_parser())
    shown = []
    for span in _code_spans(README.read_text(encoding="utf-8")):
        for m in re.finditer(r"(?:^|[\s/(])miscgrasp[ \t]+([a-z][\w-]*)(?:[ \t]+([a-z][\w-]*))?",
                             span, flags=re.M):
            shown.append((m.group(1), m.group(2)))
    assert shown, "README.md shows no miscgrasp command"
    for command, word in shown:
        assert command in top, f"README.md shows `miscgrasp {command}`, not a subcommand"
        nested = _subcommands(top[command])
        if nested:
            assert word in nested, f"README.md shows `miscgrasp {command} {word}`"


_TOP_LEVEL = ("miscgrasp_drake", "models", "diagrams", "datasets", "notebooks", "tests",
              "benchmarks")


@pytest.mark.parametrize("doc", ["README.md", "models/checkpoints/MODEL_CARD.md",
                                 *sorted(str(p.relative_to(REPO_ROOT)) for p in
                                         (REPO_ROOT / "models/checkpoints/cards").glob("*.md"))])
def test_doc_paths_exist(doc):
    """Repository paths in code spans and relative links of a document exist."""
    path = REPO_ROOT / doc
    text = path.read_text(encoding="utf-8")
    missing = []
    for span in _code_spans(text):
        for token in re.findall(r"[\w./*-]+", span):
            if token.split("/")[0] in _TOP_LEVEL and "/" in token:
                if not glob.glob(str(REPO_ROOT / token.rstrip(".,;:"))):
                    missing.append(token)
    for link in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if "://" not in link and not (path.parent / link).exists():
            missing.append(link)
    assert not missing, f"{doc} names paths that do not exist: {missing}"
