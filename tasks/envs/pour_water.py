"""Pour-Water: grasp a teapot by its top bar handle and pour the water (small spheres) into a cup."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien
import torch
from mani_skill.utils.registration import register_env

from tasks.base import SIDTaskEnv, Stage, TaskInfo
from tasks.disturbances import DisturbanceCase, Trigger
from tasks.expert import GRIPPER_CLOSED, GRIPPER_OPEN, Phase, ScriptedExpert, tcp_at
from tasks.geometry import inv, look_down, nearest_heading, yaw_of
from tasks.primitives import ShapeSet, add_box, add_cylinder_z, add_ring, add_sphere
from tasks.regions import PlacementSpec, Region
from tasks.robot import solve_ik

POT_COLOUR = (0.85, 0.85, 0.8, 1)
HANDLE_COLOUR = (0.25, 0.25, 0.28, 1)
CUP_COLOUR = (0.8, 0.25, 0.2, 1)
WATER_COLOUR = (0.2, 0.45, 0.95, 1)


@dataclass(frozen=True)
class TeapotSpec:
    """The teapot (origin at the centre of its base; spout toward local +x, bar handle along local y).

    A square body with a lid over its back part (the mouth is the open strip in front of it), a
    closed square spout tube leaving the front wall at its foot and rising at ``spout_angle``, and a
    bar handle across the top on two posts. Tilting the pot about the bar by more than the spout's
    angle (and less than 90°, so the water stays in the front-bottom corner and off the mouth) pours
    the water down the tube and out at its lip.
    """

    inner_half: float = 0.04  # square body, inner half side
    wall: float = 0.006
    height: float = 0.085  # top of the walls and lid
    lid_front: float = 0.012  # the lid covers the body from its back wall (−x) to this x; the mouth is in front
    spout_angle: float = np.deg2rad(35.0)  # rise of the spout tube above horizontal
    spout_half_inner: tuple[float, float] = (0.016, 0.013)  # tube inner half width (y), half height (normal)
    spout_length: float = 0.065  # along the tube, from the front wall's inner face
    funnel_depth: float = 0.024  # the front corners are bevelled at 45° down to the tube's mouth
    bar_half: tuple[float, float, float] = (0.011, 0.046, 0.018)  # handle bar: across (x), along (y), height (z)
    bar_gap: float = 0.028  # clearance between the lid and the bar's underside
    density: float = 700.0

    @property
    def outer_half(self) -> float:
        return self.inner_half + self.wall

    @property
    def bar_bottom(self) -> float:
        return self.height + self.bar_gap

    @property
    def bar_center(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.bar_bottom + self.bar_half[2]])

    @property
    def spout_axis(self) -> np.ndarray:
        return np.array([np.cos(self.spout_angle), 0.0, np.sin(self.spout_angle)])

    @property
    def spout_normal(self) -> np.ndarray:
        return np.array([-np.sin(self.spout_angle), 0.0, np.cos(self.spout_angle)])

    @property
    def spout_root(self) -> np.ndarray:
        """Where the tube's floor meets the body's floor (inner front-bottom corner)."""
        return np.array([self.inner_half, 0.0, self.wall])

    @property
    def spout_tip(self) -> np.ndarray:
        """Centre of the spout's lip, teapot frame."""
        return self.spout_root + self.spout_length * self.spout_axis + self.spout_half_inner[1] * self.spout_normal


@dataclass(frozen=True)
class CupSpec:
    r_in: float = 0.042
    r_out: float = 0.048
    height: float = 0.075
    bottom: float = 0.006
    density: float = 2500.0


@dataclass(frozen=True)
class WaterSpec:
    radius: float = 0.006
    grid: tuple[int, int] = (4, 6)  # spheres along the pot's x, y: one layer on its floor, behind the bevels
    spacing: float = 0.013
    density: float = 1000.0
    pour_fraction: float = 0.6


