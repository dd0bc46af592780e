"""bench.keyframes: the Appendix-B keyframe heuristic on synthetic trajectories, and its scoring."""

from __future__ import annotations

import numpy as np
import pytest

from bench.keyframes import Segmentation, agreement, detect, expert_labels

LOOK = np.array([0.0, 0.0, 0.42])
OPEN, HELD = 0.08, 0.045


def _ramp(dist: float, vmax: float, v_end: float = 0.0, n_acc: int = 4) -> list[float]:
    """Per-step speeds that accelerate, cruise at ``vmax`` and slow to ``v_end``, covering ``dist``."""
    up = [vmax * (i + 1) / (n_acc + 1) for i in range(n_acc)]
    down = [v_end + (vmax - v_end) * (n_acc - i) / (n_acc + 1) for i in range(n_acc)]
    n = max(1, round((dist - sum(up) - sum(down)) / vmax))
    v = np.array(up + [vmax] * n + down)
    return list(v * dist / v.sum())


class _Builder:
    """Builds a TCP trajectory step by step (top-down gripper, yaw may turn) and records the indices."""

    def __init__(self):
        self.p, self.yaw, self.w = [LOOK.copy()], [0.0], [OPEN]
        self.marks: dict[str, int] = {}

    @property
    def t(self) -> int:
        return len(self.p) - 1

    def move(self, goal, vmax, v_end=0.0, dyaw=0.0, n_acc=4):
        p0, goal = self.p[-1].copy(), np.asarray(goal, dtype=float)
        speeds = _ramp(np.linalg.norm(goal - p0), vmax, v_end, n_acc)
        u = (goal - p0) / np.linalg.norm(goal - p0)
        y0 = self.yaw[-1]
        for i, s in enumerate(np.cumsum(speeds)):
            self.p.append(p0 + u * s)
            self.yaw.append(y0 + dyaw * (i + 1) / len(speeds))
            self.w.append(self.w[-1])

    def hold(self, n, width=None, rate=0.015):
        for _ in range(n):
            w = self.w[-1]
            if width is not None:
                w = max(w - rate, width) if width < w else min(w + rate, width)
            self.p.append(self.p[-1].copy())
            self.yaw.append(self.yaw[-1])
            self.w.append(w)

    def poses(self) -> np.ndarray:
        T = np.tile(np.eye(4), (len(self.p), 1, 1))
        for i, (p, y) in enumerate(zip(self.p, self.yaw, strict=True)):
            c, s = np.cos(y), np.sin(y)
            T[i, :3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag([1.0, -1.0, -1.0])  # z down
            T[i, :3, 3] = p
        return T


def _pick_and_place(pause: int = 0) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """Stage 0: reach the object, close, lift, return to the look pose. Stage 1: carry (slowing over
    the target, no stop), lower, open, clear, return and settle at the look pose. ``pause``: idle
    steps at the look pose before each stage departs."""
    b = _Builder()
    b.hold(pause)
    b.marks["start"] = b.t
    obj, target = np.array([0.10, 0.15, 0.03]), np.array([0.15, -0.20, 0.12])
    b.move(obj, 0.015)  # reaching, comes to rest at the grasp pose
    b.marks["grasp"] = b.t  # the first interaction step: the gripper closes from here
    b.hold(8, width=HELD)
    b.move(obj + [0, 0, 0.12], 0.010)
    b.move(LOOK, 0.020, v_end=0.002 if not pause else 0.0)  # return
    b.hold(pause)
    b.marks["stage1"] = b.t  # back at the look pose: stage 1 departs from here
    b.move(target + [0, 0, 0.10], 0.015, v_end=0.004, dyaw=np.deg2rad(30))  # carry, slowing over the target
    b.marks["pre_place"] = b.t  # the placing descent starts here
    b.move(target, 0.008, n_acc=2)
    b.hold(6, width=OPEN)
    b.move(target + [0, 0, 0.12], 0.012)
    b.move(LOOK, 0.020)
    b.hold(10)
    return b.poses(), np.asarray(b.w), b.marks


def _noisy(ee, width, rng, sigma_p=3e-4, sigma_rot=np.deg2rad(0.05), sigma_w=5e-5):
    ee = ee.copy()
    ee[:, :3, 3] += rng.normal(0, sigma_p, (len(ee), 3))
    for i in range(len(ee)):
        a = rng.normal(0, sigma_rot, 3)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        th = np.linalg.norm(a)
        dR = np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th**2 * K @ K
        ee[i, :3, :3] = ee[i, :3, :3] @ dR
    return ee, width + rng.normal(0, sigma_w, len(width))


def test_synthetic_pick_and_place_boundaries_within_one_step():
    ee, width, m = _pick_and_place()
    seg = detect(ee, width)
    assert len(seg.stage_bounds) == 1 and abs(seg.stage_bounds[0] - m["stage1"]) <= 1
    assert len(seg.reach) == 2
    (a0, e0), (a1, e1) = seg.reach
    assert a0 == 0 and abs(e0 - (m["grasp"] - 1)) <= 1  # the grasp's contact-free descent is reaching
    assert a1 == seg.stage_bounds[0]
    assert abs(e1 - (m["pre_place"] - 1)) <= 1  # the placing descent before the release is not
    assert set(seg.stage_bounds) <= set(seg.keyframes) and all(e + 1 in seg.keyframes for _, e in seg.reach)


def test_pauses_at_the_look_pose_end_where_the_next_stage_departs():
    ee, width, m = _pick_and_place(pause=6)
    for e, w in [(ee, width), _noisy(ee, width, np.random.default_rng(0))]:
        seg = detect(e, w)
        assert abs(seg.reach[0][0] - m["start"]) <= 1
        assert len(seg.stage_bounds) == 1 and abs(seg.stage_bounds[0] - m["stage1"]) <= 1
        assert abs(seg.reach[0][1] - (m["grasp"] - 1)) <= 1 and abs(seg.reach[1][1] - (m["pre_place"] - 1)) <= 1


def test_pose_noise_below_threshold_adds_no_keyframes():
    ee, width, _ = _pick_and_place()
    clean = detect(ee, width)
    for seed in range(5):
        noisy = detect(*_noisy(ee, width, np.random.default_rng(seed)))
        assert len(noisy.keyframes) == len(clean.keyframes)
        assert np.abs(np.subtract(noisy.keyframes, clean.keyframes)).max() <= 1
        assert len(noisy.stage_bounds) == len(clean.stage_bounds) and len(noisy.reach) == len(clean.reach)
        assert np.abs(np.subtract(noisy.reach, clean.reach)).max() <= 1


def test_noisy_cruise_and_noisy_rest_have_no_events():
    rng = np.random.default_rng(0)
    b = _Builder()
    b.move(LOOK + [0.3, 0.3, -0.3], 0.015)
    arrival = b.t
    b.hold(10)
    ee, width = _noisy(b.poses(), np.asarray(b.w), rng)
    seg = detect(ee, width)
    assert seg.stage_bounds == [] and seg.reach[0][0] == 0
    assert len(seg.keyframes) == 2 and abs(seg.keyframes[1] - arrival) <= 2  # the start and the arrival only
    still = np.tile(ee[:1], (60, 1, 1))
    still, w = _noisy(still, np.full(60, OPEN), rng)
    seg = detect(still, w)
    assert seg.stage_bounds == [] and len(seg.reach) == 1


def test_pre_shaping_the_gripper_while_moving_is_not_an_interaction():
    b = _Builder()
    goal = LOOK + [0.2, 0.1, -0.3]
    b.move(goal, 0.015)
    w = np.asarray(b.w)
    w[3:8] = np.linspace(OPEN, 0.03, 5)  # fingers close to a pre-shape during the transit
    w[8:] = 0.03
    seg = detect(b.poses(), w)
    assert abs(seg.reach[0][1] - (len(w) - 1 - 1)) <= 2  # reaching still ends at the arrival


def test_expert_labels_returns_close_their_stage():
    stage = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2])
    kind = np.array(["approach", "approach", "interact", "interact", "return", "return",
                     "approach", "interact", "return", "return", "approach", "interact"])
    seg = expert_labels(stage, kind)
    assert seg.stage_bounds == [6, 10]
    assert seg.reach == [(0, 1), (6, 6), (10, 10)]
    assert seg.keyframes == [0, 2, 6, 7, 10, 11]


