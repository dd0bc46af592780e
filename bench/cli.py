"""``bench``: the command line of the benchmark.

    bench list tasks|settings|methods
    bench run --task pnp_box --setting dynamic [--method M ...] [--trials N] [--seed S] [--profile smoke|quick|paper]
              [--workers W] [--stream id|workspace|ood] [--json] [--video DIR] [--results DIR]
    bench demos --task T --n N [--placement id|ood|any] [--seed S] | bench demos --check FILE
    bench train --method M --task T [--profile smoke|quick|paper]
    bench tables [--seed 1000]
    bench plan --profile paper [--table I|II|III]
    bench protocol [--task T]
    bench perf [--task T]
    bench compare --task T --setting S [--stream ST] [--seed 1000] [--profile paper] [--results DIR | --file F]
                  METHOD[:HASH][@ENV] METHOD[:HASH][@ENV]
    bench records stages|regions --task T --setting S [cell options as compare] METHOD[:HASH] ...
    bench records order --method M --task T [--setting id] [--seed 0] [--trials 10] [--part i/n]
    bench records placement --task T [--results DIR]
    bench report demos|train|expert|keyframes ...   (each writes its report under the results directory)

``compare`` and ``records`` read committed records (bench.analysis); ``report`` measures and writes the
reports the README cites (bench.reports). ``bench <command> --help`` describes each.

Bad input (unknown task, setting, method or stream; a missing renderer; no such records) prints one line
and exits 2, writing nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from bench.log import quiet_maniskill

EXIT_USAGE = 2


class UsageError(Exception):
    pass


def cmd_list(args) -> int:
    import tasks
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
        from bench.registry import load_method, registered

        for name, entry in registered().items():
            try:
                m = load_method(name)
                what = f"{'[privileged] ' if m.privileged else ''}{m.description}"
                demos = f"demos {m.demos.n}@{m.demos.placement}" if m.demos else "no demos"
                print(f"{name:24s} {entry.source:12s} {demos:16s} streams {','.join('@' + x for x in m.eval_streams):18s} {what}")
            except KeyError as e:
                print(f"{name:24s} {entry.source:12s} (cannot load: {e.args[0]})")
    return 0


def _load_methods(names: list[str]):
    from bench.registry import load_method

    methods = []
    for n in names:
        m = load_method(n)
        if any(x.name == m.name for x in methods):
            raise KeyError(f"method {m.name!r} given twice")
        methods.append(m)
    return methods


def cmd_run(args) -> int:
    import tasks
    from bench.contract import get_profile
    from bench.evaluator import (
        EvaluationError,
        cell_records,
        check_contract,
        default_methods,
        evaluate,
        results_dir,
        streams_for,
    )
    from bench.progress import progress as bar_of
    from bench.renderer_check import RendererUnavailable, check_renderer
    from tasks.settings import get_setting

    try:
        tasks.get_task(args.task)
        get_setting(args.setting)
        profile = get_profile(args.profile)
        methods = _load_methods(args.method or default_methods(args.setting))
    except KeyError as e:
        raise UsageError(str(e.args[0])) from None
    trials = args.trials if args.trials is not None else profile.trials
    if trials < 1:
        raise UsageError("--trials must be ≥ 1")
    if args.workers < 1:
        raise UsageError("--workers must be ≥ 1")
    if args.stream:
        streams = get_setting(args.setting).streams
        if args.stream not in streams:
            raise UsageError(f"setting {args.setting!r} has streams {', '.join('@' + k for k in streams)}, not @{args.stream}")
        for m in methods:
            m.eval_streams = (args.stream,)  # an explicit stream overrides the paper rule
    try:
        check_renderer()
    except RendererUnavailable as e:
        raise UsageError(str(e)) from None
    try:
        for m in methods:
            check_contract(m)
        rule = "; ".join(f"{m.name} @{', @'.join(streams_for(m, args.setting))}" for m in methods)
    except EvaluationError as e:
        raise UsageError(str(e)) from None
    if not args.json:
        how = "--stream given" if args.stream else "paper rule, docs/design.md §6: ID-trained methods @id, the others @workspace"
        print(f"[{args.task} {args.setting}] streams ({how}): {rule}; {trials} trials, base seed {args.seed}, "
              f"profile {profile.name}, {args.workers} worker(s)", file=sys.stderr)

    counts: dict = {}  # cell → [episodes run now, successes among them]
    bars: dict = {}  # cell → its bar (bench.progress), from the cell's first finished episode

    def progress(cell, res):
        c = counts.setdefault(id(cell), [0, 0])
        c[0] += 1
        c[1] += bool(res["success"])
        if not args.json:
            before = cell.trials - len(cell.jobs)
            name = f"[{cell.method.name} {args.task} {args.setting}@{cell.stream}]"
            post = f"success {c[1]}/{c[0]}" + (f", {before} recorded before" if before else "")
            if id(cell) not in bars:  # rate and ETA from the episodes after this one
                bars[id(cell)] = bar_of(cell.trials, name, "ep", initial=before + c[0], postfix=post)
            else:
                bars[id(cell)].set_postfix_str(post, refresh=False)
                bars[id(cell)].update(1)
            bar, last = bars[id(cell)], c[0] == len(cell.jobs)
            quiet = bar.disable  # (a closed tqdm bar is disabled too)
            if last:
                bar.close()
            if quiet and (last or c[0] % max(1, len(cell.jobs) // 10) == 0):  # off a terminal: ≤ 11 lines a cell
                print(f"{name} {before + c[0]}/{cell.trials} episodes"
                      + (f" ({before} recorded before)" if before else "") + f", success {c[1]}/{c[0]}",
                      file=sys.stderr, flush=True)

    results = results_dir(args.results)
    t0 = time.time()
    try:
        run_dir, cells = evaluate(methods, args.task, args.setting, trials=trials, base_seed=args.seed, profile=profile,
                                  results=results, workers=args.workers, max_steps=args.max_steps, video_dir=args.video,
                                  command=" ".join(["bench", *sys.argv[1:]]), progress=progress)
    except EvaluationError as e:
        raise UsageError(str(e)) from None
    finally:
        for b in bars.values():
            b.close()
    summaries = []
    for c in cells:
        recs = cell_records(run_dir / "episodes.jsonl", c, args.task, args.setting, trials, args.seed)
        summaries.append(_summary(c.method.name, args, c.stream, recs, time.time() - t0, trials - len(c.jobs)))
    if args.json:
        print(json.dumps(summaries[0] if len(summaries) == 1 else summaries))
    else:
        for s in summaries:
            _print_summary(s)
        print(f"records: {run_dir / 'episodes.jsonl'}", file=sys.stderr)
    return 0


def _summary(method: str, args, stream: str, recs: list[dict], wall: float, resumed: int) -> dict:
    from bench.records import final_state_successes

    n = len(recs)
    k = recs[0]["n_stages"] if recs else 0
    fails: dict[str, int] = {}
    for r in recs:
        if r["failure_reason"]:
            reason = r["failure_reason"].split(":")[0]
            fails[reason] = fails.get(reason, 0) + 1
    fired = [r["disturbance"]["fired"] for r in recs if r["disturbance"]]
    steps = sorted(r["steps"] for r in recs)
    return {
        "method": method, "task": args.task, "setting": args.setting, "stream": stream, "base_seed": args.seed,
        "trials": n, "resumed": resumed, "success_rate": sum(r["success"] for r in recs) / max(n, 1),
        "successes": sum(r["success"] for r in recs),
        "stage_success": [sum(r["stage_success"][j] for r in recs) / n for j in range(k)],
        "average_length": sum(r["average_length"] for r in recs) / max(n, 1),
        "final_state_successes": final_state_successes(recs),
        "mean_steps": sum(steps) / max(n, 1),
        "median_steps": steps[n // 2] if steps else None,
        "ik_failures": sum(r["ik_failures"] for r in recs),
        "failures": fails,
        "disturbance_fired": (sum(fired) / len(fired)) if fired else None,
        "wall_s": round(wall, 1),
        "episodes": [{"index": r["trial"], "seed": r["seed"], "success": r["success"], "average_length": r["average_length"],
                      "steps": r["steps"], "failure": r["failure_reason"]} for r in recs],
    }


def _print_summary(s: dict) -> None:
    stages = " ".join(f"{x:.0%}" for x in s["stage_success"])
    print(f"{s['method']} {s['task']} {s['setting']}@{s['stream']} base seed {s['base_seed']}: "
          f"success {s['successes']}/{s['trials']} ({s['success_rate']:.0%}), per-stage [{stages}], "
          f"Average Length {s['average_length']:.2f}, "
          + (f"final state in any order {s['final_state_successes']}/{s['trials']}, "
             if s["final_state_successes"] is not None else "")
          + f"median steps {s['median_steps']}, "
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


class _DemoProgress:
    """record_demo_set's progress callback (cmd_demos, cmd_train): a bar (bench.progress) from the
    first recorded demo on a terminal, a line about every 10 % of the set off one."""

    def __init__(self, task: str, placement: str):
        self.name, self.t0, self.bar = f"[demos {task} {placement}]", time.time(), None

    def __call__(self, done: int, n: int, attempts: int) -> None:
        from bench.progress import progress as bar_of

        if self.bar is None:  # rate and ETA from the demos after this one
            self.bar = bar_of(n, self.name, "demo", initial=done, postfix=f"{attempts} attempts")
            self.quiet, self.shown = self.bar.disable, 0  # (a closed tqdm bar is disabled too)
        elif done > self.bar.n:  # (several processes may report the n-th success more than once)
            self.bar.set_postfix_str(f"{attempts} attempts", refresh=False)
            self.bar.update(done - self.bar.n)
        if done == n:  # the bar ends here: its rate is that of the recording, without the merge after it
            self.bar.close()
        if self.quiet and done > self.shown and (done == n or done % max(1, n // 10) == 0):
            self.shown = done
            print(f"{self.name} {done}/{n} recorded ({attempts} attempts, {time.time() - self.t0:.0f}s)",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def cmd_demos(args) -> int:
    from bench.demos import DemoError, check_demo_file, record_demo_set
    from bench.evaluator import demo_workers

    if args.check:
        try:
            s = check_demo_file(args.check)
        except DemoError as e:
            raise UsageError(str(e)) from None
        print(f"{s['file']}: ok — {s['episodes']} episodes, {s['steps']} steps, env {s['env_id']}")
        return 0
    import tasks

    if not args.task:
        raise UsageError("bench demos needs --task (or --check FILE)")
    try:
        tasks.get_task(args.task)
    except KeyError as e:
        raise UsageError(str(e.args[0])) from None
    progress = _DemoProgress(args.task, args.placement)
    try:
        ds = record_demo_set(args.task, args.n, args.placement, args.seed, progress=progress, force=args.force,
                             workers=demo_workers() if args.workers is None else args.workers)
    except DemoError as e:
        raise UsageError(str(e)) from None
    finally:
        progress.close()
    m = ds.meta
    print(f"demo set {ds.id}: {m['n']} demos of {args.task} from {m['placement']} ({m['attempts']} attempts, "
          f"{len(m['failed_seeds'])} failed and retried), {m['size_mb']} MB, recorded in {m['wall_s']}s -> {ds.h5}")
    return 0


def cmd_train(args) -> int:
    """Train a method on a task (recording the demos it needs first); the method caches its own
    checkpoint under bench.contract.checkpoint_dir, which `bench run` then reuses."""
    import tasks
    from bench.contract import get_profile
    from bench.evaluator import DEMO_SEED, NO_DEMOS, Job, trained_policy

    try:
        tasks.get_task(args.task)
        profile = get_profile(args.profile)
        (method,) = _load_methods([args.method])
    except KeyError as e:
        raise UsageError(str(e.args[0])) from None
    demo_set = NO_DEMOS
    if method.demos is not None and method.demos.n > 0:
        from bench.demos import demo_set_id, record_demo_set
        from bench.evaluator import demo_workers

        demo_set = demo_set_id(args.task, method.demos.placement, method.demos.n, DEMO_SEED)
        progress = _DemoProgress(args.task, method.demos.placement)
        try:  # the very set trained_policy records (then finds cached), here with its progress shown
            record_demo_set(args.task, method.demos.n, method.demos.placement, DEMO_SEED, progress=progress,
                            workers=demo_workers())
        finally:
            progress.close()
    job = Job(method.spec, args.task, "id", "id", 0, 0, profile, demo_set)
    _, _, train_s = trained_policy(job)
    print(f"{method.name} on {args.task} (profile {profile.name}, demos {demo_set}): trained or loaded in {train_s:.1f}s")
    return 0


def cmd_tables(args) -> int:
    from bench.evaluator import git_revision, results_dir
    from bench.tables import tables_dir, write_tables

    results = results_dir(args.results, published=True)
    if not (results / "runs").is_dir():
        raise UsageError(f"no records under {results}/runs (run `bench run` first, or pass --results DIR)")
    # the published results/ of this checkout also refresh the generated blocks of its README and report
    repo = Path(__file__).resolve().parents[1]
    docs = (repo / "README.md", repo / "docs" / "reproduction.md") if results.resolve() == repo / "results" else ()
    out = write_tables(results, args.seed, revision=git_revision(), docs=docs)
    for p in out["problems"]:
        print(f"bench: warning: {p}", file=sys.stderr)
    print(f"{out['records']} records, {out['cells']} cells at base seed {args.seed} (records at seeds {out['seeds']}); "
          f"wrote {len(out['written'])} files under {tables_dir(results, args.seed)} and "
          f"{tables_dir(results, args.seed, 'figures')}")
    return 0


def cmd_plan(args) -> int:
    from bench.contract import get_profile
    from bench.evaluator import results_dir
    from bench.plan import plan, print_plan, resolve_tables

    try:
        profile = get_profile(args.profile)
        tables = resolve_tables(args.table)
    except KeyError as e:
        raise UsageError(str(e.args[0])) from None
    print_plan(plan(tables, profile, args.seed, results_dir(args.results, published=True), args.trials), profile, args.json)
    return 0


def cmd_perf(args) -> int:
    from bench.perf import main as perf_main

    return perf_main(args)


def cmd_compare(args) -> int:
    from bench.analysis import CellQuery, RecordsError, compare

    try:
        c = compare(CellQuery.from_args(args), args.a, args.b)
    except RecordsError as e:
        raise UsageError(str(e)) from None
    print("\n".join(c.lines()))
    return 0


def cmd_records(args) -> int:
    from bench import analysis

    try:
        if args.what == "stages":
            q = analysis.CellQuery.from_args(args)
            lines = [line for spec in args.methods for line in analysis.stage_lines(q, spec)]
            print("\n".join(lines))
        elif args.what == "regions":
            print("\n".join(analysis.region_lines(analysis.CellQuery.from_args(args), args.method, args.bins, args.list)))
        elif args.what == "order":
            for row in analysis.stage_order(args.method, args.task, args.setting, args.trials, args.seed, args.profile,
                                            args.part, args.results):
                print(json.dumps(row), flush=True)
        else:
            for cell, (same, n) in analysis.placement_diff(args.task, args.results).items():
                print(f"{args.task} {cell}: {same}/{n} recorded placements unchanged")
    except analysis.RecordsError as e:
        raise UsageError(str(e)) from None
    return 0


def cmd_report(args) -> int:
    from bench import reports

    try:
        if args.what == "demos":
            path = reports.demo_report(args.task, args.n, args.relative, args.workers, args.rest_steps, args.results)
        elif args.what == "train":
            path, rep = reports.train_report(args.method, args.task, args.profile, args.queries, args.out, args.note,
                                             args.results, command=args.invocation)
            print(json.dumps({k: rep[k] for k in ("flatness", "latency_ms")}, indent=1))
        elif args.what == "expert":
            path = reports.expert_table(args.task, args.trials, args.seed, args.method, args.cells, args.results)
        elif args.what == "keyframes":
            path = reports.keyframe_agreement(args.task, args.n, args.seed, args.tol, args.out, args.results,
                                              command=args.invocation)
        else:  # a verb the parser knows and this dispatch does not
            raise UsageError(f"bench report {args.what}: not implemented")
    except reports.ReportError as e:
        raise UsageError(str(e)) from None
    print(f"wrote {path}")
    return 0


def cmd_report_html(args) -> int:
    """The results on one static page (bench.report_html), from the records and what `bench tables` wrote."""
    from bench.evaluator import git_revision, results_dir
    from bench.report_html import ReportHtmlError, write_report

    try:
        path, warnings = write_report(results_dir(args.results, published=True), args.seed, args.out, revision=git_revision())
    except ReportHtmlError as e:
        raise UsageError(str(e)) from None
    for w in warnings:
        print(f"bench: warning: {w}", file=sys.stderr)
    print(f"wrote {path}")
    return 0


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
    pr.add_argument("--method", action="append",
                    help="registered name, module:Class or path/to/file.py:Class (repeatable); "
                         "default: the expert and every registered method of the setting's paper table")
    pr.add_argument("--stream", help="episode stream (id | workspace | ood); default: the paper rule per method")
    pr.add_argument("--trials", type=int, default=None, help="episodes per cell; default: the profile's (smoke 2, quick 10, paper 50)")
    pr.add_argument("--seed", type=int, default=0, help="base seed (tune on 0; published tables use 1000)")
    pr.add_argument("--profile", default="quick", help="smoke | quick | paper (trials and training budgets)")
    pr.add_argument("--workers", type=int, default=1, help="episodes run in this many processes (same records as 1)")
    pr.add_argument("--results", help="results directory (default: $SID_BENCH_RESULTS or ./outputs; "
                                       "--results results appends to the published records)")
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
    pd = sub.add_parser("demos", help="record expert demonstrations (ManiSkill trajectory files) or check a file")
    pd.add_argument("--task")
    pd.add_argument("--n", type=int, default=2)
    pd.add_argument("--placement", default="id", choices=["id", "ood", "any"])
    pd.add_argument("--seed", type=int, default=0)
    pd.add_argument("--force", action="store_true", help="re-record even if the set exists")
    pd.add_argument("--workers", type=int, default=None,
                    help="record in this many processes (the same set as 1: the first n successes in attempt order); "
                         "default one per core, at most 4")
    pd.add_argument("--check", metavar="FILE", help="validate a demo .h5 file and say what is wrong")
    pd.set_defaults(func=cmd_demos)
    ptr = sub.add_parser("train", help="train a method on a task (its checkpoint is cached for bench run)")
    ptr.add_argument("--method", required=True)
    ptr.add_argument("--task", required=True)
    ptr.add_argument("--profile", default="quick")
    ptr.set_defaults(func=cmd_train)
    pt = sub.add_parser("tables", help="regenerate the paper's tables from the records")
    pt.add_argument("--seed", type=int, default=1000, help="base seed of the records to tabulate (published: 1000)")
    pt.add_argument("--results", help="results directory (default: $SID_BENCH_RESULTS or ./results)")
    pt.set_defaults(func=cmd_tables)
    pn = sub.add_parser("plan", help="cells a paper table needs and the projected hours")
    pn.add_argument("--profile", default="paper")
    pn.add_argument("--table", action="append", help="I | II | III (repeatable); default: all")
    pn.add_argument("--trials", type=int, default=None)
    pn.add_argument("--seed", type=int, default=1000)
    pn.add_argument("--results", help="results directory (default: $SID_BENCH_RESULTS or ./results)")
    pn.add_argument("--json", action="store_true")
    pn.set_defaults(func=cmd_plan)
    pp = sub.add_parser("perf", help="performance probe: physics steps/s, capture ms, expert episode time")
    pp.add_argument("--task", action="append", help="task(s) for the expert-episode timing; default: all")
    pp.add_argument("--json", action="store_true")
    pp.set_defaults(func=cmd_perf)
    _add_analysis_parsers(sub)
    _add_report_parsers(sub)
    return p


def _doc(module: str) -> str:
    """A module docstring's usage block, for a subcommand's --help."""
    import importlib

    return (importlib.import_module(module).__doc__ or "").split("\n\n")[1]


def _add_analysis_parsers(sub) -> None:
    from bench.analysis import add_cell_arguments

    fmt = argparse.RawDescriptionHelpFormatter
    pc = sub.add_parser("compare", help="pair two method configs on the same episodes of one cell (McNemar)",
                        description=(
                            "Pair two sides of one cell's records: each side's successes with a Wilson 95 % interval, "
                            "won / lost with McNemar's exact p on the episodes both ran, and the trials alike step for "
                            "step. A side is METHOD[:HASH_PREFIX][@ENV_PREFIX]: without a hash, the current code's "
                            "method config; without @ENV, the current code's scene config (sides on different scene "
                            "configs get no McNemar, only the count of trials alike). Reads records, writes nothing."),
                        epilog="e.g. bench compare --task pnp_box --setting ood sid-closed:e0bc13 sid-closed:d0665f")
    add_cell_arguments(pc)
    pc.add_argument("a", metavar="METHOD[:HASH][@ENV]")
    pc.add_argument("b", metavar="METHOD[:HASH][@ENV]")
    pc.set_defaults(func=cmd_compare)

    pr = sub.add_parser("records", help="read a cell's records: stages | regions | order | placement",
                        formatter_class=fmt, description="Analyses of committed episode records (bench.analysis):\n\n"
                        + _doc("bench.analysis"))
    rs = pr.add_subparsers(dest="what", required=True, parser_class=_Parser, metavar="stages|regions|order|placement")
    st = rs.add_parser("stages", help="per stage: reached, passed, failures by reason, handover norm, passes after a retry",
                       description="Which stage does a method config fail, and how often does the closed loop's retry "
                                   "save one? Per stage of one cell, for each side given (a reading aid; writes nothing).")
    add_cell_arguments(st)
    st.add_argument("methods", nargs="+", metavar="METHOD[:HASH]")
    st.set_defaults(func=cmd_records)
    rg = rs.add_parser("regions", help="successes and failure kinds per bin of each placed object's x, y, yaw",
                       description="Where in the placement region does a method fail? One side's episodes cut into "
                                   "--bins equal-count bins along each placed object's x, y and yaw: range, successes / "
                                   "episodes, timeouts and failures with IK failures (a reading aid; writes nothing).")
    add_cell_arguments(rg)
    rg.add_argument("--bins", type=int, default=4)
    rg.add_argument("--list", action="store_true", help="also every episode, sorted by the first object's y")
    rg.add_argument("method", metavar="METHOD[:HASH]")
    rg.set_defaults(func=cmd_records)
    od = rs.add_parser("order", help="re-run a cell's episodes: final state reached out of stage order? (JSON lines)",
                       description="Re-runs a cell's episodes exactly as the evaluator does (same jobs, seeds, cached "
                                   "checkpoint) and prints one JSON line per episode: the in-order outcome, whether it "
                                   "matches the committed record, and whether (and when first) the task's final check held "
                                   "in any order. --part i/n runs every n-th episode from the i-th. Writes nothing.")
    od.add_argument("--method", required=True)
    od.add_argument("--task", required=True)
    od.add_argument("--setting", default="id")
    od.add_argument("--seed", type=int, default=0, help="base seed")
    od.add_argument("--trials", type=int, default=10)
    od.add_argument("--profile", default="paper")
    od.add_argument("--part", default="0/1", help="i/n: every n-th episode from the i-th")
    od.add_argument("--results", help="where the records to compare with are (default: $SID_BENCH_RESULTS or ./results)")
    od.set_defaults(func=cmd_records)
    pl = rs.add_parser("placement", help="recorded placements the current code still draws, per setting@stream",
                       description="After a change to a task's regions or placement rules: re-draws every recorded "
                                   "episode of the task (same episode seed and index as bench run) and counts, per "
                                   "setting@stream, the placements unchanged to the records' 4 decimals. Writes nothing.")
    pl.add_argument("--task", required=True)
    pl.add_argument("--results", help="results directory (default: $SID_BENCH_RESULTS or ./results)")
    pl.set_defaults(func=cmd_records)


def _add_report_parsers(sub) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    results_help = "results directory (default: $SID_BENCH_RESULTS or ./results)"
    pr = sub.add_parser("report", help="measure and write a report: demos | train | expert | keyframes | html",
                        formatter_class=fmt, description="Reports written under the results directory with their "
                        "command and git revision (bench.reports):\n\n" + _doc("bench.reports"))
    rs = pr.add_subparsers(dest="what", required=True, parser_class=_Parser, metavar="demos|train|expert|keyframes|html")
    dm = rs.add_parser("demos", help="the demo pipeline per task -> <results>/demos/<task>.json, report.md",
                       description="Per task: record the N-demo ID set (timed), derive the 2- and 10-sets, replay the "
                                   "2-set with ManiSkill's tool, execute the first --relative demos' relative EE actions, "
                                   "and write <results>/demos/<task>.json and report.md. Resumable (a task at the current "
                                   "revision is skipped); refuses a dirty tasks/ or bench/.")
    dm.add_argument("--task", action="append", help="task (repeatable; default: all)")
    dm.add_argument("--n", type=int, default=100)
    dm.add_argument("--relative", type=int, default=20)
    dm.add_argument("--workers", type=int, default=1, help="recording processes (the same set as 1)")
    dm.add_argument("--rest-steps", type=int, default=40,
                    help="steps holding the last target for demos not settled within SETTLE_STEPS (40 = 2 s)")
    dm.add_argument("--results", help=results_help)
    dm.set_defaults(func=cmd_report)
    tr = rs.add_parser("train", help="a trained baseline's loss curve, flatness and latency -> <results>/baselines/",
                       description="Reads the cached checkpoint (never trains: bench train first), copies its loss curve "
                                   "with its flatness (last 20 %: second half's mean loss / first half's) and times "
                                   "--queries policy calls on one core; writes <results>/baselines/<method>/<task>_report.json.")
    tr.add_argument("--method", required=True)
    tr.add_argument("--task", required=True)
    tr.add_argument("--profile", default="paper")
    tr.add_argument("--queries", type=int, default=20)
    tr.add_argument("--out", default=None, help="write here instead")
    tr.add_argument("--note", default="", help="how the checkpoint was trained (machine load, resumes)")
    tr.add_argument("--results", help=results_help)
    tr.set_defaults(func=cmd_report)
    ex = rs.add_parser("expert", help="the expert on every (task, setting, stream) cell -> <results>/expert/<method>/",
                       description="One bench run --json summary per cell, saved as <results>/expert/<method>/"
                                   "<task>_<setting>@<stream>.json with the revision, and table.md; a cell measured at the "
                                   "current revision is skipped. Refuses a dirty tasks/ or bench/.")
    ex.add_argument("--task", action="append", help="task (repeatable; default: all)")
    ex.add_argument("--trials", type=int, default=20)
    ex.add_argument("--seed", type=int, default=0)
    ex.add_argument("--method", default="expert")
    ex.add_argument("--cells", default=None, help="SETTING@STREAM,... (default: id@id,ood@ood,dynamic@id,"
                                                  "dynamic@workspace,clutter@id,clutter@workspace)")
    ex.add_argument("--results", help=results_help)
    ex.set_defaults(func=cmd_report)
    kf = rs.add_parser("keyframes", help="keyframe heuristic vs the expert's labels -> <results>/keyframes_agreement.json",
                       description="Runs the scripted expert on --n ID episodes per task, segments what a demo records "
                                   "with bench.keyframes.detect and scores it against the expert's own labels at "
                                   "±--tol control steps.")
    kf.add_argument("--task", action="append", help="task (repeatable; default: all)")
    kf.add_argument("--n", type=int, default=20, help="episodes per task")
    kf.add_argument("--seed", type=int, default=0, help="base seed (thresholds were tuned on base seed 0)")
    kf.add_argument("--tol", type=int, default=3, help="match tolerance in control steps")
    kf.add_argument("--out", default=None, help="default <results>/keyframes_agreement.json")
    kf.add_argument("--results", help=results_help)
    kf.set_defaults(func=cmd_report)
    ht = rs.add_parser("html", help="the tables, figures and videos on one static page -> <results>/report/index.html",
                       description="Renders what `bench tables` wrote (tables/*.md, figures/*.png, copied next to the page) "
                                   "and, per main cell of Tables I-III, one success and one failure video found under "
                                   "<results>/videos/ (bench run --video names them method_task_setting@stream_trial.mp4), "
                                   "into a self-contained index.html (no script, no network). Reads records, runs nothing; "
                                   "the page is built in a temp folder and renamed into place.")
    ht.add_argument("--seed", type=int, default=1000, help="base seed of the records and tables (published: 1000)")
    ht.add_argument("--out", default=None, help="folder of the page (default <results>/report; seed<S>/ under it for "
                                                "another seed)")
    ht.add_argument("--results", help=results_help)
    ht.set_defaults(func=cmd_report_html)


def _sweep_cache() -> None:
    """What killed runs left half-written in the cache (``bench.atomic.sweep_dead_tmp``)."""
    from bench.atomic import sweep_dead_tmp
    from bench.contract import cache_dir

    root = cache_dir()
    if root.is_dir():
        for p in sweep_dead_tmp(root):
            print(f"bench: removed {p}, left by a killed run", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.invocation = " ".join(["bench", *(sys.argv[1:] if argv is None else argv)])
    quiet_maniskill()
    _sweep_cache()
    try:
        return args.func(args)
    except UsageError as e:
        print(f"bench: error: {e}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
