"""Keyframe heuristic of the SID paper's Appendix B, on a recorded trajectory alone.

A multi-stage demo is cut into stages and, within each stage, its *reaching* (approach) segment,
the only part SID augments. The paper finds keyframes "by jointly thresholding (i) the magnitude
of pose change along the trajectory and (ii) the gripper aperture variation". Here, from the TCP
poses and gripper widths only (no expert labels):

* **rest**: the pose-change rate (net TCP translation and rotation over a 3-step window, per control
  step) is below ``V_STOP`` and ``W_STOP`` — the arm has (nearly) stopped;
* **gripper events**: runs of aperture change faster than ``GRIP_RATE`` adding up to ``GRIP_MIN``;
  an event counts as an interaction only when the arm is at rest during it (fingers pre-shaped while
  the arm travels are not);
* **dips**: local minima of the translation rate below ``V_DIP``, outside rest (waypoints the motion
  slows at without stopping);
* **stage boundaries**: between stages the robot returns to its initial look pose (``T_init``, the
  first frame, paper §B "Stage Transition"); each return that is followed by a departure is a
  boundary, placed where the next stage's reaching departs (the end of a pause at the look pose,
  else the slowest step of the visit);
* **reaching** of a stage starts at its boundary (the episode's first step for stage 0) and ends
  the step before its first interaction keyframe: the first rest or stationary gripper event after
  leaving the look pose. If that first event is a *release* (fingers opening), the descent that led
  to it was the placing motion, so reaching ends at the last dip before it (a grasp's descent, by
  contrast, is contact-free until the fingers close, and belongs to the reach).

Rates are per control step (the benchmark runs 20 Hz control); poses in metres. Every threshold
below was tuned on the scripted expert's demos of base seed 0 (episodes 0–4 of each task) only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Window (control steps) over which the net pose change is measured: long enough that sub-mm pose
# noise does not read as motion, short enough to resolve a 1-step pause.
RATE_WINDOW = 3
# Rest: net translation below 2.7 mm/step. On the seed-0 demos the pauses before an interaction
# (push, insert, tilt, grasp) bottom out at ≤ 2.4 mm/step while the pauses at the expert's
# intermediate waypoints (pre-grasp pose, above-the-flap pose) stay ≥ 3.0: 2.7 splits that gap.
V_STOP = 2.7e-3
# ... and net rotation below 1.3°/step: the pause before a pour tilt already holds the tilt's first
# step (1.05°/step on seed 0); the tail of an in-place wrist re-orientation, when the translation
# has stopped but the wrist still turns, is ≥ 1.66°/step (hang_tape's carry): 1.3 splits that gap.
W_STOP = np.deg2rad(1.3)
# Dips: local minima of the translation rate below 7 mm/step (half the 15 mm/step transit speed)
# with a rise of ≥ 1.5 mm/step on both sides; the slow-down above the box before a placing descent
# reaches 3.8–5.8 mm/step, cruising stays at 8–20.
V_DIP = 7e-3
DIP_PROMINENCE = 1.5e-3
# Gripper events: width changing faster than 0.5 mm/step for a total of ≥ 5 mm (a closing Panda
# gripper moves 15–40 mm/step; a held object's slip or contact jitter stays well below).
GRIP_RATE = 0.5e-3
GRIP_MIN = 5e-3
# Look-pose visit: TCP within 3 cm and 10° of the first frame (the expert's return tolerance is
# 1–2 cm), after having been ≥ 10 cm away; a visit with no departure of ≥ 10 cm after it is the
# episode's final settle, not a stage boundary.
LOOK_RADIUS = 0.03
LOOK_ANGLE = np.deg2rad(10.0)
AWAY_RADIUS = 0.10
# Events this close (steps) to a keyframe already kept are the same keyframe (a stop and the grasp
# that starts in it, ±1 step of noise at a threshold crossing).
MERGE_GAP = 2
# Weight of rotation against translation when a look-pose visit has no pause and the slowest step of
# it is the boundary: a 5 cm lever (1°/step of wrist rotation counts like 0.9 mm/step of translation).
ROT_LEVER = 0.05


@dataclass
class Segmentation:
    """Keyframes of one trajectory (step indices into it).

    ``stage_bounds``: the step each stage after the first begins at (``len + 1`` stages);
    ``reach``: per stage, the first and last step of its reaching (approach) segment;
    ``keyframes``: every keyframe found (sorted, unique), a superset of the two above."""

    keyframes: list[int] = field(default_factory=list)
    stage_bounds: list[int] = field(default_factory=list)
    reach: list[tuple[int, int]] = field(default_factory=list)


def pose_rates(ee_poses: np.ndarray, window: int = RATE_WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """Per-step net translation (m/step) and rotation (rad/step) rates, shape (T,) each.

    Rate ``t`` is the net pose change from step ``t-⌊(w-1)/2⌋`` to ``t+⌊w/2⌋+1`` divided by the steps
    between (``w`` = 3: from ``t-1`` to ``t+2``), i.e. centred on the motion from ``t`` to ``t+1``
    (clipped at the ends)."""
    T = len(ee_poses)
    t = np.arange(T)
    lo = np.clip(t - (window - 1) // 2, 0, T - 1)
    hi = np.clip(t + window // 2 + 1, 0, T - 1)
    span = np.maximum(hi - lo, 1)
    p, R = ee_poses[:, :3, 3], ee_poses[:, :3, :3]
    v = np.linalg.norm(p[hi] - p[lo], axis=1) / span
    return v, _angle(R[lo], R[hi]) / span


def gripper_events(gripper_width: np.ndarray, rate: float = GRIP_RATE, min_change: float = GRIP_MIN) -> list[tuple[int, int, int]]:
    """Aperture changes as ``(onset, end, sign)``: ``onset`` is the step whose action starts the
    change (width[onset+1] differs), ``end`` the last step of it, sign −1 closing, +1 opening."""
    dw = np.diff(np.asarray(gripper_width, dtype=float))
    events = []
    for sign in (-1, 1):
        moving = sign * dw > rate
        for a, b in _runs(moving):
            if sign * (gripper_width[b + 1] - gripper_width[a]) >= min_change:
                events.append((a, b + 1, sign))
    return sorted(events)


def detect(ee_poses: np.ndarray, gripper_width: np.ndarray, *, v_stop: float = V_STOP, w_stop: float = W_STOP,
           v_dip: float = V_DIP, dip_prominence: float = DIP_PROMINENCE, grip_rate: float = GRIP_RATE,
           grip_min: float = GRIP_MIN, look_radius: float = LOOK_RADIUS, look_angle: float = LOOK_ANGLE,
           away_radius: float = AWAY_RADIUS) -> Segmentation:
    """Segment a trajectory of TCP poses ``(T, 4, 4)`` (robot base or world frame; only relative
    poses matter) and gripper widths ``(T,)`` (m) into stages and per-stage reaching segments."""
    ee = np.asarray(ee_poses, dtype=float)
    width = np.asarray(gripper_width, dtype=float)
    T = len(ee)
    if T < 2:
        return Segmentation([0] if T else [], [], [(0, 0)] if T else [])
    v, w = pose_rates(ee)
    rest = (v < v_stop) & (w < w_stop)
    rest_runs = _runs(rest)
    dips = [d for d in _valleys(v, v_dip, dip_prominence) if not rest[d]]  # slow-downs, not stops
    grips = [(a, b, s) for a, b, s in gripper_events(width, grip_rate, grip_min)
             if rest[a:min(b + 1, a + 4)].any()]  # the arm is at rest while the fingers move

    # Stage boundaries: returns to the look pose (the first frame) followed by a departure.
    d_pos = np.linalg.norm(ee[:, :3, 3] - ee[0, :3, 3], axis=1)
    d_rot = _angle(np.broadcast_to(ee[0, :3, :3], ee[:, :3, :3].shape), ee[:, :3, :3])
    near = (d_pos < look_radius) & (d_rot < look_angle)
    slow = v + ROT_LEVER * w
    start = 0
    if near[0] and rest[0]:  # idle frames before the first motion: reaching starts at the departure
        start = _runs(rest)[0][1]
    bounds = []
    last = start
    for a, b in _runs(near):
        if a == 0:
            continue
        if d_pos[last:a].max(initial=0.0) < away_radius or d_pos[b:].max(initial=0.0) < away_radius:
            continue  # never left, or never leaves again (the final settle)
        paused = _runs(rest[a:b + 1])
        # where the next stage departs: the end of a pause at the look pose, else the slowest step
        k = a + (paused[-1][1] if paused else int(np.argmin(slow[a:b + 1])))
        bounds.append(k)
        last = k

    # Reaching per stage: from its start to the step before its first interaction keyframe.
    starts = [start, *bounds]
    ends = [*bounds, T]
    reach, interactions = [], []
    for s0, s1 in zip(starts, ends, strict=True):
        own = next((r for r in rest_runs if r[0] <= s0 + 1 <= r[1] + 1), None)  # the pause at the look pose
        after = own[1] + 1 if own else s0 + 1
        cands = [(r[0], 0) for r in rest_runs if after <= r[0] < s1]
        cands += [(g[0], g[2]) for g in grips if after <= g[0] < s1]
        if not cands:
            reach.append((s0, s1 - 1))
            continue
        k, _ = min(cands)
        # is the first interaction a release (an opening that starts within the stop at k)?
        release = any(g[2] > 0 and k <= g[0] <= _run_end(rest_runs, k) + 1 for g in grips if after <= g[0] < s1)
        if release:
            before = [d for d in dips if s0 + 1 < d < k - 1]
            if before:
                k = before[-1]
        interactions.append(k)
        reach.append((s0, max(s0, k - 1)))

    keyframes = [start, *bounds, *interactions]  # the structural ones, then the other events not already there
    for k in sorted({*(g[0] for g in grips), *(r[0] for r in rest_runs), *dips}):
        if min(abs(k - j) for j in keyframes) > MERGE_GAP:
            keyframes.append(k)
    return Segmentation(sorted({int(k) for k in keyframes}), [int(b) for b in bounds], [(int(a), int(b)) for a, b in reach])


def expert_labels(stage: np.ndarray, kind: np.ndarray) -> Segmentation:
    """The reference segmentation from the scripted expert's per-step labels (``ScriptedExpert.label()``
    recorded before each action): ``stage`` (T,) int, ``kind`` (T,) in approach | interact | return.

    A *return* phase (back to the look pose) carries the index of the stage it closes, so a stage
    begins at its first approach step, right where the return ends: ``stage_bounds`` are the steps at
    which the stage index changes. A stage's reach is its first contiguous run of ``approach`` steps
    (first, last); the return before it is excluded, as the paper excludes it from approach segments."""
    stage = np.asarray(stage)
    kind = np.asarray(kind).astype(str)
    T = len(stage)
    bounds = [int(t) for t in range(1, T) if stage[t] != stage[t - 1]]
    reach = []
    for s0, s1 in zip([0, *bounds], [*bounds, T], strict=True):
        runs = _runs(kind[s0:s1] == "approach")
        if runs:
            reach.append((s0 + runs[0][0], s0 + runs[0][1]))
    keyframes = sorted({0, *bounds, *(r[0] for r in reach), *(r[1] + 1 for r in reach if r[1] + 1 < T)})
    return Segmentation([int(k) for k in keyframes], bounds, [(int(a), int(b)) for a, b in reach])


def agreement(detected: Segmentation, labels: Segmentation, tol: int = 3) -> dict:
    """How many labelled boundaries a detected one of the same kind matches within ±``tol`` steps.

    Kinds: ``stage_bound``, ``reach_start``, ``reach_end``; each detected boundary matches at most one
    labelled one (maximum one-to-one matching; greedy in time order is optimal on a line). Returns
    ``fraction`` (matched / labelled, None when nothing is labelled), ``labelled``, ``detected``,
    ``matched``, ``missed``, ``extra``, the same per kind under ``by_kind``, and ``offsets``
    (detected − labelled of each match)."""
    def kinds(s: Segmentation) -> dict[str, list[int]]:
        return {"stage_bound": list(s.stage_bounds), "reach_start": [r[0] for r in s.reach], "reach_end": [r[1] for r in s.reach]}

    det, lab = kinds(detected), kinds(labels)
    by_kind, offsets = {}, []
    for name in lab:
        pairs = _match(lab[name], det[name], tol)
        offsets += [d - label for label, d in pairs]
        n_l, n_d, n_m = len(lab[name]), len(det[name]), len(pairs)
        by_kind[name] = {"labelled": n_l, "detected": n_d, "matched": n_m, "missed": n_l - n_m, "extra": n_d - n_m}
    tot = {k: sum(c[k] for c in by_kind.values()) for k in ("labelled", "detected", "matched", "missed", "extra")}
    frac = tot["matched"] / tot["labelled"] if tot["labelled"] else None
    return {"fraction": frac, **tot, "by_kind": by_kind, "offsets": offsets}


# ---------------------------------------------------------------------------------- helpers
def _match(labelled: list[int], detected: list[int], tol: int) -> list[tuple[int, int]]:
    """Maximum one-to-one matching of points within ±tol: labelled in time order, each takes the
    earliest unused detected point in its window (optimal for equal-width windows on a line)."""
    free = sorted(detected)
    used = [False] * len(free)
    pairs = []
    for x in sorted(labelled):
        for j, d in enumerate(free):
            if not used[j] and x - tol <= d <= x + tol:
                used[j] = True
                pairs.append((x, d))
                break
    return pairs


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True as (first, last) index pairs."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return []
    d = np.diff(np.r_[0, m.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), (np.flatnonzero(d == -1) - 1).tolist(), strict=True))


def _run_end(runs: list[tuple[int, int]], k: int) -> int:
    return next((b for a, b in runs if a <= k <= b), k)


def _valleys(x: np.ndarray, height: float, prominence: float) -> list[int]:
    """Local minima of ``x`` below ``height`` that the signal rises ≥ ``prominence`` above on both
    sides before it falls lower (plateaus count once, at their first step)."""
    out = []
    T = len(x)
    for t in range(T):
        if x[t] >= height or (t > 0 and x[t - 1] <= x[t]):
            continue
        u = t
        while u + 1 < T and x[u + 1] == x[t]:
            u += 1
        if u + 1 < T and x[u + 1] < x[t]:
            continue
        left = x[:t][::-1]
        stop = np.flatnonzero(left < x[t])
        lmax = left[: stop[0]].max(initial=-np.inf) if len(stop) else left.max(initial=-np.inf)
        right = x[u + 1:]
        stop = np.flatnonzero(right < x[t])
        rmax = right[: stop[0]].max(initial=-np.inf) if len(stop) else right.max(initial=-np.inf)
        if min(lmax, rmax) - x[t] >= prominence:
            out.append(t)
    return out


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Geodesic angle (rad) between rotation matrices, batched over the leading axis."""
    c = (np.einsum("...ij,...ij->...", Ra, Rb) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))
