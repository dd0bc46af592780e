"""A trained baseline's loss curve and one inference call's latency, for results/baselines/ (issue 6).

    python scripts/baseline_report.py --method dp3 --task open_drawer --profile paper

Reads the cached checkpoint (never trains: run ``bench train`` first), copies its loss curve with
the flatness the issue asks for (the mean loss over the last 20 % of training, its first half
against its second), and times ``--queries`` policy calls on one observation of a real episode
(an episode's first ``act``, which always queries the network: ACT one chunk, DP3 FPS and one DDIM
sampling with the configured steps) on one CPU core. Writes
results/baselines/<method>/<task>_report.json with the command and the git revision.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def flatness(curve: list[list[float]]) -> dict:
    """Mean loss over the first and second halves of the last 20 % of the steps, and their ratio."""
    steps = np.array([s for s, _ in curve], float)
    loss = np.array([v for _, v in curve], float)
    tail = steps >= steps[-1] * 0.8
    half = steps[tail][0] + (steps[-1] - steps[tail][0]) / 2
    a, b = loss[tail & (steps < half)].mean(), loss[tail & (steps >= half)].mean()
    return {"last20_first_half": round(float(a), 5), "last20_second_half": round(float(b), 5),
            "ratio": round(float(b / a), 3)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", required=True)
    ap.add_argument("--task", required=True)
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--queries", type=int, default=20)
    ap.add_argument("--out", default=None)
    ap.add_argument("--note", default="", help="how the checkpoint was trained (machine load, resumes)")
    args = ap.parse_args(argv)

    from bench.atomic import write_json_atomic
    from bench.contract import EpisodeContext, checkpoint_dir, get_profile
    from bench.demos import demo_set_id, record_demo_set
    from bench.episode import make_env
    from bench.evaluator import DEMO_SEED
    from bench.observations import make_observer
    from bench.registry import load_method

    try:
        method = load_method(args.method)
        profile = get_profile(args.profile)
        demo_id = demo_set_id(args.task, method.demos.placement, method.demos.n, DEMO_SEED)
    except (KeyError, ValueError) as e:
        print(f"error: {e.args[0] if e.args else e}", file=sys.stderr)
        return 2
    curve_path = checkpoint_dir(method, args.task, demo_id, profile) / "loss_curve.json"
    if not curve_path.exists():
        print(f"error: no trained checkpoint in {curve_path.parent}; run `bench train --method {args.method} "
              f"--task {args.task} --profile {args.profile}` first", file=sys.stderr)
        return 2
    trained = json.loads(curve_path.read_text())
    demos = record_demo_set(args.task, method.demos.n, method.demos.placement, DEMO_SEED)  # cached with the checkpoint
    policy = method.train(demos, args.task, profile)  # loads the checkpoint

    torch.set_num_threads(1)
    env = make_env(args.task, "id", "id")
    seed = 0
    raw, _ = env.reset(seed=seed, options={"episode_index": 0})
    ctx = EpisodeContext(args.task, "id", "id", 0, seed, env)
    obs = make_observer(method.observations)(env, raw)
    times = []
    for _ in range(args.queries + 2):
        policy.reset(ctx)  # an episode's first act always queries the network
        t0 = time.perf_counter()
        policy.act(obs)
        times.append(time.perf_counter() - t0)
    times = np.array(times[2:]) * 1000  # the first calls warm the allocator up
    env.close()

    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    curve = trained["curve"] if isinstance(trained, dict) else trained
    report = {
        "command": "python scripts/baseline_report.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "train_command": f"bench train --method {args.method} --task {args.task} --profile {args.profile}",
        "git_rev": rev, "note": args.note, "load_avg_1min": round(os.getloadavg()[0], 2),
        "method": args.method, "task": args.task, "demo_set": demos.id, "profile": args.profile,
        "checkpoint": {k: v for k, v in trained.items() if k != "curve"} if isinstance(trained, dict) else {},
        "flatness": flatness(curve),
        "latency_ms": {"median": round(float(np.median(times)), 2), "p90": round(float(np.percentile(times, 90)), 2),
                       "queries": int(len(times)), "threads": 1,
                       "what": "an episode's first policy.act (preprocessing included; ACT: one chunk; DP3: FPS + one DDIM sampling)"},
        "config": method.config(),
        "curve": curve,
    }
    out = Path(args.out) if args.out else ROOT / "results" / "baselines" / args.method / f"{args.task}_report.json"
    write_json_atomic(out, report)
    print(json.dumps({k: report[k] for k in ("flatness", "latency_ms")}, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
