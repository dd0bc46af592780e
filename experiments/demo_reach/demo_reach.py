"""Can the arm follow the demos' object-relative path at an episode's placement? A kinematic check.

    .venv/bin/python experiments/demo_reach/demo_reach.py --task pour_water [--setting ood] [--stream S] [--trials 50]
                                                          [--seed 1000] [--every 3] [--yaws 24]
                                                          [--segment policy|approach] [--method sid-closed[:hash]]
                                                          [--file records.jsonl]

SID's field brings the wrist camera to the demos' pose relative to the stage's object, and its
policy then repeats the demos' egocentric motion; so at a new placement it asks the arm for the
demos' path moved rigidly with that object. For each episode of (task, setting, stream, base seed) —
the episode seeds ``bench run`` uses — this resets the scene and, for each stage and each of the
method's demos, maps the demo's commanded TCP targets of the stage's policy segment (SID's own cut,
:func:`sid.data.load_frames`: from the end of the reaching to the stage's termination, every
``--every``-th step; ``--segment approach``: the reaching before it, whose states are the field's
targets) through T^b_obj(new) · T^b_obj(demo at the hand-over)⁻¹, and walks them through
the controller's own IK from the look posture (:func:`bench.reach.targets_miss`). A path is "in
reach" when every target is within the controller's IK tolerance (the same one that logs the
episodes' ``ik_failures``). For an object symmetric about its z axis (``symmetries`` "z") the field
may end anywhere around it: the path is also tried turned about the object's axis by ``--yaws``
equal steps, and the one the field would pick (the turn whose hand-over TCP orientation is nearest
the look pose's) is reported next to the best one.

It reads the object's pose at reset, so a stage's object that an earlier stage moves (a grasped
object placed and re-grasped) is checked where it started; with ``--method`` each episode's
outcome per stage is joined from that method's records (selected as ``bench compare`` does, bench.analysis).
Needs the method's 2-demo set in the cache (``bench demos --task T --n 2``, or any ``bench train``).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def rot_z(phi: float) -> np.ndarray:
    from tasks.geometry import so3_exp

    T = np.eye(4)
    T[:3, :3] = so3_exp([0.0, 0.0, phi])
    return T


def demo_paths(frames, stage: int, key_index: int, every: int, segment: str = "policy") -> list[tuple[np.ndarray, np.ndarray]]:
    """Per demo: (T^b_obj at the stage's hand-over, the commanded TCP targets (n, 4, 4) in the robot
    base of the stage's ``segment``: "policy" (hand-over → termination) or "approach" (the reaching,
    whose states are the field's targets X_demo; the object is still in place there)."""
    out = []
    for seg in (s for s in frames.segments if s.stage == stage):
        ee, rel = frames.ee[seg.demo], frames.actions[seg.demo]
        r = seg.reach_end
        T_obj = ee[r] @ frames.T_ee_c[seg.demo] @ frames.obj_in_cam[seg.demo][r, key_index]
        a, b = (r, seg.end) if segment == "policy" else (seg.start, r)
        steps = list(range(a, b + 1, every)) + [b]
        out.append((T_obj, np.stack([ee[t] @ rel[t] for t in sorted(set(steps))])))
    return out


def moved_path(T_new: np.ndarray, T_obj: np.ndarray, targets: np.ndarray, phi: float = 0.0) -> np.ndarray:
    """The targets carried rigidly from the object's demo pose to its new one, turned by ``phi`` about
    the object's own z axis first (all in the robot base)."""
    return T_new @ rot_z(phi) @ np.linalg.inv(T_obj) @ targets


def worst_miss(env, targets: np.ndarray, q_start: np.ndarray) -> tuple[float, float]:
    """The largest position (m) and rotation (rad) miss of :func:`bench.reach.targets_miss` on a path."""
    from bench.reach import targets_miss

    m = targets_miss(env, ((str(j), T) for j, T in enumerate(targets)), q_start)
    return max(x[1] for x in m), max(x[2] for x in m)


def main() -> int:
    from bench.log import quiet_maniskill

    quiet_maniskill()
    import tasks
    from bench.analysis import CellQuery, RecordsError, add_cell_arguments, load_side
    from bench.contract import DemoRequest
    from bench.demos import find_demo_set
    from bench.episode import make_env
    from bench.seeding import episode_seed
    from sid.data import load_frames
    from tasks.geometry import rotation_angle
    from tasks.robot import IK_POS_TOL, IK_ROT_TOL

    def in_tolerance(miss: tuple[float, float]) -> bool:
        return miss[0] < IK_POS_TOL and miss[1] < IK_ROT_TOL

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_cell_arguments(ap)
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--every", type=int, default=3, help="check every n-th target of a path")
    ap.add_argument("--yaws", type=int, default=24, help="turns tried about a z-symmetric object's axis")
    ap.add_argument("--segment", choices=("policy", "approach"), default="policy",
                    help="which part of each stage to check: the policy's (default) or the reaching (the field's targets)")
    ap.add_argument("--method", default=None, help="join this method's outcomes per stage (name or name:hash)")
    args = ap.parse_args()
    stream = args.stream or {"id": "id", "ood": "ood"}.get(args.setting, "workspace")
    args.stream = stream
    info = tasks.get_task(args.task)
    demos = find_demo_set(args.task, DemoRequest(2, "id"))
    if demos is None:
        print(f"error: no 2-demo set of {args.task} in the cache; record it with `bench demos --task {args.task} --n 2`",
              file=sys.stderr)
        return 2
    stage_keys = [s.object_key for s in info.env_cls.stages]
    frames = load_frames(demos.h5, stage_keys)
    env = make_env(args.task, args.setting, stream)
    u = env.unwrapped
    keys = list(u.object_keys)
    outcomes: dict[int, list[bool]] = {}
    if args.method:
        try:
            cell, _ = load_side(CellQuery.from_args(args), args.method)
        except RecordsError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        outcomes = {r["trial"]: [bool(x) for x in r["stage_success"]] for r in cell.records}
    paths = [demo_paths(frames, s, keys.index(k), args.every, args.segment) for s, k in enumerate(stage_keys)]
    print(f"{args.task} {args.setting}@{stream} base seed {args.seed}, demos {demos.id}: each stage's {args.segment} path "
          f"of each demo moved with its object (IK tolerance {IK_POS_TOL * 1000:.0f} mm / {np.rad2deg(IK_ROT_TOL):.0f}°); "
          "worst miss mm/deg per demo, 'field' / 'best': the turn about a z-symmetric object the field picks / the best")
    tally: dict[tuple[int, bool], list[int]] = {}  # (stage, in reach) → [episodes, successes]
    for i in range(args.trials):
        env.reset(seed=episode_seed(args.task, args.setting, stream, i, args.seed), options={"episode_index": i})
        T_base_inv = np.linalg.inv(u.base_pose())
        q_look = u.agent.robot.get_qpos()[0].cpu().numpy().astype(np.float64)
        R_look = (T_base_inv @ u.tcp_pose())[:3, :3]
        cols = []
        for s, k in enumerate(stage_keys):
            T_new = T_base_inv @ u.object_pose(k)
            sym = info.env_cls.symmetries.get(k, "none") == "z"
            per_demo = []
            for T_obj, targets in paths[s]:
                if not sym:
                    per_demo.append({"demo": worst_miss(env, moved_path(T_new, T_obj, targets), q_look)})
                    continue
                phis = np.linspace(-np.pi, np.pi, args.yaws, endpoint=False)
                turned = {float(p): moved_path(T_new, T_obj, targets, float(p)) for p in phis}
                phi_field = min(turned, key=lambda p: rotation_angle(turned[p][0, :3, :3] @ R_look.T))
                scan = {p: worst_miss(env, path, q_look) for p, path in turned.items()}
                per_demo.append({"field": scan[phi_field], "best": min(scan.values(), key=lambda m: m[0] + 0.1 * m[1])})
            judged = "field" if sym else "demo"
            in_reach = any(in_tolerance(r[judged]) for r in per_demo)
            o = outcomes.get(i)
            if o is not None and (s == 0 or o[s - 1]):  # the stage was reached
                t = tally.setdefault((s, in_reach), [0, 0])
                t[0] += 1
                t[1] += int(o[s])
            txt = " ".join("/".join(f"{n}:{r[n][0] * 1000:.0f}mm,{np.rad2deg(r[n][1]):.0f}°" for n in r) for r in per_demo)
            cols.append(f"s{s} {'in ' if in_reach else 'OUT'} {txt}")
        out = "" if o is None else " | " + "".join("1" if x else "0" for x in o)
        print(f"{i:3d} " + "  ".join(cols) + out)
    if outcomes:
        print(f"stage successes of {args.method} among the episodes that reached the stage:")
        for (s, r), (n, ok) in sorted(tally.items()):
            print(f"  stage {s} ({stage_keys[s]}), demos' path {'in reach' if r else 'out of reach'}: {ok}/{n}")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
