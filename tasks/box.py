"""The canvas box with a swivelling lid flap, shared by ``pnp_box`` and ``multi_pnp_box``.

An open-top box (origin at the centre of its base, front = local −x, facing the robot at yaw 0)
whose lid flap pivots about a vertical pin at the box's back-left corner (+x, +y). The flap starts
closed over the opening and overhangs the walls by a lip; it opens only by being pushed
(non-prehensile): a push on its front-right corner toward the back swings it about the pin, behind
the box. Joint friction keeps it where it is left.

Why a vertical pin and not a hinge along the back edge (the first design): lifting a back-hinged
flap needs fingertips *under* its lip; a top-down hand's fingers then pass through the lip, and a
hand pitched enough to slide under it runs Panda's joint 6 into its limit over most of the
workspace (measured: 11/25 placements reachable at 45° pitch). The swivel flap is pushed with the
same top-down hand as every other stage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien
import torch

from tasks.geometry import inv, transform_points
from tasks.primitives import ShapeSet, add_box, add_cylinder_z, add_open_container

BOX_COLOUR = (0.55, 0.45, 0.3, 1)
BOX_REACH_LIMIT = ("the flap push starts 11 cm in front of the box and ends 17 cm behind it: box centre x in "
                   "[-0.25, 0.06] (0.37-0.68 m from the base), y widened to 56 cm; yaw 45 deg; and the whole push "
                   "path within FLAP_PUSH_REACH of the base (FlapReach)")
# The top-down hand at the push height reaches 0.80 m from the arm's base axis (measured with the
# controller's IK, experiments/reach_check/: the IK miss is ≈ r − 0.802 m beyond it); placements whose push
# path comes within 2 cm of that are refused (FlapReach). The ID region's farthest push point: 0.775 m.
FLAP_PUSH_REACH = 0.78
FLAP_PUSH_DEGREES = (10, 20, 30, 40, 50, 60, 70, 80, 85)  # the push's waypoints; open at 75°, further runs out of reach
FLAP_PUSH_ABOVE_RIM = 0.0135  # TCP height over the rim: the closed fingers' tips (0.95 cm past the TCP) clear the walls
FLAP_COLOUR = (0.42, 0.32, 0.2, 1)


@dataclass(frozen=True)
class BoxSpec:
    inner_half: tuple[float, float] = (0.075, 0.065)
    height: float = 0.09
    wall: float = 0.008
    lip: float = 0.012  # overhang of the flap beyond the walls
    flap_thickness: float = 0.012
    open_angle: float = np.deg2rad(75.0)  # flap swivel counted as "open"
    max_angle: float = np.deg2rad(115.0)

    @property
    def outer_half(self) -> tuple[float, float]:
        return (self.inner_half[0] + self.wall, self.inner_half[1] + self.wall)

    @property
    def flap_half(self) -> tuple[float, float]:
        return (self.outer_half[0] + self.lip, self.outer_half[1] + self.lip)

    @property
    def pivot(self) -> np.ndarray:
        """The pin's foot in the box frame: over the back-left wall corner, at the rim."""
        return np.array([self.inner_half[0] + self.wall / 2, self.inner_half[1] + self.wall / 2, self.height])


def build_box(scene, spec: BoxSpec, name: str = "box"):
    """Returns (articulation, body link, flap link, shapes of the body, shapes of the flap)."""
    ab = scene.create_articulation_builder()
    body_shapes, flap_shapes = ShapeSet(), ShapeSet()
    body = ab.create_link_builder()
    body.set_name(f"{name}_body")
    # ≈ 0.9 kg with a grippy base, so that pushing the flap turns the flap, not the box
    grip = sapien.pysapien.physx.PhysxMaterial(static_friction=1.0, dynamic_friction=0.9, restitution=0.0)
    add_open_container(body, body_shapes, spec.inner_half, spec.height, spec.wall, BOX_COLOUR, density=2000,
                       material=grip)
    flap = ab.create_link_builder(body)
    flap.set_name(f"{name}_flap")
    fx, fy = spec.flap_half
    centre = np.array([0.0, 0.0, spec.height + spec.flap_thickness / 2 + 0.001]) - spec.pivot
    add_box(flap, flap_shapes, centre, (fx, fy, spec.flap_thickness / 2), FLAP_COLOUR, density=150)
    add_cylinder_z(flap, flap_shapes, (0, 0, spec.flap_thickness + 0.004), 0.006, 0.004, (0.3, 0.3, 0.3, 1), density=150)
    x_to_z = [np.cos(-np.pi / 4), 0, np.sin(-np.pi / 4), 0]  # joint x axis → box z axis
    flap.set_joint_name(f"{name}_pin")
    flap.set_joint_properties(
        "revolute", limits=[[0.0, spec.max_angle]],
        pose_in_parent=sapien.Pose(p=spec.pivot.tolist(), q=x_to_z),
        pose_in_child=sapien.Pose(q=x_to_z), friction=0.01, damping=0.05,
    )
    ab.initial_pose = sapien.Pose(p=[0, 0, 0.5])
    art = ab.build(name=name, fix_root_link=False)
    return art, art.links_map[f"{name}_body"], art.links_map[f"{name}_flap"], body_shapes, flap_shapes


