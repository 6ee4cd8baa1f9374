"""The project speaks of its software only: no tracked text file refers to issue numbers, ticket
sections, development sessions, acceptance criteria, or the load of the machine a figure was
measured on (a figure states its command, the commit and one hardware line)."""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEXT_SUFFIXES = {".py", ".md", ".yml", ".yaml", ".toml", ".cfg", ".txt", ".json", ".c", ".cff", ".sh", ".ini", ""}
#: what a published library does not say (case-insensitive)
PATTERNS = [
    r"\bissues?\s*#?\s*\d+",  # "issue 12", "issues 3 and 4", "issue #7"
    r"\(issue\b", r"\bissue's\b", r"\bthe issue\b", r"\bthis issue\b",
    r"§\s*\d",  # ticket sections
    r"\bsessions?\b", r"\bacceptance\b",
    r"\bload(ed)? machine\b", r"\bload average\b", r"\bat (a )?load (of )?\d", r"\bshared cores\b", r"\b\d shared cores?\b",
    r"\bmachine(?:'s)? load\b", r"\bticket\b", r"\bmeasured this\b",
]
VOICE = re.compile("|".join(PATTERNS), re.I)
#: files that must name the patterns to test them
EXEMPT = {"tests/test_voice.py"}


def tracked_text_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    files = []
    for f in out:
        p = ROOT / f
        if f in EXEMPT or p.suffix not in TEXT_SUFFIXES or not p.is_file():
            continue
        if p.suffix == "" and p.parent.name != ".ci":
            continue
        files.append(p)
    return files


def hits_in(text: str) -> list[tuple[int, str]]:
    """(line number, line) of every line that speaks of the development instead of the software."""
    return [(i, line.strip()) for i, line in enumerate(text.splitlines(), 1) if VOICE.search(line)]


@pytest.mark.parametrize("line", ["see issue 12", "Acceptance tests of the env", "(issue 4): controllers",
                                  "measured on a loaded machine", "§3 policy files", "re-run this session",
                                  "at a load average of 6-8", "on 2 shared cores"])
def test_the_scanner_catches_development_speech(line):
    assert hits_in(f"x = 1\n# {line}\n") == [(2, f"# {line}")]


@pytest.mark.parametrize("line", ["the tissue of the seat", "a 2-core AMD EPYC", "load='loaded'",
                                  "the loaded vehicle", "issue a warning", "the passive suspension"])
def test_the_scanner_passes_software_speech(line):
    assert hits_in(line) == []


def test_no_tracked_file_speaks_of_the_development():
    files = tracked_text_files()
    assert len(files) > 50
    bad = []
    for p in files:
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        bad += [f"{p.relative_to(ROOT)}:{i}: {line[:120]}" for i, line in hits_in(text)]
    assert not bad, "\n".join(bad[:60]) + (f"\n... {len(bad)} lines in all" if len(bad) > 60 else "")
