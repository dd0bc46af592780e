"""Measured reports the README cites, each written under the results directory with the command and
the git revision that made it: the functions behind ``bench report``.

    bench report demos [--task T ...] [--n 100] [--relative 20] [--workers 1] [--rest-steps 40] [--results DIR]
        → <results>/demos/<task>.json and <results>/demos/report.md (:func:`demo_report`)
    bench report train --method M --task T [--profile paper] [--queries 20] [--note TEXT] [--out FILE] [--results DIR]
        → <results>/baselines/<method>/<task>_report.json (:func:`train_report`)
    bench report expert [--task T ...] [--trials 20] [--seed 0] [--method expert] [--cells S@ST,...] [--results DIR]
        → <results>/expert/<method>/<task>_<setting>@<stream>.json and table.md (:func:`expert_table`)
    bench report keyframes [--task T ...] [--n 20] [--seed 0] [--tol 3] [--out FILE] [--results DIR]
        → <results>/keyframes_agreement.json (:func:`keyframe_agreement`)

- **demos**: per task, records the N-demo set from the ID region (timed: the ≤ 15 min goal is for
  N = 100), derives the 2- and 10-demo sets from it (their first demos; identical to recording them),
  replays the 2-demo set with ManiSkill's own tool, executes the recorded relative EE actions of the
  first ``relative`` demos through the controller, and reports the set's size. Resumable: a task whose
  JSON names the current revision is skipped.
- **train**: a trained baseline's loss curve and one inference call's latency. Reads the cached
  checkpoint (never trains: ``bench train`` first), copies its loss curve with its :func:`flatness`
  (the mean loss over the last 20 % of training, its first half against its second) and times
  ``queries`` policy calls on one observation of a real episode (an episode's first ``act``, which
  always queries the network: ACT one chunk, DP3 FPS and one DDIM sampling) on one CPU core.
- **expert**: the expert (or ``--method``) on every (task, setting, stream) cell, each one
  ``bench run --json`` summary; a cell already measured at the current revision (same trials and seed)
  is skipped, so a rerun after a crash resumes. The per-episode records stay out of results/runs: the
  expert is a reference row, not a table cell.
- **keyframes**: how well the Appendix-B keyframe heuristic (:mod:`bench.keyframes`) recovers the
  scripted expert's own stage / reach labels: the expert (re-planning on) on ``n`` ID episodes of base
  seed ``seed``, exactly as demos are recorded, keeping only what a recorded demo holds (TCP pose,
  gripper width), segmented with :func:`bench.keyframes.detect` and scored against
  :func:`bench.keyframes.expert_labels` with :func:`bench.keyframes.agreement` at ±``tol`` control steps.
  The file is rewritten after each task, so a crash keeps what was measured.

demos and expert refuse a work tree whose tasks/ or bench/ differ from the commit, so every number
names the code that produced it. Bad input raises :class:`ReportError` (one line) before anything is
written.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]  # the checkout the code runs from (as bench.evaluator.REPO)
EXPERT_CELLS = (("id", "id"), ("ood", "ood"), ("dynamic", "id"), ("dynamic", "workspace"), ("clutter", "id"),
                ("clutter", "workspace"))
KEYFRAME_THRESHOLDS = ("RATE_WINDOW", "V_STOP", "W_STOP", "V_DIP", "DIP_PROMINENCE", "GRIP_RATE", "GRIP_MIN",
                       "LOOK_RADIUS", "LOOK_ANGLE", "AWAY_RADIUS", "MERGE_GAP", "ROT_LEVER")
Echo = Callable[[str], None]


class ReportError(ValueError):
    """A report cannot be made (bad input, a dirty work tree, no checkpoint); one line for the user."""


def _results_dir(results: str | Path | None) -> Path:
    """``results``, else the published results' directory (``$SID_BENCH_RESULTS`` or results/): the reports are
    published output, as the records ``bench tables`` reads."""
    from bench.evaluator import results_dir  # the heavy modules load when a report runs, not with the CLI's parser

    return results_dir(None if results is None else str(results), published=True)


def _echo(line: str) -> None:
    print(line, flush=True)


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True).stdout.strip()


def git_short_rev() -> str:
    """HEAD's short hash of the checkout the code runs from."""
    return _git("rev-parse", "--short", "HEAD")


