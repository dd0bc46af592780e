"""``bench``: the command line of the benchmark.

    bench list tasks|settings|methods
    bench run --task pnp_box --setting dynamic --method expert --trials 20 --seed 0 [--json] [--video DIR]
    bench perf [--task T]

Bad input (unknown task, setting, method or stream; a missing renderer) prints one line and exits 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

EXIT_USAGE = 2


class UsageError(Exception):
    pass


def _quiet_maniskill() -> None:
    os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
    import logging
    import warnings

    warnings.filterwarnings("ignore")
    logging.getLogger("mani_skill").setLevel(logging.ERROR)


def cmd_list(args) -> int:
    import tasks
    from bench.methods import BUILTIN_METHODS
    from tasks.settings import SETTINGS

    if args.what == "tasks":
        for tid, info in tasks.TASKS.items():
            env = info.env_cls
            stages = " -> ".join(f"({s.object_key}, {s.task_key})" for s in env.stages)
            print(f"{tid:16s} {info.env_id:22s} max_steps={env.max_steps:<4d} {stages}")
    elif args.what == "settings":
        for s in SETTINGS.values():
            print(f"{s.name:8s} streams={','.join('@' + k for k in s.streams):18s} {s.description}")
    else:
        for m in BUILTIN_METHODS.values():
            print(f"{m.name:24s} {'[privileged] ' if m.privileged else ''}{m.description}")
    return 0


def cmd_run(args) -> int:
    import tasks
    from bench.episode import EpisodeContext, make_env, run_episode
    from bench.methods import get_method
    from bench.renderer_check import RendererUnavailable, check_renderer
    from bench.seeding import episode_seed
    from tasks.settings import get_setting

    try:
        tasks.get_task(args.task)
        setting = get_setting(args.setting)
        methods = [get_method(m) for m in (args.method or ["expert"])]
    except KeyError as e:
        raise UsageError(str(e.args[0])) from None
    if args.trials < 1:
        raise UsageError("--trials must be ≥ 1")
    streams = [args.stream] if args.stream else list(setting.streams)
    for st in streams:
        if st not in setting.streams:
            raise UsageError(f"setting {args.setting!r} has streams {', '.join('@' + k for k in setting.streams)}, not @{st}")
    try:
        check_renderer()
    except RendererUnavailable as e:
        raise UsageError(str(e)) from None
    summaries = []
    for method in methods:
        for stream in streams:
            env = make_env(args.task, args.setting, stream, render_mode="rgb_array" if args.video else None)
            results = []
            t0 = time.time()
            for i in range(args.trials):
                seed = episode_seed(args.task, args.setting, stream, i, args.seed)
                ctx = EpisodeContext(args.task, args.setting, stream, i, seed, env)
                video = os.path.join(args.video, f"{method.name}_{args.task}_{args.setting}@{stream}_{i:03d}.mp4") if args.video else None
                r = run_episode(env, method.make_policy(args.task), ctx, max_steps=args.max_steps, video_path=video)
                results.append(r)
                if not args.json:
                    ok = sum(x.success for x in results)
                    print(f"\r[{method.name} {args.task} {args.setting}@{stream}] {i + 1}/{args.trials} "
                          f"success {ok}/{i + 1}", end="" if i + 1 < args.trials else "\n", file=sys.stderr, flush=True)
            env.close()
            summaries.append(_summary(method.name, args, stream, results, time.time() - t0))
    if args.json:
        print(json.dumps(summaries[0] if len(summaries) == 1 else summaries))
    else:
        for s in summaries:
            _print_summary(s)
    return 0


def _summary(method: str, args, stream: str, results, wall: float) -> dict:
    n = len(results)
    k = len(results[0].stage_success)
    fails: dict[str, int] = {}
    for r in results:
        if r.failure_reason:
            reason = r.failure_reason.split(":")[0]
            fails[reason] = fails.get(reason, 0) + 1
    fired = [r.disturbance["fired"] for r in results if r.disturbance]
    return {
        "method": method, "task": args.task, "setting": args.setting, "stream": stream, "base_seed": args.seed,
        "trials": n, "success_rate": sum(r.success for r in results) / n,
        "successes": sum(r.success for r in results),
        "stage_success": [sum(r.stage_success[j] for r in results) / n for j in range(k)],
        "average_length": sum(r.average_length for r in results) / n,
        "mean_steps": sum(r.steps for r in results) / n,
        "median_steps": sorted(r.steps for r in results)[n // 2],
        "ik_failures": sum(r.ik_failures for r in results),
        "failures": fails,
        "disturbance_fired": (sum(fired) / len(fired)) if fired else None,
        "wall_s": round(wall, 1),
        "episodes": [{"index": r.index, "seed": r.seed, "success": r.success, "average_length": r.average_length,
                      "steps": r.steps, "failure": r.failure_reason} for r in results],
    }


def _print_summary(s: dict) -> None:
    stages = " ".join(f"{x:.0%}" for x in s["stage_success"])
    print(f"{s['method']} {s['task']} {s['setting']}@{s['stream']} base seed {s['base_seed']}: "
          f"success {s['successes']}/{s['trials']} ({s['success_rate']:.0%}), per-stage [{stages}], "
          f"Average Length {s['average_length']:.2f}, median steps {s['median_steps']}, "
          f"IK failures {s['ik_failures']}, failures {s['failures'] or '-'}"
          + (f", disturbance fired {s['disturbance_fired']:.0%}" if s["disturbance_fired"] is not None else "")
          + f", {s['wall_s']}s")


def cmd_protocol(args) -> int:
    """How often a distractor is in the wrist view at the look pose (clutter setting, both streams)."""
    import tasks
    from bench.episode import make_env
    from bench.seeding import episode_seed
    from tasks.perception import segment_counts

    task_ids = args.task or list(tasks.TASKS)
    for t in task_ids:
        try:
            tasks.get_task(t)
        except KeyError as e:
            raise UsageError(str(e.args[0])) from None
    rows = []
    for t in task_ids:
        for stream in ("id", "workspace"):
            env = make_env(t, "clutter", stream)
            seen, n_active = 0, []
            for i in range(args.trials):
                env.reset(seed=episode_seed(t, "clutter", stream, i, args.seed), options={"episode_index": i})
                seen += segment_counts(env).get("distractors", 0) > 0
                n_active.append(len(env.unwrapped.active_distractors))
            env.close()
            rows.append({"task": t, "stream": stream, "episodes": args.trials, "distractor_in_view": seen / args.trials,
                         "mean_distractors": sum(n_active) / len(n_active)})
    if args.json:
        print(json.dumps(rows))
    else:
        for r in rows:
            print(f"{r['task']:14s} clutter@{r['stream']:9s} distractor in the wrist view at the look pose: "
                  f"{r['distractor_in_view']:.0%} of {r['episodes']} episodes ({r['mean_distractors']:.1f} distractors placed)")
    return 0


def cmd_perf(args) -> int:
    from bench.perf import main as perf_main

    return perf_main(args)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, as for every other bad input
        print(f"bench: error: {message}", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="bench", description="SID simulation benchmark")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    pl = sub.add_parser("list", help="list tasks, settings or methods")
    pl.add_argument("what", choices=["tasks", "settings", "methods"])
    pl.set_defaults(func=cmd_list)
    pr = sub.add_parser("run", help="run episodes of methods on a task and setting")
    pr.add_argument("--task", required=True)
    pr.add_argument("--setting", required=True)
    pr.add_argument("--method", action="append", help="method name (repeatable); default: expert")
    pr.add_argument("--stream", help="episode stream (id | workspace | ood); default: every stream of the setting")
    pr.add_argument("--trials", type=int, default=5)
    pr.add_argument("--seed", type=int, default=0, help="base seed (tune on 0; tables use 1000)")
    pr.add_argument("--max-steps", type=int, default=None)
    pr.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    pr.add_argument("--video", metavar="DIR", help="write an mp4 per episode (global camera view)")
    pr.set_defaults(func=cmd_run)
    pc = sub.add_parser("protocol", help="clutter check: distractor in the wrist view at the look pose")
    pc.add_argument("--task", action="append")
    pc.add_argument("--trials", type=int, default=50)
    pc.add_argument("--seed", type=int, default=0)
    pc.add_argument("--json", action="store_true")
    pc.set_defaults(func=cmd_protocol)
    pp = sub.add_parser("perf", help="performance probe: physics steps/s, capture ms, expert episode time")
    pp.add_argument("--task", action="append", help="task(s) for the expert-episode timing; default: all")
    pp.add_argument("--json", action="store_true")
    pp.set_defaults(func=cmd_perf)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _quiet_maniskill()
    try:
        return args.func(args)
    except UsageError as e:
        print(f"bench: error: {e}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
