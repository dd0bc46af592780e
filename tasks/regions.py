"""The placement protocol (docs/design.md §6): workspace, ID region and OOD = workspace minus ID.

Each placed object has a :class:`Region`: a small ID box of positions × a small yaw range around its
nominal pose, inside a reachable workspace box with a wide yaw range. A placement mode says where an
episode's objects come from:

- ``id``: every object inside its ID region (the demonstration region);
- ``ood``: every object outside its ID region by a margin (≥ 5 cm in position or ≥ 20° in yaw),
  inside the workspace; the start look pose is perturbed as well. For an object declared symmetric
  about its z axis a yaw changes nothing, so it is OOD by position alone (≥ 5 cm);
- ``workspace``: anywhere in the workspace, ID included (the ``@workspace`` stream of ``dynamic`` and
  ``clutter``); the start look pose is perturbed as in ``ood``.

Placements are pure functions of a numpy RNG, so a seed fixes them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

PLACEMENT_MODES = ("id", "ood", "workspace", "nominal")  # nominal: the ID centre exactly (a reference)
OOD_POS_MARGIN = 0.05  # m outside the ID box ...
OOD_YAW_MARGIN = np.deg2rad(20.0)  # ... or this much outside the ID yaw range
LOOK_SHIFT_MAX = 0.05  # m, OOD start look-pose perturbation
LOOK_ROT_MAX = np.deg2rad(10.0)


@dataclass(frozen=True)
class Region:
    """Where one object may be placed. Positions are world xy (m) of the object's origin."""

    nominal: tuple[float, float]
    nominal_yaw: float = 0.0
    id_half: tuple[float, float] = (0.05, 0.05)  # ID box half extents (≤ 5 cm: a 10 × 10 cm box)
    id_yaw_half: float = np.deg2rad(10.0)
    workspace: tuple[float, float, float, float] = (-0.30, 0.10, -0.25, 0.25)  # xmin xmax ymin ymax
    ws_yaw_half: float = np.deg2rad(60.0)
    # why the workspace is smaller than 40 × 50 cm or ±60° (a reach limit measured with the expert), or ""
    reach_limit: str = ""

    def __post_init__(self):
        xmin, xmax, ymin, ymax = self.workspace
        if not (xmin <= self.nominal[0] - self.id_half[0] and self.nominal[0] + self.id_half[0] <= xmax
                and ymin <= self.nominal[1] - self.id_half[1] and self.nominal[1] + self.id_half[1] <= ymax):
            raise ValueError(f"ID region of {self} is not inside its workspace")

    def in_id(self, x: float, y: float, yaw: float) -> bool:
        return (abs(x - self.nominal[0]) <= self.id_half[0] + 1e-9
                and abs(y - self.nominal[1]) <= self.id_half[1] + 1e-9
                and abs(_wrap(yaw - self.nominal_yaw)) <= self.id_yaw_half + 1e-9)

    def in_workspace(self, x: float, y: float, yaw: float) -> bool:
        xmin, xmax, ymin, ymax = self.workspace
        return (xmin - 1e-9 <= x <= xmax + 1e-9 and ymin - 1e-9 <= y <= ymax + 1e-9
                and abs(_wrap(yaw - self.nominal_yaw)) <= self.ws_yaw_half + 1e-9)

    def ood_margin(self, x: float, y: float, yaw: float, symmetric: bool = False) -> tuple[float, float]:
        """(distance outside the ID box in m, angle outside the ID yaw range in rad); 0 = inside.
        ``symmetric``: the object is symmetric about its z axis, so its yaw is never outside."""
        dx = max(0.0, abs(x - self.nominal[0]) - self.id_half[0])
        dy = max(0.0, abs(y - self.nominal[1]) - self.id_half[1])
        dyaw = 0.0 if symmetric else max(0.0, abs(_wrap(yaw - self.nominal_yaw)) - self.id_yaw_half)
        return float(np.hypot(dx, dy)), float(dyaw)

    def is_ood(self, x: float, y: float, yaw: float, symmetric: bool = False) -> bool:
        dpos, dyaw = self.ood_margin(x, y, yaw, symmetric)
        return self.in_workspace(x, y, yaw) and (dpos >= OOD_POS_MARGIN - 1e-9 or dyaw >= OOD_YAW_MARGIN - 1e-9)

    def sample(self, mode: str, rng: np.random.RandomState, symmetric: bool = False) -> tuple[float, float, float]:
        if mode == "nominal":
            return (self.nominal[0], self.nominal[1], self.nominal_yaw)
        if mode == "id":
            return (self.nominal[0] + rng.uniform(-1, 1) * self.id_half[0],
                    self.nominal[1] + rng.uniform(-1, 1) * self.id_half[1],
                    self.nominal_yaw + rng.uniform(-1, 1) * self.id_yaw_half)
        xmin, xmax, ymin, ymax = self.workspace
        for _ in range(10_000):
            x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
            yaw = self.nominal_yaw + rng.uniform(-1, 1) * self.ws_yaw_half
            if mode == "workspace" or self.is_ood(x, y, yaw, symmetric):
                return float(x), float(y), float(yaw)
        raise RuntimeError("could not sample an OOD placement; the workspace is too small")