def code_is_dirty(paths: tuple[str, ...] = ("tasks", "bench")) -> bool:
    """Whether tracked files under ``paths`` differ from HEAD (untracked files do not count)."""
    return any(line[:2] != "??" for line in _git("status", "--porcelain", "--", *paths).splitlines())


def _refuse_dirty() -> None:
    if code_is_dirty():
        raise ReportError("tasks/ or bench/ have uncommitted changes; commit first so results name their code")


def _check_tasks(names: list[str] | None) -> list[str]:
    import tasks

    for t in names or []:
        try:
            tasks.get_task(t)
        except KeyError as e:
            raise ReportError(str(e.args[0])) from None
    return list(names or tasks.TASKS)


# ------------------------------------------------------------------------------------------- demos
def demo_report(task_names: list[str] | None = None, n: int = 100, relative: int = 20, workers: int = 1,
                rest_steps: int = 40, results: str | Path | None = None, echo: Echo = _echo) -> Path:
    """Measure the demo pipeline per task (module docstring); returns the report's path."""
    from bench.atomic import write_json_atomic
    from bench.demos import SETTLE_STEPS, check_demo_file, execute_relative, record_demo_set

    names = _check_tasks(task_names)
    if n < 2 or relative < 0 or workers < 1 or rest_steps < 0:
        raise ReportError(f"--n {n} (≥ 2), --relative {relative} (≥ 0), --workers {workers} (≥ 1), "
                          f"--rest-steps {rest_steps} (≥ 0): out of range")
    _refuse_dirty()
    rev = git_short_rev()
    out_dir = _results_dir(results) / "demos"
    out_dir.mkdir(parents=True, exist_ok=True)
    for task in names:
        path = out_dir / f"{task}.json"
        if path.exists() and json.loads(path.read_text()).get("git_rev") == rev:
            continue
        t0 = time.time()
        big = record_demo_set(task, n, "id", seed=0, workers=workers)
        record_s = big.meta["wall_s"] if "derived_from" not in big.meta else None
        sets = {k: record_demo_set(task, k, "id", seed=0) for k in (2, 10) if k < n}
        check_demo_file(big.h5)
        two = sets.get(2, big)
        r = subprocess.run([sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(two.h5),
                            "--use-first-env-state"], capture_output=True, text=True, cwd=two.path)
        m = re.search(r"Replayed (\d+) episodes, (\d+)/(\d+)", r.stdout + r.stderr)
        rel = [execute_relative(big, i) for i in range(min(relative, n))]
        # the ones not settled within SETTLE_STEPS: do they come to rest later (a settling quantity,
        # e.g. the hung mug's PhysX resting jitter), or never (the path itself is off)?
        late = [x["index"] for x in rel if not x["success_settled"]]
        at_rest = sum(x["success_settled"] for x in rel) + sum(
            execute_relative(big, i, settle=rest_steps)["success_settled"] for i in late)
        res = {
            "task": task, "git_rev": rev, "n": n, "demo_set": big.id, "record_s": record_s, "workers": workers,
            "record_s_per_demo": None if record_s is None else round(record_s / n, 2), "attempts": big.meta["attempts"],
            "failed_and_retried": len(big.meta["failed_seeds"]), "size_mb": big.meta["size_mb"],
            "sets": {str(k): s.id for k, s in sets.items()},
            "maniskill_replay_2": {"ok": int(m.group(2)) if m else None, "of": int(m.group(3)) if m else None,
                                   "returncode": r.returncode},
            "relative_ee": {"success": sum(x["success"] for x in rel), "of": len(rel),
                            "success_settled": sum(x["success_settled"] for x in rel), "settle_steps": SETTLE_STEPS,
                            "not_settled": late, "success_at_rest": at_rest, "rest_steps": rest_steps,
                            "max_pos_err_mm": round(1000 * max((x["max_pos_err_m"] for x in rel), default=0.0), 3),
                            "max_rot_err_deg": round(max((x["max_rot_err_deg"] for x in rel), default=0.0), 3)},
            "wall_s": round(time.time() - t0, 1),
            "command": f"bench report demos --task {task} --n {n} --relative {relative} --workers {workers} "
                       f"--rest-steps {rest_steps}",
        }
        write_json_atomic(path, res)
        echo(json.dumps(res))
    return write_demo_report(out_dir)


