"""Episode seeds: a pure function of (task, setting, stream, episode index, base seed), never of a
global RNG, so episode i of a stream is the same for every method and every run (docs/design.md §6)."""

from __future__ import annotations

import hashlib

TUNING_BASE_SEED = 0  # everything is tuned on this base seed only
REPORT_BASE_SEED = 1000  # published tables use this one, which no tuning looked at


def episode_seed(task: str, setting: str, stream: str, index: int, base_seed: int) -> int:
    key = f"{task}|{setting}|{stream}|{index}|{base_seed}".encode()
    return int.from_bytes(hashlib.sha256(key).digest()[:4], "little") & 0x7FFFFFFF