@dataclass(frozen=True)
class PlacementSpec:
    """All placed objects of a task, and how far apart their origins must be."""

    regions: dict[str, Region]
    min_separation: dict[tuple[str, str], float] = field(default_factory=dict)
    default_separation: float = 0.12
    # optional scene-validity rule on a whole placement (e.g. nothing where a lid swings open)
    validator: Callable[[dict[str, tuple[float, float, float]]], bool] | None = None

    def separation(self, a: str, b: str) -> float:
        return self.min_separation.get((a, b), self.min_separation.get((b, a), self.default_separation))


@dataclass(frozen=True)
class Placement:
    objects: dict[str, tuple[float, float, float]]  # key → (x, y, yaw)
    look_offset: tuple[tuple[float, float, float], tuple[float, float, float]]  # (shift, rotvec)
    mode: str


def sample_placement(spec: PlacementSpec, mode: str, rng: np.random.RandomState,
                     symmetries: dict[str, str] | None = None) -> Placement:
    """Sample every object's (x, y, yaw) under ``mode`` with pairwise separation, and the look pose.
    ``symmetries``: the task's object symmetries (``"z"``: OOD by position alone)."""
    if mode not in PLACEMENT_MODES:
        raise ValueError(f"unknown placement mode {mode!r}; choose from {PLACEMENT_MODES}")
    keys = list(spec.regions)
    for _ in range(5000):
        objs = {k: spec.regions[k].sample(mode, rng, (symmetries or {}).get(k) == "z") for k in keys}
        ok = all(
            np.hypot(objs[a][0] - objs[b][0], objs[a][1] - objs[b][1]) >= spec.separation(a, b)
            for i, a in enumerate(keys) for b in keys[i + 1:]
        ) and (spec.validator is None or spec.validator(objs))
        if ok:
            break
    else:
        raise RuntimeError(f"could not place {keys} apart in mode {mode}")
    if mode in ("id", "nominal"):
        look = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    else:
        shift = _uniform_ball(rng) * LOOK_SHIFT_MAX
        axis = _uniform_ball(rng)
        axis = axis / max(np.linalg.norm(axis), 1e-9)
        rot = axis * rng.uniform(0, LOOK_ROT_MAX)
        look = (tuple(map(float, shift)), tuple(map(float, rot)))
    return Placement(objects=objs, look_offset=look, mode=mode)


def _uniform_ball(rng: np.random.RandomState) -> np.ndarray:
    while True:
        v = rng.uniform(-1, 1, 3)
        if np.linalg.norm(v) <= 1:
            return v


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)