def build_teapot(builder, shapes: ShapeSet, spec: TeapotSpec, material=None, handle_material=None,
                 foot_material=None) -> None:
    """``material``: the body (glazed: the water slides on it); ``handle_material``: the bar and its
    posts (grippy); ``foot_material``: the 2 mm bottom layer of the floor that stands on the table."""
    c, d, w, H = POT_COLOUR, spec.density, spec.wall, spec.height
    a, o = spec.inner_half, spec.outer_half
    foot = 0.002
    add_box(builder, shapes, (0, 0, foot / 2), (o, o, foot / 2), c, d, foot_material)
    add_box(builder, shapes, (0, 0, (foot + w) / 2), (o, o, (w - foot) / 2), c, d, material)  # floor
    zc, hz = w + (H - w) / 2, (H - w) / 2
    add_box(builder, shapes, (-a - w / 2, 0, zc), (w / 2, o, hz), c, d, material)  # back wall
    add_box(builder, shapes, (0, a + w / 2, zc), (a, w / 2, hz), c, d, material)  # side walls
    add_box(builder, shapes, (0, -a - w / 2, zc), (a, w / 2, hz), c, d, material)
    # spout: a square tube from the front-bottom corner, rising at spout_angle. Nothing of it reaches
    # into the body (a sphere lodges against anything there): its roof and side walls start where
    # their ends clear the front wall's inner face, and a block beside the tube's root closes each
    # side wall's gap down to the floor.
    u, nrm, root = spec.spout_axis, spec.spout_normal, spec.spout_root
    hw, hh = spec.spout_half_inner
    L, ang = spec.spout_length, spec.spout_angle
    q = (np.cos(-ang / 2), 0.0, np.sin(-ang / 2), 0.0)  # pitch the local x axis up by spout_angle
    add_box(builder, shapes, root + u * L / 2 - nrm * w / 2, (L / 2, hw + w, w / 2), c, d, material, q=q)  # floor
    s_roof = (2 * hh + w) * np.tan(ang)
    add_box(builder, shapes, root + u * (s_roof + L) / 2 + nrm * (2 * hh + w / 2), ((L - s_roof) / 2, hw + w, w / 2),
            c, d, material, q=q)
    s_side = 2 * hh * np.tan(ang)
    z_cut = root[2] + 2 * hh / np.cos(ang)  # the roof's underside, extended to the wall's inner face
    for s in (1, -1):
        add_box(builder, shapes, root + u * (s_side + L) / 2 + nrm * hh + np.array([0, s * (hw + w / 2), 0]),
                ((L - s_side) / 2, w / 2, hh), c, d, material, q=q)
        gx = s_side * np.cos(ang)
        add_box(builder, shapes, (a + gx / 2, s * (hw + w / 2), (w + z_cut) / 2), (gx / 2, w / 2, (z_cut - w) / 2),
                c, d, material)
    # front wall, open below the tube's roof where the tube leaves it
    add_box(builder, shapes, (a + w / 2, 0, (z_cut + H) / 2), (w / 2, o, (H - z_cut) / 2), c, d, material)
    side = (o - hw) / 2
    for s in (1, -1):
        add_box(builder, shapes, (a + w / 2, s * (o - side), (w + z_cut) / 2), (w / 2, side, (z_cut - w) / 2),
                c, d, material)
    # bevelled front corners: a V that leads the water to the tube's mouth when the pot is tilted
    dd = spec.funnel_depth
    p0, p1 = np.array([a - dd, a]), np.array([a, hw])
    length = float(np.linalg.norm(p1 - p0))
    for s in (1, -1):
        t = (p1 - p0) / length * np.array([1, s])
        n_out = s * np.array([-t[1], t[0]])  # away from the pot's inside
        cxy = (p0 + p1) / 2 * np.array([1, s]) + n_out * w / 2
        yaw = np.arctan2(t[1], t[0])
        add_box(builder, shapes, (cxy[0], cxy[1], zc), (length / 2, w / 2, hz), c, d, material,
                q=(np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)))
    # partial lid over the back of the body
    lx0, lx1 = -o, spec.lid_front
    add_box(builder, shapes, ((lx0 + lx1) / 2, 0, H - w / 2), ((lx1 - lx0) / 2, o, w / 2), c, d, material)
    # top bar handle (along y) on two posts standing on the side walls
    bx, by, bz = spec.bar_half
    add_box(builder, shapes, spec.bar_center, (bx, by, bz), HANDLE_COLOUR, d, handle_material)
    post_h = (spec.bar_bottom - H) / 2
    for s in (1, -1):
        add_box(builder, shapes, (0, s * (by - w / 2), H + post_h), (bx, w / 2, post_h), HANDLE_COLOUR, d, handle_material)


