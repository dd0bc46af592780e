"""Time the wrist capture and the labelled wrist cloud of one checkout (an A/B of capture code).

    .venv/bin/python scripts/capture_ab.py /path/to/checkout_a
    .venv/bin/python scripts/capture_ab.py /path/to/checkout_b      # alternate them, idle machine

Imports ``tasks`` and ``bench`` from the given checkout (``git worktree add /tmp/a <rev>``), resets
pnp_box at seed 0 and prints the best of 3 means over 40 calls of ``tasks.perception.capture`` (the
render, the download and the back-projection) and of the ``wrist_cloud`` observation (that plus a
label per point, T^ee_c and the grasp check). This machine's timings drift by ±25 % between runs
minutes apart, so alternate the checkouts and compare bests.
"""

import sys
import time

root = sys.argv[1] if len(sys.argv) > 1 else "."
sys.path.insert(0, root)

from bench.cli import _quiet_maniskill  # noqa: E402

_quiet_maniskill()
import gymnasium as gym  # noqa: E402

import tasks  # noqa: E402
from bench.observations import observe_wrist_cloud  # noqa: E402
from tasks.perception import WRIST, capture  # noqa: E402


def mean_ms(fn, n: int = 40) -> float:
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
print(f"{root}: capture {c:.1f} ms, labelled wrist cloud {w:.1f} ms (best of 3 means over 40 calls)")