def write_demo_report(out_dir: Path) -> Path:
    """<out_dir>/report.md from the <task>.json files there (other JSON files are not rows)."""
    import tasks

    rows = [json.loads((out_dir / f"{t}.json").read_text()) for t in sorted(tasks.TASKS) if (out_dir / f"{t}.json").exists()]
    lines = ["# Demo pipeline per task", "",
             "| task | N | workers | record time | s/demo | attempts (failed) | size MB | ManiSkill replay of the 2-set | "
             "relative-EE execution (+ settle) | "
             "max EE error | rev |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in rows:
        rp, re_ = d["maniskill_replay_2"], d["relative_ee"]
        rec = "-" if d["record_s"] is None else f"{d['record_s'] / 60:.1f} min"
        settled = f" ({re_['success_settled']})" if "success_settled" in re_ else ""
        if "success_at_rest" in re_:
            settled = f" ({re_['success_settled']}; {re_['success_at_rest']} within {re_['rest_steps']})"
        lines.append(f"| {d['task']} | {d['n']} | {d.get('workers', 1)} | {rec} | {d['record_s_per_demo']} | "
                     f"{d['attempts']} ({d['failed_and_retried']}) | "
                     f"{d['size_mb']} | {rp['ok']}/{rp['of']} | {re_['success']}/{re_['of']}{settled} | "
                     f"{re_['max_pos_err_mm']} mm / {re_['max_rot_err_deg']}° | {d['git_rev']} |")
    lines += ["", "Each row: the `command` in results/demos/<task>.json, at the revision shown (2 CPU cores). "
              "Relative-EE execution: successes within the demo's length (in brackets: also within "
              "`bench.demos.SETTLE_STEPS` more steps holding the last target, where measured; after the semicolon: "
              "also within `--rest-steps` steps)."]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------------------------------------- train
def flatness(curve: list[list[float]]) -> dict:
    """Mean loss over the first and second halves of the last 20 % of the steps, and their ratio."""
    import numpy as np

    steps = np.array([s for s, _ in curve], float)
    loss = np.array([v for _, v in curve], float)
    tail = steps >= steps[-1] * 0.8
    half = steps[tail][0] + (steps[-1] - steps[tail][0]) / 2
    a, b = loss[tail & (steps < half)].mean(), loss[tail & (steps >= half)].mean()
    return {"last20_first_half": round(float(a), 5), "last20_second_half": round(float(b), 5),
            "ratio": round(float(b / a), 3)}


def train_report(method_spec: str, task: str, profile_name: str = "paper", queries: int = 20, out: str | Path | None = None,
                 note: str = "", results: str | Path | None = None, command: str = "") -> tuple[Path, dict]:
    """A trained baseline's loss curve, its flatness and one policy call's latency (module docstring);
    returns the written path and the report."""
    import numpy as np
    import torch

    from bench.atomic import write_json_atomic
    from bench.contract import EpisodeContext, checkpoint_dir, get_profile
    from bench.demos import DemoError, demo_set_id, record_demo_set
    from bench.episode import make_env
    from bench.evaluator import DEMO_SEED
    from bench.observations import make_observer
    from bench.registry import load_method

    _check_tasks([task])
    if queries < 1:
        raise ReportError(f"--queries {queries}: expected ≥ 1")
    try:
        method = load_method(method_spec)
        profile = get_profile(profile_name)
        if method.demos is None:
            raise ValueError(f"method {method.name!r} trains on no demos: nothing to report")
        demo_id = demo_set_id(task, method.demos.placement, method.demos.n, DEMO_SEED)
    except (KeyError, ValueError, DemoError) as e:
        raise ReportError(str(e.args[0]) if e.args else str(e)) from None
    curve_path = checkpoint_dir(method, task, demo_id, profile) / "loss_curve.json"
    if not curve_path.exists():
        raise ReportError(f"no trained checkpoint in {curve_path.parent}; run `bench train --method {method_spec} "
                          f"--task {task} --profile {profile_name}` first")
    trained = json.loads(curve_path.read_text())
    demos = record_demo_set(task, method.demos.n, method.demos.placement, DEMO_SEED)  # cached with the checkpoint
    policy = method.train(demos, task, profile)  # loads the checkpoint

    torch.set_num_threads(1)
    env = make_env(task, "id", "id")
    raw, _ = env.reset(seed=0, options={"episode_index": 0})
    ctx = EpisodeContext(task, "id", "id", 0, 0, env)
    obs = make_observer(method.observations)(env, raw)
    times = []
    for _ in range(queries + 2):
        policy.reset(ctx)  # an episode's first act always queries the network
        t0 = time.perf_counter()
        policy.act(obs)
        times.append(time.perf_counter() - t0)
    times = np.array(times[2:]) * 1000  # the first calls warm the allocator up
    env.close()

    curve = trained["curve"] if isinstance(trained, dict) else trained
    report = {
        "command": command or f"bench report train --method {method_spec} --task {task} --profile {profile_name}",
        "train_command": f"bench train --method {method_spec} --task {task} --profile {profile_name}",
        "git_rev": git_short_rev(), "note": note, "load_avg_1min": round(os.getloadavg()[0], 2),
        "method": method_spec, "task": task, "demo_set": demos.id, "profile": profile_name,
        "checkpoint": {k: v for k, v in trained.items() if k != "curve"} if isinstance(trained, dict) else {},
        "flatness": flatness(curve),
        "latency_ms": {"median": round(float(np.median(times)), 2), "p90": round(float(np.percentile(times, 90)), 2),
                       "queries": int(len(times)), "threads": 1,
                       "what": "an episode's first policy.act (preprocessing included; ACT: one chunk; DP3: FPS + one DDIM sampling)"},
        "config": method.config(),
        "curve": curve,
    }
    path = Path(out) if out else _results_dir(results) / "baselines" / method_spec / f"{task}_report.json"
    write_json_atomic(path, report)
    return path, report


# ------------------------------------------------------------------------------------------ expert
def parse_cells(text: str) -> list[tuple[str, str]]:
    """``"id@id,dynamic@workspace"`` → [(setting, stream), …], each checked against the setting's streams."""
    from tasks.settings import get_setting

    out = []
    for c in (x.strip() for x in text.split(",") if x.strip()):
        setting, at, stream = c.partition("@")
        try:
            streams = get_setting(setting).streams
        except KeyError as e:
            raise ReportError(f"--cells {c!r}: {e.args[0]}") from None
        if not at or stream not in streams:
            raise ReportError(f"--cells {c!r}: expected SETTING@STREAM with a stream of {', '.join('@' + s for s in streams)}")
        out.append((setting, stream))
    if not out:
        raise ReportError("--cells: no cell given")
    return out


def expert_table(task_names: list[str] | None = None, trials: int = 20, seed: int = 0, method: str = "expert",
                 cells: str | None = None, results: str | Path | None = None, echo: Echo = _echo) -> Path:
    """Measure ``method`` on every cell (module docstring); returns the table's path."""
    from bench.atomic import write_json_atomic
    from bench.registry import load_method

    names = _check_tasks(task_names)
    chosen = parse_cells(cells) if cells is not None else list(EXPERT_CELLS)
    if trials < 1:
        raise ReportError(f"--trials {trials}: expected ≥ 1")
    try:
        load_method(method)
    except KeyError as e:
        raise ReportError(str(e.args[0])) from None
    _refuse_dirty()
    rev = git_short_rev()
    out_dir = _results_dir(results) / "expert" / method
    out_dir.mkdir(parents=True, exist_ok=True)
    records = Path(tempfile.mkdtemp(prefix="expert_table_"))
    for task in names:
        for setting, stream in chosen:
            path = out_dir / f"{task}_{setting}@{stream}.json"
            if path.exists():
                old = json.loads(path.read_text())
                if old.get("git_rev") == rev and old.get("trials") == trials and old.get("base_seed") == seed:
                    continue
            args = ["run", "--task", task, "--setting", setting, "--stream", stream, "--method", method,
                    "--trials", str(trials), "--seed", str(seed), "--json"]
            r = subprocess.run([sys.executable, "-m", "bench.cli", *args, "--results", str(records)], cwd=REPO,
                               capture_output=True, text=True)
            if r.returncode != 0:
                echo(f"{task} {setting}@{stream}: failed: {r.stderr.strip().splitlines()[-1:]}")
                continue
            summary = json.loads(r.stdout.strip().splitlines()[-1])
            summary["git_rev"] = rev
            summary["command"] = " ".join(["bench", *args])
            write_json_atomic(path, summary)
            echo(f"{task} {setting}@{stream}: {summary['successes']}/{summary['trials']} "
                 f"median steps {summary['median_steps']} failures {summary['failures']}")
    return write_expert_table(out_dir)


def write_expert_table(out_dir: Path) -> Path:
    """<out_dir>/table.md from the saved cells there."""
    rows = [json.loads(p.read_text()) for p in sorted(out_dir.glob("*.json"))]
    lines = [f"# `{out_dir.name}` on every cell", "",
             "| task | setting@stream | success | per-stage | Avg Len | median steps | IK failures | disturbance fired | failures | rev |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for d in rows:
        stages = " ".join(f"{x:.0%}" for x in d["stage_success"])
        fired = "" if d["disturbance_fired"] is None else f"{d['disturbance_fired']:.0%}"
        lines.append(f"| {d['task']} | {d['setting']}@{d['stream']} | {d['successes']}/{d['trials']} | {stages} | "
                     f"{d['average_length']:.2f} | {d['median_steps']} | {d['ik_failures']} | {fired} | "
                     f"{d['failures'] or '-'} | {d['git_rev']} |")
    lines += ["", "Each row: `" + (rows[0]["command"].split(" --task")[0] if rows else "bench run") +
              " --task T --setting S --stream X --trials N --seed 0 --json`, at the revision shown."]
    path = out_dir / "table.md"
    path.write_text("\n".join(lines) + "\n")
    return path


# --------------------------------------------------------------------------------------- keyframes
def expert_episode(env, task: str, index: int, base_seed: int) -> dict:
    """One expert episode of ``task``'s id@id stream: per-step TCP pose (world 4×4), gripper width (m)
    and the expert's label.

    Row t is the state *before* action t (row 0 = the reset state); the label is the phase the
    expert is in when it chooses action t. The final state after the last action is appended with
    the last label repeated, so every array has ``steps + 1`` rows."""
    import numpy as np

    import tasks
    from bench.demos import run_expert
    from bench.seeding import episode_seed

    env.reset(seed=episode_seed(task, "id", "id", index, base_seed), options={"episode_index": index})
    ex = tasks.get_task(task).make_expert(env, replan=True)
    u = env.unwrapped
    poses, widths, stages, kinds, phases = [], [], [], [], []

    def observe(lab):
        poses.append(np.asarray(u.tcp_pose(), dtype=np.float64))
        widths.append(float(u.agent.robot.get_qpos()[0, -2:].sum()))
        stages.append(int(lab["stage"]))
        kinds.append(str(lab["kind"]))
        phases.append(str(lab["phase"]))

    success, actions = run_expert(env, ex, u.max_steps, observe)  # the demos' loop and stopping rule
    steps = len(actions)
    observe({"stage": stages[-1], "kind": kinds[-1], "phase": phases[-1]})  # the final state, the last label
    return {"ee": np.stack(poses), "width": np.asarray(widths), "stage": np.asarray(stages),
            "kind": np.asarray(kinds), "phase": np.asarray(phases), "success": success, "steps": steps}


def _segments(s) -> dict:
    return {"stage_bounds": list(map(int, s.stage_bounds)), "reach": [list(map(int, r)) for r in s.reach]}


def _keyframes_rev() -> str:
    """HEAD's short hash, with ``+dirty`` when the heuristic or this module differ from it."""
    files = ["bench/keyframes.py", "bench/reports.py"]
    return git_short_rev() + ("+dirty" if _git("status", "--porcelain", "--", *files) else "")


def keyframe_agreement(task_names: list[str] | None = None, n: int = 20, seed: int = 0, tol: int = 3,
                       out: str | Path | None = None, results: str | Path | None = None, command: str = "",
                       echo: Echo = _echo) -> Path:
    """Score the keyframe heuristic against the expert's labels per task (module docstring); returns the path."""
    import numpy as np

    import bench.keyframes as kf
    from bench.episode import make_env

    names = _check_tasks(task_names)
    if n < 1 or tol < 0:
        raise ReportError(f"--n {n} (≥ 1), --tol {tol} (≥ 0): out of range")
    path = Path(out) if out else _results_dir(results) / "keyframes_agreement.json"
    res: dict = {"n": n, "base_seed": seed, "tol": tol, "setting": "id@id",
                 "command": command or f"bench report keyframes --n {n} --seed {seed} --tol {tol}",
                 "git_rev": _keyframes_rev(),
                 "keyframes_md5": hashlib.md5((REPO / "bench" / "keyframes.py").read_bytes()).hexdigest(),
                 "thresholds": {k: float(getattr(kf, k)) for k in KEYFRAME_THRESHOLDS}, "tasks": {}}
    for task in names:
        env = make_env(task, "id")
        t0 = time.time()
        episodes, totals, offsets = [], {"labelled": 0, "detected": 0, "matched": 0}, []
        per_kind: dict[str, dict[str, int]] = {}
        for i in range(n):
            rec = expert_episode(env, task, i, seed)
            det = kf.detect(rec["ee"], rec["width"])
            lab = kf.expert_labels(rec["stage"], rec["kind"])
            score = kf.agreement(det, lab, tol=tol)
            for k in totals:
                totals[k] += score[k]
            offsets += score["offsets"]
            for kind, c in score["by_kind"].items():
                acc = per_kind.setdefault(kind, {"labelled": 0, "detected": 0, "matched": 0})
                for k in acc:
                    acc[k] += c[k]
            episodes.append({"index": i, "steps": rec["steps"], "expert_success": rec["success"],
                             "n_stages_labelled": len(lab.stage_bounds) + 1, "n_stages_detected": len(det.stage_bounds) + 1,
                             "fraction": score["fraction"], "missed": score["missed"], "extra": score["extra"],
                             "labels": _segments(lab), "detected": _segments(det)})
        env.close()
        frac = totals["matched"] / max(totals["labelled"], 1)
        perfect = sum(e["fraction"] == 1.0 for e in episodes)
        res["tasks"][task] = {"fraction": frac, **totals, "by_kind": per_kind, "episodes_all_matched": perfect,
                              "mean_abs_offset": float(np.mean(np.abs(offsets))) if offsets else None,
                              "offset_histogram": {str(k): offsets.count(k) for k in sorted(set(offsets))},
                              "stage_count_correct": sum(e["n_stages_labelled"] == e["n_stages_detected"] for e in episodes),
                              "expert_successes": sum(e["expert_success"] for e in episodes),
                              "wall_s": round(time.time() - t0, 1), "per_episode": episodes}
        kinds = "  ".join(f"{k} {c['matched']}/{c['labelled']}" for k, c in per_kind.items())
        echo(f"{task:14s} agreement ±{tol}: {frac:6.1%}  ({totals['matched']}/{totals['labelled']} labelled matched, "
             f"{totals['detected'] - totals['matched']} extra)  {kinds}  all-matched episodes {perfect}/{n}")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(res, indent=1))  # rewritten after each task: a crash keeps what was measured
    return path