def build_cup(builder, shapes: ShapeSet, spec: CupSpec, material=None) -> None:
    add_cylinder_z(builder, shapes, (0, 0, spec.bottom / 2), spec.r_out, spec.bottom / 2, CUP_COLOUR, spec.density, material)
    add_ring(builder, shapes, spec.r_in, spec.r_out, spec.bottom, spec.height, CUP_COLOUR, n=20, density=spec.density,
             material=material)


@register_env("SID-PourWater-v0", max_episode_steps=320)
class PourWaterEnv(SIDTaskEnv):
    """
    **Task Description:**
    Grasp a teapot by the bar handle across its top (a top-down grasp) and pour the water it holds
    (24 small rigid spheres) into a cup: hold the spout's lip over the cup and tilt the pot about the
    bar until the water runs out down the spout. The pot is a square body with a partial lid, a
    square spout tube rising from the foot of its front wall, and front corners bevelled toward the
    spout's mouth; the cup is a hollow cylinder.

    **Randomizations:**
    - teapot and cup xy and yaw from the placement protocol (``placement`` = id | ood | workspace):
      ID regions 10 × 10 cm, ±10°; workspace 40 × 50 cm, ±60°; OOD also perturbs the start look pose
    - the water starts as a 4 × 6 grid of spheres on the teapot's floor (they settle in the first steps)
    - with ``clutter=True``, 3-6 primitive distractors (one of the cup's size) near the targets

    **Success Conditions:**
    - grasp_teapot: the teapot is grasped and ≥ 4 cm above the table
    - pour: ≥ 60 % of the spheres are inside the cup (within its inner radius, below its rim); the
      task's success
    """

    task_id = "pour_water"
    stages = (Stage("teapot", "grasp_teapot"), Stage("cup", "pour"))
    symmetries = {"teapot": "none", "cup": "z"}
    teapot_spec = TeapotSpec()
    cup_spec = CupSpec()
    water_spec = WaterSpec()
    placement_spec = PlacementSpec(
        regions={
            # Teapot yaw π/2: spout toward +y (the cup), bar along x (radial from the base), so the grasp
            # heading is the look pose's. Full 40 × 50 cm, ±60° for both: measured with the expert's
            # IK, the roll about the bar reaches every pour over the workspace once the expert picks
            # the hand's heading per cup position (POUR_HEADINGS; with the heading fixed at 0 the
            # pours over the far corners x = 0.10, |y| ≥ 0.15 are out of reach when the spout
            # points outward).
            "teapot": Region(nominal=(-0.10, -0.13), nominal_yaw=np.pi / 2, workspace=(-0.30, 0.10, -0.25, 0.25)),
            "cup": Region(nominal=(-0.10, 0.13), workspace=(-0.30, 0.10, -0.25, 0.25)),
        },
        default_separation=0.22,
    )
    disturbance_cases = (
        DisturbanceCase("displace_teapot", Trigger("approach", "teapot", 0.12), "teapot", distance=(0.05, 0.15)),
        DisturbanceCase("rotate_teapot", Trigger("approach", "teapot", 0.12), "teapot", distance=(0.0, 0.02),
                        angle=(np.deg2rad(15), np.deg2rad(45))),
        # fires once the pot is 10 cm up: its underside is then above the rim wherever the cup lands
        # (the wrapper's free-space check leaves a grasped object out)
        DisturbanceCase("move_cup", Trigger("lifted", "teapot", 0.10), "cup", distance=(0.05, 0.15)),
    )
    max_steps = 320  # ≈ 2.5 × the expert's median episode (128 steps, id + ood)

    def _build_objects(self) -> None:
        Material = sapien.pysapien.physx.PhysxMaterial
        grippy, glazed = Material(1.0, 1.0, 0.0), Material(0.1, 0.1, 0.0)
        self._new_object("teapot", lambda b, s: build_teapot(b, s, self.teapot_spec, glazed, grippy, grippy))
        self._new_object("cup", lambda b, s: build_cup(b, s, self.cup_spec, grippy))
        ws = self.water_spec
        # water: nearly frictionless spheres, so they flow instead of arching over the spout's mouth
        wmat = Material(0.02, 0.02, 0.0)
        self.water = []
        for i in range(ws.grid[0] * ws.grid[1]):
            b = self.scene.create_actor_builder()
            add_sphere(b, None, (0, 0, 0), ws.radius, WATER_COLOUR, density=ws.density, material=wmat)
            b.initial_pose = sapien.Pose(p=[2.0 + 0.02 * i, -2.0, 0.5])
            self.water.append(b.build(name=f"water_{i}"))
        gx = (np.arange(ws.grid[0]) - (ws.grid[0] - 1) / 2) * ws.spacing - self.teapot_spec.funnel_depth / 2
        gy = (np.arange(ws.grid[1]) - (ws.grid[1] - 1) / 2) * ws.spacing
        gx, gy = np.meshgrid(gx, gy, indexing="ij")
        z = self.teapot_spec.wall + ws.radius + 0.001
        self.water_local = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], 1)

    def _place_objects(self, placement, rng) -> None:
        tx, ty, tyaw = placement.objects["teapot"]
        self._place_at_rest(self.objects["teapot"], (tx, ty, 1e-3), tyaw)
        cx, cy, cyaw = placement.objects["cup"]
        self._place_at_rest(self.objects["cup"], (cx, cy, 1e-3), cyaw)
        c, s = np.cos(tyaw), np.sin(tyaw)
        for p, ball in zip(self.water_local, self.water, strict=True):
            self._place_at_rest(ball, (tx + c * p[0] - s * p[1], ty + s * p[0] + c * p[1], 1e-3 + p[2]))

    def clutter_lookalikes(self):
        cs = self.cup_spec
        return [("cylinder", (cs.r_out, cs.height / 2))]

    # -- the water
    def water_positions(self) -> np.ndarray:
        """World positions (n, 3) of the water spheres."""
        return np.stack([b.pose.p[0].cpu().numpy() for b in self.water]).astype(np.float64)

    def water_in_teapot(self, T_pot: np.ndarray | None = None) -> np.ndarray:
        """Which spheres are inside the teapot's body (bool per sphere)."""
        T_pot = self.object_pose("teapot") if T_pot is None else T_pot
        p = (self.water_positions() - T_pot[:3, 3]) @ T_pot[:3, :3]
        sp = self.teapot_spec
        return (np.abs(p[:, 0]) < sp.inner_half + 0.002) & (np.abs(p[:, 1]) < sp.inner_half + 0.002) \
            & (p[:, 2] > 0) & (p[:, 2] < sp.height)

    def water_in_cup(self) -> np.ndarray:
        T = self.object_pose("cup")
        p = (self.water_positions() - T[:3, 3]) @ T[:3, :3]
        cs = self.cup_spec
        return (np.hypot(p[:, 0], p[:, 1]) < cs.r_in) & (p[:, 2] > 0) & (p[:, 2] < cs.height)

    def set_object_pose(self, key: str, T_world: np.ndarray) -> None:
        """A teleported teapot carries the water inside it."""
        if key != "teapot":
            super().set_object_pose(key, T_world)
            return
        T_old = self.object_pose("teapot")
        inside = self.water_in_teapot(T_old)
        super().set_object_pose(key, T_world)
        D = T_world @ inv(T_old)
        for ball, p, ok in zip(self.water, self.water_positions(), inside, strict=True):
            if not ok:
                continue
            q = D[:3, :3] @ p + D[:3, 3]
            ball.set_pose(sapien.Pose(p=q.astype(np.float32)))
            self._stop(ball)

    # -- success
    def teapot_grasped(self) -> torch.Tensor:
        return self.lifted_and_grasped("teapot", 0.04 + 1e-3)  # it rests at z = 1 mm

    def poured(self) -> torch.Tensor:
        frac = float(self.water_in_cup().mean())
        return torch.tensor([frac >= self.water_spec.pour_fraction], device=self.device)

    def stage_checks(self) -> list[torch.Tensor]:
        return [self.teapot_grasped(), self.poured()]


