"""Time the wrist capture and the labelled wrist cloud of one checkout (an A/B of capture code).

    .venv/bin/python experiments/capture_ab/capture_ab.py /path/to/checkout_a
    .venv/bin/python experiments/capture_ab/capture_ab.py /path/to/checkout_b      # alternate them, idle machine

Runs a child Python in the given checkout (``git worktree add /tmp/a <rev>``), so that its ``tasks``
and ``bench`` are imported (the child's working directory comes first on its import path, before the
installed editable project), resets pnp_box at seed 0 and prints the best of 3 means over 40 calls of
``tasks.perception.capture`` (the render, the download and the back-projection) and of the
``wrist_cloud`` observation (that plus a label per point, T^ee_c and the grasp check). This machine's
timings drift by ±25 % between runs minutes apart, so alternate the checkouts and compare bests.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

# Runs inside the checkout, with its own logging setup: an older checkout may have no bench.log.
CHILD = """
import os, time
import bench
assert bench.__file__.startswith(os.getcwd()), f"imported {bench.__file__}, not the checkout's"
os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
import logging, warnings
warnings.filterwarnings("ignore")
logging.getLogger("mani_skill").setLevel(logging.ERROR)
import gymnasium as gym
import tasks
from bench.observations import observe_wrist_cloud
from tasks.perception import WRIST, capture


def mean_ms(fn, n=40):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return 1000 * (time.perf_counter() - t0) / n


env = gym.make(tasks.get_task("pnp_box").env_id)
env.reset(seed=0)
for _ in range(5):
    observe_wrist_cloud(env, None)
c = min(mean_ms(lambda: capture(env, WRIST, rgb=True)) for _ in range(3))
w = min(mean_ms(lambda: observe_wrist_cloud(env, None)) for _ in range(3))
print(f"{os.getcwd()}: capture {c:.1f} ms, labelled wrist cloud {w:.1f} ms (best of 3 means over 40 calls)")
"""


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    root = Path(args[0] if args else ".").resolve()
    if not (root / "tasks" / "perception.py").exists():
        print(f"capture_ab: {root} is not a checkout of this project", file=sys.stderr)
        return 2
    return subprocess.run([sys.executable, "-c", CHILD], cwd=root).returncode


if __name__ == "__main__":
    raise SystemExit(main())
