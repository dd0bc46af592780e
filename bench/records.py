"""Per-episode records (docs/design.md §10): one JSON line per finished episode, appended with a single
``write`` and fsync'd, so a killed run loses at most the episode in flight. A torn last line (a
kill mid-write, a full disk) is skipped and reported by the reader, and sealed with a newline
before the next append so it never swallows the next record.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from bench.scoring import normalise

KEY_FIELDS = ("method", "task", "setting", "stream", "trial", "seed", "method_hash", "env_hash", "demo_set")
RECORDS_NAME = "episodes.jsonl"


def record_key(rec: dict) -> tuple:
    return tuple(rec[k] for k in KEY_FIELDS)


@dataclass
class ReadResult:
    records: list[dict] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)  # "FILE:LINE: why", one per skipped line


def read_records(path: str | Path) -> ReadResult:
    """All complete records of one file, scored by one rule (``bench.scoring.normalise``); torn or
    corrupt lines are skipped and listed."""
    path = Path(path)
    out = ReadResult()
    if not path.exists():
        return out
    with open(path, "rb") as f:
        data = f.read()
    lines = data.split(b"\n")
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        last = i == len(lines)  # no newline after it: the write did not finish
        try:
            rec = json.loads(line)
            if not isinstance(rec, dict) or any(k not in rec for k in KEY_FIELDS):
                raise ValueError("not a record")
        except ValueError:
            why = "truncated last line (a run was killed mid-write)" if last else "corrupt line"
            out.problems.append(f"{path}:{i}: {why}; skipped")
            continue
        out.records.append(normalise(rec))
    return out


def read_all(results_dir: str | Path) -> ReadResult:
    """Every record of ``results_dir``'s runs (``runs/<cell>/episodes.jsonl``, as the evaluator
    writes them), with the problems found. Not recursive: a results dir nested inside (an
    experiment's ``--results results/exp``) keeps its records out of this one's tables."""
    out = ReadResult()
    for p in sorted(Path(results_dir).glob(f"runs/*/{RECORDS_NAME}")):
        r = read_records(p)
        out.records += r.records
        out.problems += r.problems
    return out


CELL_FIELDS = ("method", "task", "setting", "stream")
GROUP_FIELDS = ("method_hash", "env_hash", "demo_set", "profile")  # one config: never merged with another


def frame(source: str | Path | Iterable[dict]) -> pd.DataFrame:
    """One row per episode: every record of a results directory (``runs/*/episodes.jsonl``) or of an
    iterable of records, with the record's fields as columns (lists and dicts stay Python objects).
    The tables, claims and comparisons are built from it."""
    records = read_all(source).records if isinstance(source, str | Path) else list(source)
    df = pd.DataFrame.from_records(records)
    if df.empty:
        df = pd.DataFrame(columns=[*KEY_FIELDS, "base_seed", "profile", "success", "finished_utc"])
    return df


class RecordWriter:
    """Appends records to one file; safe against kills between and during appends."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        size = os.fstat(self.fd).st_size
        if size:
            with open(self.path, "rb") as f:
                f.seek(size - 1)
                if f.read(1) != b"\n":
                    self._write(b"\n")  # seal a torn line left by a killed writer

    def _write(self, data: bytes) -> None:
        n = os.write(self.fd, data)
        if n != len(data):
            raise OSError(f"short write to {self.path} ({n} of {len(data)} bytes)")
        os.fsync(self.fd)

    def append(self, rec: dict) -> None:
        missing = [k for k in KEY_FIELDS if k not in rec]
        if missing:
            raise ValueError(f"record lacks key fields {missing}")
        self._write((json.dumps(rec, sort_keys=True, default=_jsonable) + "\n").encode())

    def close(self) -> None:
        os.close(self.fd)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def final_state_successes(records: list[dict]) -> int | None:
    """How many of ``records`` reached the task's final state in any stage order
    (``bench.episode.EpisodeResult.final_state_step``); None when one predates that field."""
    if any("final_state_success" not in r for r in records):
        return None
    return sum(bool(r["final_state_success"]) for r in records)


def done_keys(records: Iterable[dict]) -> set[tuple]:
    return {record_key(r) for r in records}


def _jsonable(x):
    import numpy as np

    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)