# ---------------------------------------------------------------------------- expert
def grasp_rotation(ex: ScriptedExpert) -> np.ndarray:
    """Top-down, TCP x along the bar (the teapot's y), the heading nearest the look pose's."""
    ref = yaw_of(ex.env.look_pose()[:3, :3])
    bar = yaw_of(ex.pose("teapot")[:3, :3]) + np.pi / 2
    return look_down(nearest_heading(bar, np.pi, ref))


def grasp_phases(env, stage: int, lift: float = 0.15) -> list[Phase]:
    sp = env.teapot_spec
    # tips 2 mm above the bar's underside; the pads cover the bar's full height
    grip_z = sp.bar_bottom + 0.0095 + 0.002

    def above(ex, dz):
        T = ex.pose("teapot")
        return tcp_at((T @ np.array([0, 0, grip_z + dz, 1.0]))[:3], grasp_rotation(ex))

    def lifted(ex):
        T = ex.memory.get("grasp")
        if T is None:
            T = ex.env.tcp_pose()
            ex.memory["grasp"] = T
            ex.memory["pot_in_tcp"] = inv(T) @ ex.env.object_pose("teapot")
        return tcp_at(T[:3, 3] + np.array([0, 0, lift]), T[:3, :3])

    return [
        Phase("pregrasp", stage, "approach", lambda ex: above(ex, 0.10), GRIPPER_OPEN, tol=0.008),
        Phase("descend", stage, "approach", lambda ex: above(ex, 0.0), GRIPPER_OPEN, speed=0.008, tol=0.005,
              fallback="pregrasp", abort_dist=0.02),
        Phase("close", stage, "interact", lambda ex: above(ex, 0.0), GRIPPER_CLOSED, dwell=8, tol=0.02, timeout=15),
        Phase("lift", stage, "interact", lifted, GRIPPER_CLOSED, speed=0.01, tol=0.015),
    ]


