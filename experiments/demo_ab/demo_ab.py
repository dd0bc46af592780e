"""Whole-demo A/B of recording code: the same demos recorded by two checkouts, alternated, on one host.

    git worktree add /tmp/old 6edd04c
    .venv/bin/python experiments/demo_ab/demo_ab.py /tmp/old . --task multi_pnp_box --n 3 --rounds 2

Each round records ``--n`` ID demos (``bench demos ... --workers 1``) with each checkout in turn,
in a fresh child process under cProfile, into its own temporary cache (the robot asset copied from
this one, so no run pays for building it). Prints per run the recording time a demo (from the demo
set's summary line) and where it goes: the renders (``take_picture`` + ``get_picture``), the wrist
and global clouds, the env step and the expert (cumulative seconds, so they overlap: the global view
includes the global camera's render). The machine's timings drift between runs minutes
apart, which is why the checkouts alternate: compare them round by round, not with a time from
another day or host. experiments/capture_ab/ is the same idea for one capture call. The child runs
in the checkout's directory, which comes first on its import path (before the installed editable
project), so it imports that checkout's ``bench`` and ``tasks``.
"""

from __future__ import annotations

import argparse
import os
import pstats
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

# Where a demo's time goes: (label, function-name suffix of the profile's entry), cumulative seconds.
PARTS = (("render", "render.take_picture>"), ("render", "render.get_picture>"),
         ("wrist cloud", ":wrist_cloud"), ("global view", ":global_view"),
         ("env step", "sapien_env.py:_step_action"), ("success checks", "sapien_env.py:get_info"),
         ("expert", "expert.py:act"), ("h5 write", ":_write_sid_group"))

CHILD = """
import cProfile, sys
import bench
assert bench.__file__.startswith(sys.argv[1]), f"imported {bench.__file__}, not the checkout's"
from bench.cli import main
cProfile.run("main(['demos', '--task', sys.argv[3], '--n', sys.argv[4], '--placement', 'id', '--workers', '1'])", sys.argv[2])
"""


def breakdown(prof: Path, n: int) -> dict[str, float]:
    """Seconds a demo in each of ``PARTS`` (cumulative time of the matching profile entries / n)."""
    stats = pstats.Stats(str(prof)).stats
    out: dict[str, float] = {}
    for label, suffix in PARTS:
        for (fn, _ln, name), (_cc, _nc, _tt, ct, _callers) in stats.items():
            key = name if fn == "~" else f"{Path(fn).name}:{name}"
            if key.endswith(suffix):
                out[label] = out.get(label, 0.0) + ct / n
    return out


def run_once(checkout: Path, task: str, n: int, work: Path, tag: str) -> tuple[float, dict[str, float]]:
    from bench.contract import cache_dir

    cache = work / f"cache_{tag}"
    shutil.rmtree(cache, ignore_errors=True)
    shutil.copytree(cache_dir() / "assets", cache / "assets")
    prof = work / f"{tag}.prof"
    env = dict(os.environ, SID_BENCH_CACHE=str(cache))
    res = subprocess.run([sys.executable, "-c", CHILD, str(checkout), str(prof), task, str(n)], cwd=checkout,
                         env=env, capture_output=True, text=True)
    if res.returncode:
        raise SystemExit(f"demo_ab: {checkout} failed: {res.stderr.strip().splitlines()[-1:]}")
    m = re.search(r"recorded in ([0-9.]+)s", res.stdout + res.stderr)
    if not m:
        raise SystemExit(f"demo_ab: no 'recorded in' line from {checkout}")
    shutil.rmtree(cache, ignore_errors=True)
    return float(m.group(1)) / n, breakdown(prof, n)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkouts", nargs=2, type=Path, help="checkout A and checkout B (repository roots)")
    ap.add_argument("--task", default="multi_pnp_box")
    ap.add_argument("--n", type=int, default=3, help="demos a run")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    checkouts = [c.resolve() for c in args.checkouts]
    for c in checkouts:
        if not (c / "bench" / "demos.py").exists():
            raise SystemExit(f"demo_ab: {c} is not a checkout of this project")
    revs = [subprocess.run(["git", "-C", str(c), "rev-parse", "--short", "HEAD"], capture_output=True,
                           text=True).stdout.strip() for c in checkouts]
    with tempfile.TemporaryDirectory(prefix="demo_ab_") as tmp:
        for r in range(args.rounds):
            for i, (c, rev) in enumerate(zip(checkouts, revs, strict=True)):
                per_demo, parts = run_once(c, args.task, args.n, Path(tmp), f"r{r}_{i}")
                detail = ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
                print(f"round {r} {'AB'[i]} {rev}: {per_demo:.2f} s a demo under cProfile ({detail})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