def test_agreement_counts_hits_misses_and_extras():
    labels = Segmentation([], [50, 100], [(0, 30), (50, 80), (100, 130)])
    detected = Segmentation([], [52, 140], [(0, 34), (49, 80), (101, 128), (150, 160)])
    s = agreement(detected, labels, tol=3)
    assert s["by_kind"]["stage_bound"] == {"labelled": 2, "detected": 2, "matched": 1, "missed": 1, "extra": 1}
    assert s["by_kind"]["reach_start"] == {"labelled": 3, "detected": 4, "matched": 3, "missed": 0, "extra": 1}
    assert s["by_kind"]["reach_end"] == {"labelled": 3, "detected": 4, "matched": 2, "missed": 1, "extra": 2}
    assert (s["labelled"], s["detected"], s["matched"], s["missed"], s["extra"]) == (8, 10, 6, 2, 4)
    assert s["fraction"] == pytest.approx(6 / 8)
    assert sorted(s["offsets"]) == [-2, -1, 0, 0, 1, 2]
    assert agreement(labels, labels)["fraction"] == 1.0
    assert agreement(detected, labels, tol=4)["by_kind"]["reach_end"]["matched"] == 3


def test_agreement_matching_is_one_to_one_and_maximal():
    one = Segmentation([], [11], [])
    assert agreement(one, Segmentation([], [10, 12], []), tol=3)["matched"] == 1  # one detection, one match
    # nearest-first would pair 14↔13 and leave 10 alone; the maximum matching pairs 10↔13, 14↔17
    s = agreement(Segmentation([], [13, 17], []), Segmentation([], [10, 14], []), tol=3)
    assert (s["matched"], s["missed"], s["extra"]) == (2, 0, 0)
    empty = agreement(Segmentation(), Segmentation())
    assert empty["fraction"] is None and empty["labelled"] == 0