def pour_pose(ex: ScriptedExpert, tilt: float, dz: float, heading: float = 0.0, lead: float = 0.02) -> np.ndarray:
    """TCP target with the spout's lip ``dz`` above the cup's rim, ``lead`` short of its centre (the
    water leaves the lip moving forward), the hand at ``heading`` and rolled by ``tilt`` about its x
    axis (the bar), toward the spout."""
    env = ex.env
    P = ex.memory.get("pot_in_tcp")
    if P is None:
        P = inv(env.tcp_pose()) @ env.object_pose("teapot")
        ex.memory["pot_in_tcp"] = P
    tip = (P @ np.append(env.teapot_spec.spout_tip, 1.0))[:3]  # in the TCP frame
    sign = 1.0 if tip[1] >= 0 else -1.0
    c, s = np.cos(sign * tilt), np.sin(sign * tilt)
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    R = look_down(heading) @ Rx
    T_cup = ex.pose("cup")
    fwd = look_down(heading) @ np.array([0.0, sign, 0.0])  # the spout's heading (horizontal)
    goal_tip = T_cup[:3, 3] + np.array([0, 0, env.cup_spec.height + dz]) - lead * fwd
    return tcp_at(goal_tip - R @ tip, R)


POUR_TILTS = np.deg2rad([30, 50, 65, 80])
ROCK_TILTS = np.deg2rad([70, 85, 72, 85, 72, 85])
POUR_HEADINGS = (0.0, 0.3, -0.3, 0.6, -0.6, 0.9, -0.9)  # hand headings tried for the pour, in order


def reachable(env, targets: list[np.ndarray]) -> bool:
    """Whether the arm reaches every TCP target (world) of a sequence, each solved from the last."""
    arm = env.agent.controller.controllers["arm"]
    kin = arm.kinematics
    limits = env.agent.robot.get_qlimits()[0].cpu().numpy()
    q = env.agent.robot.get_qpos()[0].cpu().numpy().astype(np.float64)
    q_rest = np.asarray(arm.q_rest if arm.q_rest is not None else q, dtype=np.float64)
    T_base = inv(env.base_pose())
    for T in targets:
        q_arm, ok = solve_ik(kin.pmodel, kin.end_link_idx, T_base @ T, q, limits[:, 0], limits[:, 1], q_rest, iters=100)
        if not ok:
            q_arm, ok = solve_ik(kin.pmodel, kin.end_link_idx, T_base @ T, q_rest, limits[:, 0], limits[:, 1], q_rest,
                                 iters=100)
        if not ok:
            return False
        q[:7] = q_arm
    return True