def flap_push_start(spec: BoxSpec) -> np.ndarray:
    """Where the flap push starts, in the box frame: the closed fingers' broad side against the flap's
    front edge, 5 cm in from its right end, 1.5 cm in front of it, the TCP ``FLAP_PUSH_ABOVE_RIM`` over the rim."""
    fx, fy = spec.flap_half
    return np.array([-fx - 0.015, -fy + 0.05, spec.height + FLAP_PUSH_ABOVE_RIM])


def flap_push_point(spec: BoxSpec, theta: float) -> np.ndarray:
    """The push's start swung by ``theta`` about the pin (box frame): the TCP's path as the flap opens."""
    start, pivot = flap_push_start(spec), spec.pivot
    v = start - pivot
    c, s = np.cos(theta), np.sin(theta)
    return pivot + np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def flap_angle(art) -> torch.Tensor:
    return art.get_qpos()[:, 0]


def inside_box(T_box: np.ndarray, p_world: np.ndarray, spec: BoxSpec, margin: float = 0.0) -> bool:
    """Is a point inside the box's inner volume (below its rim)?"""
    p = transform_points(inv(T_box), np.asarray(p_world)[None])[0]
    hx, hy = spec.inner_half
    return bool(abs(p[0]) <= hx - margin and abs(p[1]) <= hy - margin and 0.0 < p[2] < spec.height)


@dataclass(frozen=True)
class FlapKeepout:
    """A placement rule: no other object within the box-frame rectangle [lo, hi] (the area the open
    flap covers, behind the box at rim height, where the hand could not reach down to it). A
    dataclass, not a closure, so that its repr — hashed into env ids, demo ids and record keys — is
    the same in every process."""

    box_key: str
    lo: tuple[float, float]
    hi: tuple[float, float]

    def __call__(self, objs: dict) -> bool:
        bx, by, byaw = objs[self.box_key]
        c, s = np.cos(byaw), np.sin(byaw)
        lo, hi = np.asarray(self.lo), np.asarray(self.hi)
        for key, (x, y, _) in objs.items():
            if key == self.box_key:
                continue
            dx, dy = x - bx, y - by
            local = np.array([c * dx + s * dy, -s * dx + c * dy])
            if np.all(local >= lo) and np.all(local <= hi):
                return False
        return True


@dataclass(frozen=True)
class FlapReach:
    """A placement rule: the flap push's TCP path (``path``, box-frame xy) stays within ``radius`` of
    the arm's base axis at ``base_xy``. Without it a box far out and turned toward +yaw puts the end of
    the push up to 10 cm beyond the arm's reach (before the rule: 14 of pnp_box's 50 ``ood`` episodes at
    base seed 1000), where no demonstrated push can be replayed and the expert itself only opens the
    flap by pressing against its reach limit (13–153 IK failures an episode)."""

    box_key: str
    path: tuple[tuple[float, float], ...]
    base_xy: tuple[float, float]
    radius: float

    def __call__(self, objs: dict) -> bool:
        bx, by, byaw = objs[self.box_key]
        c, s = np.cos(byaw), np.sin(byaw)
        return all(np.hypot(bx + c * px - s * py - self.base_xy[0], by + s * px + c * py - self.base_xy[1]) <= self.radius
                   for px, py in self.path)


def flap_reach(spec: BoxSpec, base_xy: tuple[float, float], box_key: str = "box",
               radius: float = FLAP_PUSH_REACH) -> FlapReach:
    """The :class:`FlapReach` of a box: its push from the start through every ``FLAP_PUSH_DEGREES`` waypoint."""
    pts = [flap_push_start(spec)] + [flap_push_point(spec, np.deg2rad(d)) for d in FLAP_PUSH_DEGREES]
    path = tuple((round(float(p[0]), 6), round(float(p[1]), 6)) for p in pts)
    return FlapReach(box_key, path, (float(base_xy[0]), float(base_xy[1])), radius)


@dataclass(frozen=True)
class AllRules:
    """A placement rule that holds when each of ``rules`` does."""

    rules: tuple

    def __call__(self, objs: dict) -> bool:
        return all(rule(objs) for rule in self.rules)


def box_placement_rule(spec: BoxSpec, base_xy: tuple[float, float], box_key: str = "box") -> AllRules:
    """The placement rules of a box task: the open flap's area kept clear, its push within reach."""
    return AllRules((flap_keepout(spec, box_key), flap_reach(spec, base_xy, box_key)))


def flap_keepout(spec: BoxSpec, box_key: str = "box", clearance: float = 0.05) -> FlapKeepout:
    """The :class:`FlapKeepout` of a box: ``clearance`` around the area its open flap covers."""
    fx, fy = spec.flap_half
    px, py = spec.pivot[:2]
    # the flap swung by ~85-115° about the pin: it spans x ∈ [px, px + 2·fy], y ∈ [py − 2·fx, py]
    lo = (round(float(px - 0.02 - clearance), 6), round(float(py - 2 * fx - 0.02 - clearance), 6))
    hi = (round(float(px + 2 * fy + 0.02 + clearance), 6), round(float(py + 0.02 + clearance), 6))
    return FlapKeepout(box_key, lo, hi)
