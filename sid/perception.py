"""Canonicalisation C(o_t; ξ) in simulation (paper §III-B, Appendix B "upstream visual modules";
docs/design.md §7): target isolation from the renderer's segmentation, a segmentation-corruption model
standing in for SAM3 + XMem's errors, and a pose estimator standing in for FoundationPose.

Both noise models are fixed here, before any SID evaluation, and every record names the mode
(``noisy-oracle`` or ``icp``). They were written from what the paper's real modules get wrong, not
tuned on results:

Segmentation corruption (ON in ``clutter`` and ``dynamic``; per query, from the episode's rng):
- erosion of the target mask by 0–2 pixels (mask boundaries of a real segmenter are ragged); the
  mask is rebuilt from the segment's points (:func:`segment_pixels`, which undoes the renderer's mm
  truncation: projected as they are, the points left holes in the mask and the erosion removed up to
  2.5× its stated width from the teapot; experiments/erosion_fix/);
- with probability 0.3 a missing fragment: the target points within 1–2.5 cm of a random target
  point are dropped (a part the mask misses);
- stray points: 0–5 % of the target's count added from the other segments' points within 3 cm of
  a target point (mask bleeding into neighbours; :func:`points_near`, not a sphere about the
  centroid, which for pnp_box's box reaches the pick object 10 cm away; experiments/stray_fix/);
- confusion with a same-size distractor: a tracker that drifts onto a look-alike. A confusion starts
  with probability 0.02 per query while a look-alike *of the queried object* is in view
  (``EpisodeContext.lookalike_of``, from ``bench.object_model.lookalike_targets``: not any look-alike,
  or pnp_box's box could drift onto the 2.5 cm cube
  that imitates the pick object; experiments/lookalike_fix/) and lasts a geometric number of
  queries (mean 5). While confused the target segment *and* the pose estimate are the distractor's.

Noisy-oracle pose estimator (returns (T^c_obj or None, score)):
- ground truth of one query ago (one query of latency; the first query of a key sees the
  current): one control step while a stage queries every step, but the first query after a stretch
  without queries sees the object, in the camera frame, where it was at the previous one (a one-step
  latency instead changed no outcome in pour_water ``dynamic``, experiments/dynamic_split/);
- the visible fraction v = n·z² / (n_ref·z_ref²) (the current segment's pixel count normalised by
  the object's current depth z, against the object's count at the demos' first frame); score = min(1, v);
- dropout (no pose) when v < 0.3;
- noise: position N(0, σ_t²) per axis and a rotation of angle ~ N(0, σ_r²) about a uniform axis,
  σ_t = 3 mm, σ_r = 2° at 30 cm and full visibility, both × (z / 0.3 m) × (1 + 2·(1 − min(1, v))).

ICP pose estimator (``icp``; returns (T^c_obj or None, score = fitness)): the (possibly corrupted)
segment registered to the object's model points (:meth:`bench.contract.EpisodeContext.object_model`,
articulated parts at their current joint pose) by point-to-point ICP (:mod:`sid.registration`):
- no pose when fewer than 30 segment points are visible;
- the first query of a key, and any query whose tracked fit has fitness < 0.7, registers from no
  initial pose: 12 yaws about the world's up direction in the camera frame (from the arm's
  kinematics; the objects stand on the table) × 3 heights of the segment's centroid on the model,
  a short ICP from each, the 6 best refined; all updates turn about the up axis only (4-DoF).
  Otherwise it tracks from the last estimate. Fitness: the fraction of the segment within 5 mm of
  the model.
- nothing else is added: its errors are the registration's own (symmetric objects flip, partial
  views slide, a confused segment is fitted as if it were the target).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from sid.registration import global_fit, icp, rotation_hypotheses
from tasks.geometry import inv, so3_exp

ESTIMATORS = ("noisy-oracle", "icp")


@dataclass(frozen=True)
class CorruptionModel:
    erosion_px: tuple[int, int] = (0, 2)
    p_fragment: float = 0.3
    fragment_radius: tuple[float, float] = (0.01, 0.025)
    stray_frac: tuple[float, float] = (0.0, 0.05)
    stray_radius: float = 0.03
    p_confuse: float = 0.02
    confuse_mean_len: float = 5.0


@dataclass(frozen=True)
class NoisyOracleModel:
    sigma_t: float = 0.003
    sigma_r: float = np.deg2rad(2.0)
    z_ref: float = 0.3
    occlusion_gain: float = 2.0
    dropout_below: float = 0.3


@dataclass(frozen=True)
class IcpModel:
    n_model: int = 16384  # model points (≈ 4 mm apart on the box)
    max_points: int = 400  # segment points used per query (a random subset)
    min_points: int = 30  # fewer visible → no pose
    n_hypotheses: int = 12  # yaws about the up direction tried by a registration from no initial pose (× 3 heights)
    coarse: tuple = ((10, 0.05), (10, 0.02))  # (iterations, max correspondence distance m) per phase
    fine: tuple = ((20, 0.02), (60, 0.01), (20, 0.005))
    track: tuple = ((10, 0.02), (20, 0.01), (10, 0.005))
    reinit_below: float = 0.7  # tracked fitness below this → register from scratch


def segment_pixels(points: np.ndarray, K: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Each back-projected point's pixel (u, v), recovered by projecting it again.

    The CPU renderer's positions are int16 millimetres truncated toward zero
    (:func:`tasks.perception.capture`): that moves a point up to 1 mm toward the camera's axes, up to
    0.6 px at the wrist camera's 34 cm, and projected as they are a third of a teapot's points leave
    their pixel for a neighbour's (``experiments/erosion_fix/erosion_check.py``). Points on
    the mm grid are therefore moved half a millimetre back out before projecting (positions off the
    grid as they are; how the GPU renderer quantises was not measured). A
    coordinate within 1 mm of an axis still reads 0 from either side of it, so two points can land
    on one pixel: the second goes to the free 8-neighbour whose centre is nearest its projection
    (the pixel row or column it came from)."""
    p = np.asarray(points, dtype=np.float64)
    mm = p * 1000.0
    if np.all(np.abs(mm - np.round(mm)) < 1e-3):
        p = p + 0.0005 * np.sign(np.round(mm))
    z = np.maximum(p[:, 2], 1e-6)
    uf, vf = K[0, 0] * p[:, 0] / z + K[0, 2], K[1, 1] * p[:, 1] / z + K[1, 2]
    u = np.clip(np.floor(uf).astype(int), 0, size - 1)
    v = np.clip(np.floor(vf).astype(int), 0, size - 1)
    flat = v * size + u
    _, first = np.unique(flat, return_index=True)
    if len(first) < len(flat):
        # one point at a time, in index order (a moved point takes its pixel from the later ones), on
        # Python ints: numpy scalars made this loop 60 % of a dynamic episode
        taken = np.zeros(size * size, bool)
        taken[flat[first]] = True
        taken = bytearray(taken.tobytes())
        dup = np.setdiff1d(np.arange(len(flat)), first)
        for i, ui, vi, fu, fv in zip(dup.tolist(), u[dup].tolist(), v[dup].tolist(), uf[dup].tolist(), vf[dup].tolist(),
                                     strict=True):
            best, best_d = None, 0.0
            for du, dv in _NEIGHBOURS:  # the first of equally near free neighbours wins
                x, y = ui + du, vi + dv
                if 0 <= x < size and 0 <= y < size and not taken[y * size + x]:
                    d = (fu - ui - du - 0.5) ** 2 + (fv - vi - dv - 0.5) ** 2
                    if best is None or d < best_d:
                        best, best_d = (x, y), d
            if best is not None:
                u[i], v[i] = best
                taken[best[1] * size + best[0]] = 1
    return u, v