def pour_heading(ex: ScriptedExpert, choose: bool) -> float:
    """The hand's heading for this pour: the first of POUR_HEADINGS whose whole pour (carry, lower,
    every tilt) the arm reaches, for the cup where it is now. Chosen while carrying, again if the
    cup moves; kept once the pot tilts."""
    T_cup = ex.pose("cup")
    mem = ex.memory.get("pour_heading")
    if mem is not None and (not choose or np.linalg.norm(mem[1] - T_cup[:2, 3]) < 0.02):
        return mem[0]
    best = POUR_HEADINGS[0]
    for h in POUR_HEADINGS:
        seq = [pour_pose(ex, 0.0, 0.10, h), pour_pose(ex, 0.0, lip_height(0.0), h)]
        seq += [pour_pose(ex, t, lip_height(t), h) for t in (*POUR_TILTS, ROCK_TILTS.max())]
        if reachable(ex.env, seq):
            best = h
            break
    ex.memory["pour_heading"] = (best, T_cup[:2, 3].copy())
    return best


def pour_target(ex: ScriptedExpert, tilt: float, dz: float, choose: bool = False) -> np.ndarray:
    return pour_pose(ex, tilt, dz, pour_heading(ex, choose))


def lip_height(tilt: float) -> float:
    """Height of the spout's lip above the rim at a tilt: the pot's front-bottom edge, which hangs
    below the lip when the pot is upright, clears the rim until it has swung away from the cup."""
    return float(np.interp(np.rad2deg(tilt), [0, 30, 50, 65], [0.075, 0.05, 0.035, 0.03]))


def return_phase(stage: int, name: str, gripper: float) -> Phase:
    return Phase(name, stage, "return", lambda ex: ex.env.look_pose(), gripper, speed=0.02, tol=0.01)


def pour_phases(env, stage: int) -> list[Phase]:
    phases = [
        Phase("carry", stage, "approach", lambda ex: pour_target(ex, 0.0, 0.10, choose=True), GRIPPER_CLOSED, tol=0.012),
        Phase("lower", stage, "approach", lambda ex: pour_target(ex, 0.0, lip_height(0.0), choose=True), GRIPPER_CLOSED,
              speed=0.008, tol=0.01, fallback="carry", abort_dist=0.03),
    ]
    for t in POUR_TILTS:
        phases.append(Phase(f"tilt_{round(np.rad2deg(t))}", stage, "interact",
                            lambda ex, t=t: pour_target(ex, t, lip_height(t)), GRIPPER_CLOSED, speed=0.008,
                            rot_speed=np.deg2rad(3.0), tol=0.012, dwell=4, timeout=40, fallback="carry", abort_dist=0.04))
    # rock the pot between two tilts: shakes loose any spheres that wedge at the spout's mouth
    for k, t in enumerate(ROCK_TILTS):
        phases.append(Phase(f"rock_{k}", stage, "interact", lambda ex, t=t: pour_target(ex, t, lip_height(t)),
                            GRIPPER_CLOSED, speed=0.008, rot_speed=np.deg2rad(2.0), tol=0.012, dwell=3, timeout=30,
                            fallback="carry", abort_dist=0.04))
    phases.append(Phase("hold", stage, "interact", lambda ex: pour_target(ex, ROCK_TILTS[-1], lip_height(ROCK_TILTS[-1])),
                        GRIPPER_CLOSED, dwell=40, tol=0.02, timeout=60))
    return phases


def make_expert(env, replan: bool = True) -> ScriptedExpert:
    env = env.unwrapped
    phases = grasp_phases(env, 0) + [return_phase(0, "return_0", GRIPPER_CLOSED)] + pour_phases(env, 1)
    return ScriptedExpert(env, phases, replan=replan)


TASK = TaskInfo("pour_water", "SID-PourWater-v0", PourWaterEnv, make_expert)
