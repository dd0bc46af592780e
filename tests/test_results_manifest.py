"""results/ is generated output only: every file there is named by a row of results/MANIFEST.md
(the command that produces it), and no code lives there."""

import fnmatch
import re
from pathlib import Path

RESULTS = Path(__file__).resolve().parents[1] / "results"


def manifest_patterns(text: str) -> list[str]:
    """The path patterns of the manifest's table: the backticked globs of each row's first column."""
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    return [p for row in rows for p in re.findall(r"`([^`]+)`", row.split("|")[1])]


def unexplained(files: list[str], patterns: list[str]) -> list[str]:
    return [f for f in files if not any(fnmatch.fnmatch(f, p) for p in patterns)]


def test_the_manifest_reader_matches_and_misses():
    pats = manifest_patterns("| files | what |\n|---|---|\n| `tables/*.md`, `tables/*.csv` | t | `bench tables` |\n")
    assert pats == ["tables/*.md", "tables/*.csv"]
    assert unexplained(["tables/a.md", "tables/b.tex", "x.py"], pats) == ["tables/b.tex", "x.py"]


def test_every_results_file_is_in_the_manifest():
    patterns = manifest_patterns((RESULTS / "MANIFEST.md").read_text())
    files = [p.relative_to(RESULTS).as_posix() for p in RESULTS.rglob("*") if p.is_file() and p.name != "MANIFEST.md"]
    assert files and not unexplained(files, patterns), unexplained(files, patterns)
    assert not [f for f in files if f.endswith(".py")]