_NEIGHBOURS = tuple((du, dv) for dv in (-1, 0, 1) for du in (-1, 0, 1))


def segment_mask(points: np.ndarray, K: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The segment's pixel mask (size, size) rebuilt from its points, and each point's (u, v)."""
    u, v = segment_pixels(points, K, size)
    mask = np.zeros((size, size), bool)
    mask[v, u] = True
    return mask, u, v


def erode_segment(points: np.ndarray, K: np.ndarray, size: int, radius: int) -> np.ndarray:
    """Mask (N,) of the segment's points that survive eroding its pixel mask by ``radius`` pixels.
    The points are the segment's pixels back-projected, so projecting them recovers the mask
    (:func:`segment_mask`)."""
    if radius <= 0 or len(points) == 0:
        return np.ones(len(points), bool)
    mask, u, v = segment_mask(points, K, size)
    eroded = ndimage.binary_erosion(mask, structure=np.ones((2 * radius + 1, 2 * radius + 1), bool))
    return eroded[v, u]


@dataclass
class SegmentCorruptor:
    """The segmentation-corruption model of the module docstring; one per episode (it keeps the
    confusion state across queries)."""

    model: CorruptionModel
    rng: np.random.Generator
    confused_left: int = 0
    confused_with: int | None = None
    events: dict = field(default_factory=lambda: {"confusions": 0, "confused_queries": 0})

    def __call__(self, target: np.ndarray, others: np.ndarray, lookalikes: dict[int, np.ndarray], K: np.ndarray,
                 size: int) -> tuple[np.ndarray, int | None]:
        """Corrupt the target segment ``target`` (N, 3). ``others``: points of the other segments
        (M, 3); ``lookalikes``: visible look-alike distractors {index: points}. Returns the
        corrupted segment and the distractor index it was confused with (or None)."""
        m, rng = self.model, self.rng
        if self.confused_left > 0 and self.confused_with not in lookalikes:
            self.confused_left = 0
        if self.confused_left == 0 and lookalikes and rng.random() < m.p_confuse:
            self.confused_with = int(rng.choice(sorted(lookalikes)))
            self.confused_left = int(rng.geometric(1.0 / m.confuse_mean_len))
            self.events["confusions"] += 1
        if self.confused_left > 0:
            self.confused_left -= 1
            self.events["confused_queries"] += 1
            seg, which = lookalikes[self.confused_with], self.confused_with
        else:
            seg, which = target, None
        seg = seg[erode_segment(seg, K, size, int(rng.integers(m.erosion_px[0], m.erosion_px[1] + 1)))]
        if len(seg) and rng.random() < m.p_fragment:
            c = seg[rng.integers(len(seg))]
            seg = seg[np.linalg.norm(seg - c, axis=1) > rng.uniform(*m.fragment_radius)]
        n_stray = int(rng.uniform(*m.stray_frac) * len(seg))
        if n_stray and len(others) and len(seg):
            near = points_near(others, seg, m.stray_radius)
            if len(near):
                seg = np.concatenate([seg, near[rng.integers(len(near), size=n_stray)]])
        return seg, which


def points_near(points: np.ndarray, segment: np.ndarray, radius: float) -> np.ndarray:
    """The ``points`` within ``radius`` of some point of ``segment`` (where a mask bleeds into its
    neighbours). Not a sphere about the segment's centroid (its extent + 3 cm): for pnp_box's box
    that holds the pick object 10 cm away, not the box's neighbourhood."""
    lo, hi = segment.min(0) - radius, segment.max(0) + radius
    cand = points[((points >= lo) & (points <= hi)).all(1)]  # a box prefilter: most queries have none near
    if not len(cand):
        return cand
    return cand[cKDTree(segment).query(cand, distance_upper_bound=radius)[0] <= radius]


def visible_fraction(n_points: int, depth: float, n_ref: float, z_ref: float) -> float:
    """Pixel count normalised by depth (a surface's pixel count falls as 1/z²) against a reference view."""
    if n_ref <= 0:
        return 0.0
    return float(n_points * depth**2 / (n_ref * z_ref**2))


@dataclass
class NoisyOraclePose:
    """The noisy-oracle estimator of the module docstring; one per episode (it keeps the latency)."""

    model: NoisyOracleModel
    rng: np.random.Generator
    _last: dict = field(default_factory=dict)

    def __call__(self, key: str, T_true: np.ndarray, n_points: int, n_ref: float, z_ref: float) -> tuple[np.ndarray | None, float]:
        m, rng = self.model, self.rng
        T_seen = self._last.get(key, T_true)
        self._last[key] = np.array(T_true, dtype=np.float64)
        # visibility and noise from the segment being estimated now: its count with its own depth.
        # With the lagged pose's depth, after a stretch without queries of the key (pnp_box's box, seen
        # close at the flap's end, queried again from the look pose for the place) v was (z_then /
        # z_now)² too small and the pose dropped out (0.22 for a true 0.87; SIDConfig.perception_rev 2).
        z = float(max(T_true[2, 3], 0.05))
        v = visible_fraction(n_points, z, n_ref, z_ref)
        score = min(1.0, v)
        if v < m.dropout_below:
            return None, score
        scale = (z / m.z_ref) * (1.0 + m.occlusion_gain * (1.0 - score))
        T = np.array(T_seen, dtype=np.float64)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        T[:3, :3] = so3_exp(axis * rng.normal(0.0, m.sigma_r * scale)) @ T[:3, :3]
        T[:3, 3] += rng.normal(0.0, m.sigma_t * scale, size=3)
        return T, score


@dataclass
class IcpPose:
    """The icp estimator of the module docstring; one per episode (it keeps the track).
    ``models(key, n)``: n model points (n, 3) of the key in its own frame."""

    model: IcpModel
    models: Callable[[str, int], np.ndarray]
    rng: np.random.Generator
    _track: dict = field(default_factory=dict)  # key → last camera → object transform
    _trees: dict = field(default_factory=dict)  # key → (model points, k-d tree)
    events: dict = field(default_factory=lambda: {"icp_registrations": 0})

    def _tree(self, key: str) -> tuple[np.ndarray, cKDTree]:
        pts = np.asarray(self.models(key, self.model.n_model), dtype=np.float64)
        if key not in self._trees or not np.array_equal(self._trees[key][0], pts):  # an articulated part moved
            self._trees[key] = (pts, cKDTree(pts))
        return self._trees[key]

    def __call__(self, key: str, seg: np.ndarray, up: np.ndarray | None = None) -> tuple[np.ndarray | None, float]:
        """``up``: the world's up direction in the camera frame (objects stand upright), or None."""
        m = self.model
        if len(seg) < m.min_points:
            return None, 0.0
        seg = np.asarray(seg, dtype=np.float64)
        if len(seg) > m.max_points:
            seg = seg[self.rng.choice(len(seg), m.max_points, replace=False)]
        pts, tree = self._tree(key)
        upright = up is not None
        fit = icp(tree, pts, seg, self._track[key], m.track, upright) if key in self._track else None
        if fit is None or fit.fitness < m.reinit_below:
            self.events["icp_registrations"] += 1
            g = global_fit(tree, pts, seg, rotation_hypotheses(m.n_hypotheses, up), m.coarse, m.fine, upright=upright)
            if fit is None or (g.fitness, -g.rmse) > (fit.fitness, -fit.rmse):
                fit = g
        self._track[key] = fit.A
        return inv(fit.A), fit.fitness


def _up_in_camera(obs: dict) -> np.ndarray | None:
    """The robot base's z (the world's up) in the wrist camera frame, from the arm's kinematics:
    T^b_c = T^b_ee · T^{ee}_c."""
    if "proprio" not in obs:
        return None
    R_b_c = np.asarray(obs["proprio"]["ee_pose"], np.float64)[:3, :3] @ np.asarray(obs["wrist_cloud"]["T_ee_c"], np.float64)[:3, :3]
    return R_b_c.T @ np.array([0.0, 0.0, 1.0])


@dataclass
class Canonical:
    """What canonicalisation returns for one query: the policy's input segments and the field's state."""

    target: np.ndarray  # (N, 3) target-segment points, camera frame (possibly corrupted)
    hand: np.ndarray  # (M, 3) gripper points and a grasped object's, camera frame
    x: np.ndarray | None  # estimated T^c_obj of the stage's object (None: no pose)
    score: float  # pose confidence
    grasped: bool  # the stage's object is in the gripper (the field is refused)
    confused: bool = False


class Canonicaliser:
    """C(o_t; ξ) for one episode: ξ = the stage's object key."""

    def __init__(self, labels_ref: dict[str, tuple[float, float]], corrupt: bool, rng: np.random.Generator,
                 perception: str = "noisy-oracle",
                 corruption: CorruptionModel | None = None, oracle: NoisyOracleModel | None = None,
                 models: Callable[[str, int], np.ndarray] | None = None, icp_model: IcpModel | None = None,
                 lookalike_of: Sequence[str | None] = ()):
        if perception not in ESTIMATORS:
            raise KeyError(f"unknown perception mode {perception!r}; choose from {', '.join(ESTIMATORS)}")
        if perception == "icp" and models is None:
            raise ValueError("the icp pose estimator needs the object models (EpisodeContext.object_model)")
        self.refs = labels_ref  # object key → (n_ref points, z_ref) of its view in the demos' first frame
        self.lookalike_of = list(lookalike_of)  # per active distractor: the key it imitates, or None
        self.corruptor = SegmentCorruptor(corruption or CorruptionModel(), rng) if corrupt else None
        self.oracle = NoisyOraclePose(oracle or NoisyOracleModel(), rng)
        self.icp = IcpPose(icp_model or IcpModel(), models, rng) if perception == "icp" else None
        self.pose_errors: list[float] = []  # ‖t̂ − t‖ (m) of every pose returned, against the true target's

    def __call__(self, obs: dict, key: str) -> Canonical:
        wc, poses = obs["wrist_cloud"], obs["object_poses"]
        labels = list(wc["labels"])
        k = labels.index(key)
        pts, lab = wc["points"], wc["label"]
        grasped_key = wc["grasped"]
        hand_mask = lab == labels.index("gripper")
        if grasped_key is not None:
            hand_mask |= lab == labels.index(grasped_key)
        target = pts[lab == k] if grasped_key != key else np.zeros((0, 3), np.float32)
        confused = None
        if self.corruptor is not None and grasped_key != key:
            others = pts[(lab != k) & ~hand_mask]
            lookalikes = self._lookalikes(wc, key)
            if "distractor_points" in wc and len(wc["distractor_points"]):
                others = np.concatenate([others, wc["distractor_points"]])
            target, confused = self.corruptor(target, others, lookalikes, poses["K"], _image_size(poses["K"]))
        if self.icp is not None:
            x, score = self.icp(key, target, _up_in_camera(obs))
        else:
            T_true = poses["objects"][key] if confused is None else poses["distractors"][confused]
            n_ref, z_ref = self.refs.get(key, (0.0, 0.3))
            x, score = self.oracle(key, T_true, len(target), n_ref, z_ref)
        if x is not None:  # a diagnostic for the records only: nothing reads it back
            self.pose_errors.append(float(np.linalg.norm(x[:3, 3] - poses["objects"][key][:3, 3])))
        return Canonical(target=target, hand=pts[hand_mask], x=x, score=score, grasped=grasped_key == key,
                         confused=confused is not None)

    def pose_error_stats(self) -> dict:
        """The estimator's position error over the episode's queries (mm), for the record."""
        e = np.asarray(self.pose_errors) * 1000.0
        if not len(e):
            return {"pose_queries": 0}
        return {"pose_queries": int(len(e)), "pose_err_mm_median": round(float(np.median(e)), 2),
                "pose_err_mm_p90": round(float(np.percentile(e, 90)), 2), "pose_err_over_1cm": round(float((e > 10).mean()), 3)}

    def _lookalikes(self, wc: dict, key: str) -> dict[int, np.ndarray]:
        """The visible look-alikes of ``key`` {active distractor index: points}."""
        if "distractor_points" not in wc:
            return {}
        out = {}
        for i in np.flatnonzero(wc["distractor_lookalike"]):
            if i >= len(self.lookalike_of) or self.lookalike_of[i] != key:
                continue
            p = wc["distractor_points"][wc["distractor_label"] == i]
            if len(p) >= 20:
                out[int(i)] = p
        return out


def _image_size(K: np.ndarray) -> int:
    return int(round(2 * K[0, 2]))
