"""Open-Drawer: pull the top drawer of a three-drawer cabinet open by its bar handle."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sapien
import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose

from tasks.base import SIDTaskEnv, Stage, TaskInfo
from tasks.disturbances import DisturbanceCase, Trigger
from tasks.expert import GRIPPER_CLOSED, Phase, ScriptedExpert, tcp_at
from tasks.geometry import look_down, nearest_heading, so3_exp, yaw_of
from tasks.primitives import Shape, ShapeSet, add_box
from tasks.regions import PlacementSpec, Region

CARCASS_COLOUR = (0.78, 0.66, 0.5, 1)
DRAWER_COLOUR = (0.62, 0.45, 0.3, 1)
HANDLE_COLOUR = (0.25, 0.27, 0.3, 1)
Z180 = [0.0, 0.0, 0.0, 1.0]  # rotation by π about z: the joint's x axis → the cabinet's −x (pull direction)
X_TO_Y = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]  # cylinder axis (local x) → y


@dataclass(frozen=True)
class CabinetSpec:
    """A carcass (origin at the centre of its base, front = local −x) with ``n`` inset drawers
    stacked bottom to top, each sliding out along −x on a prismatic joint, each with a horizontal
    bar handle (along y) on two standoffs."""

    depth: float = 0.16  # x
    width: float = 0.24  # y
    wall: float = 0.012
    opening: float = 0.095  # height of each drawer opening
    n: int = 3
    gap: float = 0.003  # clearance between a drawer and the carcass
    front: float = 0.014  # drawer front panel thickness
    travel: float = 0.11  # joint limit: how far a drawer slides out
    standoff: float = 0.055  # drawer face → bar axis
    bar_radius: float = 0.008
    bar_half: float = 0.05
    post_y: float = 0.038  # standoffs at ±post_y
    post_radius: float = 0.006
    handle_dz: float = 0.0265  # bar axis above the centre of the drawer front (3.3 cm below the top)
    open_fraction: float = 0.6  # the top drawer counts as open at this fraction of its travel

    @property
    def height(self) -> float:
        return (self.n + 1) * self.wall + self.n * self.opening

    def opening_z(self, i: int) -> float:
        """Centre height of drawer i's opening (0 = bottom)."""
        return self.wall + i * (self.opening + self.wall) + self.opening / 2

    def handle_local(self, i: int) -> np.ndarray:
        """Drawer i's bar centre in the cabinet frame, drawer closed (the drawer link's origin)."""
        return np.array([-self.depth / 2 - self.standoff, 0.0, self.opening_z(i) + self.handle_dz])


def _add_cylinder(builder, shapes: ShapeSet | None, pose: sapien.Pose, radius: float, half: float, colour,
                  density=500.0) -> None:
    """A cylinder along the local x axis of ``pose``; ``builder`` None records the shape only."""
    if builder is not None:
        builder.add_cylinder_collision(pose=pose, radius=radius, half_length=half, density=density)
        builder.add_cylinder_visual(pose=pose, radius=radius, half_length=half,
                                    material=sapien.render.RenderMaterial(base_color=list(colour)))
    if shapes is not None:
        shapes.shapes.append(Shape("cylinder", pose, (radius, half)))


def add_handle(builder, shapes: ShapeSet | None, spec: CabinetSpec) -> None:
    """The bar (axis y, centred on the link origin) and its two standoffs back to the drawer face (+x)."""
    _add_cylinder(builder, shapes, sapien.Pose(q=X_TO_Y), spec.bar_radius, spec.bar_half, HANDLE_COLOUR, density=2000)
    for sy in (-1, 1):
        _add_cylinder(builder, shapes, sapien.Pose(p=[spec.standoff / 2, sy * spec.post_y, 0]), spec.post_radius,
                      spec.standoff / 2, HANDLE_COLOUR, density=2000)


@dataclass
class PartFootprint(ShapeSet):
    """A key's shapes (its model: the whole segmented body) whose table footprint is one part's.

    The top drawer slides inside the cabinet, whose footprint already covers it; what the key adds
    on the table is its handle, hanging in front of the cabinet. Distractors "near the target" are
    placed around the handle, not around the whole drawer."""

    part: ShapeSet = field(default_factory=ShapeSet)

    def footprint_radius(self) -> float:
        return self.part.footprint_radius()


def _add_carcass(builder, shapes: ShapeSet, spec: CabinetSpec) -> None:
    hx, hy, t, H = spec.depth / 2, spec.width / 2, spec.wall, spec.height
    grip = sapien.pysapien.physx.PhysxMaterial(static_friction=1.0, dynamic_friction=0.9, restitution=0.0)
    add_box(builder, shapes, (0, 0, t / 2), (hx, hy, t / 2), CARCASS_COLOUR, density=1500, material=grip)
    add_box(builder, shapes, (0, 0, H - t / 2), (hx, hy, t / 2), CARCASS_COLOUR, density=1500)
    for sy in (-1, 1):
        add_box(builder, shapes, (0, sy * (hy - t / 2), H / 2), (hx, t / 2, H / 2 - t), CARCASS_COLOUR, density=1500)
    add_box(builder, shapes, (hx - t / 2, 0, H / 2), (t / 2, hy - t, H / 2 - t), CARCASS_COLOUR, density=1500)
    for i in range(1, spec.n):  # shelves between the openings
        z = i * (spec.opening + t) + t / 2
        add_box(builder, shapes, (0, 0, z), (hx - t, hy - t, t / 2), CARCASS_COLOUR, density=1500)


def _add_drawer(builder, shapes: ShapeSet, spec: CabinetSpec, i: int) -> None:
    """Drawer i in its link frame: origin at the bar centre (closed), axes as the cabinet's."""
    o = spec.handle_local(i)
    hx, hy, t, g = spec.depth / 2, spec.width / 2, spec.wall, spec.gap
    zc = spec.opening_z(i)
    x0, x1 = -hx, hx - t - g  # front face, back of the tray
    iy = hy - t - g  # half width of the drawer
    hz = spec.opening / 2 - g  # half height of the front
    add_box(builder, shapes, np.array([x0 + spec.front / 2, 0, zc]) - o, (spec.front / 2, iy, hz), DRAWER_COLOUR)
    bt, side_h = 0.006, spec.opening - 2 * g - 0.012  # tray floor and walls
    zb = zc - spec.opening / 2 + g
    add_box(builder, shapes, np.array([(x0 + spec.front + x1) / 2, 0, zb + bt / 2]) - o,
            ((x1 - x0 - spec.front) / 2, iy, bt / 2), DRAWER_COLOUR)
    for sy in (-1, 1):
        add_box(builder, shapes, np.array([(x0 + spec.front + x1) / 2, sy * (iy - 0.004), zb + side_h / 2]) - o,
                ((x1 - x0 - spec.front) / 2, 0.004, side_h / 2), DRAWER_COLOUR)
    add_box(builder, shapes, np.array([x1 - 0.004, 0, zb + side_h / 2]) - o, (0.004, iy - 0.008, side_h / 2), DRAWER_COLOUR)


def build_cabinet(scene, spec: CabinetSpec, name: str = "cabinet"):
    """Returns (articulation, body link, [drawer links bottom → top], body shapes, [drawer shapes]).
    Every drawer link's frame is at its bar centre when closed, axes as the cabinet's."""
    ab = scene.create_articulation_builder()
    body = ab.create_link_builder()
    body.set_name(f"{name}_body")
    body_shapes = ShapeSet()
    _add_carcass(body, body_shapes, spec)
    drawer_shapes = []
    for i in range(spec.n):
        lb = ab.create_link_builder(body)
        lb.set_name(f"{name}_drawer_{i}")
        shapes = ShapeSet()
        _add_drawer(lb, shapes, spec, i)
        add_handle(lb, shapes, spec)
        lb.set_joint_name(f"{name}_slide_{i}")
        lb.set_joint_properties("prismatic", limits=[[0.0, spec.travel]],
                                pose_in_parent=sapien.Pose(p=spec.handle_local(i).tolist(), q=Z180),
                                pose_in_child=sapien.Pose(q=Z180), friction=0.05, damping=2.0)
        drawer_shapes.append(shapes)
    ab.initial_pose = sapien.Pose(p=[0, 0, 0])
    art = ab.build(name=name, fix_root_link=True)
    drawers = [art.links_map[f"{name}_drawer_{i}"] for i in range(spec.n)]
    return art, art.links_map[f"{name}_body"], drawers, body_shapes, drawer_shapes


def _with_offset(shapes: ShapeSet, offset) -> ShapeSet:
    out = ShapeSet()
    for s in shapes.shapes:
        out.shapes.append(Shape(s.kind, sapien.Pose(p=list(np.asarray(s.pose.p) + offset), q=list(s.pose.q)), s.size))
    return out


@register_env("SID-OpenDrawer-v0", max_episode_steps=140)
class OpenDrawerEnv(SIDTaskEnv):
    """
    **Task Description:**
    Open the top drawer of a three-drawer cabinet: grasp its horizontal bar handle from above (the
    fingers close across the bar) and pull the drawer out along its slide. The cabinet is fixed to
    the table, faces the robot and is built from boxes and cylinders (an articulation with three
    prismatic drawers, each with a bar handle on standoffs).

    **Randomizations:**
    - the cabinet's xy and yaw from the placement protocol (``placement`` = id | ood | workspace):
      ID region 10 × 10 cm, ±10°; workspace 30 (x) × 50 (y) cm, ±45° (reach-limited, see the Region);
      OOD also perturbs the start look pose
    - with ``clutter=True``, 3-6 primitive distractors (one a bar of the handle's size) near the handle

    **Success Conditions:**
    - open_drawer: the top drawer is pulled out ≥ 60 % of its travel
    """

    task_id = "open_drawer"
    stages = (Stage("drawer_handle", "open_drawer"),)
    symmetries = {"drawer_handle": "none", "cabinet": "none"}
    cabinet_spec = CabinetSpec()
    placement_spec = PlacementSpec(
        regions={
            # Reach-limited (measured: joint-limit-aware IK of the expert's pre-grasp, grasp and pulled
            # poses over x × y ±0.25 m × yaw, 7 yaws × 9 ys per x, 2.5 cm steps; then expert episodes).
            # The hand on the bar (30 cm up) works from the pulled handle ≥ 0.24 m from the base (cabinet
            # x ≥ −0.15 at yaw 0; nearer, the elbow, joint 4, folds onto its limit) out to the grasp
            # ≈ 0.78 m away (joint 4 straight). The handle sits 13.5 cm in front of the cabinet's origin
            # and yaw swings it sideways: with y ±0.25, every yaw within ±45° is reachable for x ∈
            # [−0.15, 0.175] (±60°: only x ∈ [−0.15, 0.125]), so the workspace is 30 cm (x) × 50 cm (y),
            # ±45°, rather than 40 × 50 cm, ±60°.
            "cabinet": Region(nominal=(0.03, 0.0), nominal_yaw=0.0, workspace=(-0.12, 0.18, -0.25, 0.25),
                              ws_yaw_half=np.deg2rad(45.0),
                              reach_limit="pulled handle >= 0.24 m from the base, grasp <= 0.78 m; yaw 45 deg (see comment)"),
        },
    )
    # The wrist camera (fov 90°) ≈ 0.39 m above the handle, a little in front of it: the bar and the
    # top drawer's front are in view for every placement (measured: ID ≥ 1290 px, OOD ≥ 500 px of 384²).
    look_tcp = (-0.20, -0.02, 0.62, 0.0)
    # Both fire as the TCP comes within 6 cm (xy) of the handle on its way to the pre-grasp. Turns
    # stop at 30°: the wrapper keeps a moved cabinet inside the workspace's xy box but not its yaw
    # range, and a 45° turn of a cabinet already at ±45° leaves ≈ 1 % of them (IK-measured, 400
    # samples) facing sideways out of reach (yaw up to 90°); up to 30°, none (400 samples).
    # The wrapper's free-space check must not count drawer_handle (a part of the moved cabinet) as an
    # obstacle, or it refuses every turn and every move that is not away from the handle.
    disturbance_cases = (
        DisturbanceCase("displace_cabinet", Trigger("approach", "drawer_handle", 0.06), "cabinet",
                        distance=(0.05, 0.15)),
        DisturbanceCase("rotate_cabinet", Trigger("approach", "drawer_handle", 0.06), "cabinet",
                        distance=(0.0, 0.03), angle=(np.deg2rad(15), np.deg2rad(30))),
    )
    max_steps = 140  # 2.5 × the expert's median episode (56 steps, id + ood; dynamic at most 91)

    def _build_objects(self) -> None:
        spec = self.cabinet_spec
        art, body, drawers, body_shapes, drawer_shapes = build_cabinet(self.scene, spec)
        self.cabinet, self.drawers = art, drawers
        top = drawers[-1]
        self.objects["drawer_handle"] = top
        self.object_parts["drawer_handle"] = [top]
        handle = ShapeSet()
        add_handle(None, handle, spec)
        self.object_shapes["drawer_handle"] = PartFootprint(list(drawer_shapes[-1].shapes), part=handle)
        self.objects["cabinet"] = body
        self.object_parts["cabinet"] = [body] + drawers[:-1]
        self.object_articulation["cabinet"] = art
        cab = ShapeSet(list(body_shapes.shapes))
        for i, s in enumerate(drawer_shapes[:-1]):
            cab.shapes += _with_offset(s, spec.handle_local(i)).shapes
        self.object_shapes["cabinet"] = cab
        names = [j.name for j in art.get_active_joints()]
        self._top_joint = names.index(f"cabinet_slide_{spec.n - 1}")

    def _place_objects(self, placement, rng) -> None:
        x, y, yaw = placement.objects["cabinet"]
        q = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        self.cabinet.set_root_pose(Pose.create_from_pq(torch.tensor([[x, y, 0.0]]), torch.tensor([q])))
        n = self.cabinet_spec.n
        self.cabinet.set_qpos(torch.zeros(1, n))
        self.cabinet.set_qvel(torch.zeros(1, n))

    def clutter_lookalikes(self):
        s = self.cabinet_spec
        return [("box", (s.bar_half, s.bar_radius, s.bar_radius))]

    # -- success
    def drawer_opening(self) -> torch.Tensor:
        """How far the top drawer is pulled out (m), batched."""
        return self.cabinet.get_qpos()[:, self._top_joint]

    def stage_checks(self) -> list[torch.Tensor]:
        s = self.cabinet_spec
        return [self.drawer_opening() >= s.open_fraction * s.travel]


# ---------------------------------------------------------------------------- expert
GRIP_PREOPEN = 0.12  # normalised: 0.018 m per finger, the pads clear the bar and the drawer face
TILT = np.deg2rad(10.0)  # the hand leans back over the bar so that its palm clears the cabinet's top
PULL = 0.82  # fraction of the travel the expert pulls


def grasp_rotation(ex: ScriptedExpert) -> np.ndarray:
    """Fingers close across the bar (along the drawer axis); the approach axis tilted ``TILT``
    toward the drawer face. Of the two headings, the one nearest the look pose's + 45°, where
    joint 7 is centred: the wrist then never turns far, and a cabinet turning through yaw 0 (the ID
    centre) does not flip the hand (the flip is at yaw 45°, the workspace's edge)."""
    Rc = ex.pose("drawer_handle")[:3, :3]
    ref = yaw_of(ex.env.look_pose()[:3, :3]) + np.pi / 4
    R0 = look_down(nearest_heading(yaw_of(Rc) + np.pi / 2, np.pi, ref))
    return so3_exp(-TILT * Rc[:, 1]) @ R0


def handle_target(ex: ScriptedExpert, back: float = 0.0, pull: float = 0.0) -> np.ndarray:
    """TCP on the bar (``back`` m out along the approach axis), the drawer pulled ``pull`` m."""
    R = grasp_rotation(ex)
    T = ex.pose("drawer_handle")
    if pull:
        key = "pull_origin"
        if key not in ex.memory:
            ex.memory[key] = T.copy()
        T = ex.memory[key]
        p = T[:3, 3] - pull * T[:3, 0]
    else:
        p = T[:3, 3]
    return tcp_at(p + (0.004 - back) * R[:, 2], R)


def held(ex: ScriptedExpert, key: str, back: float = 0.0) -> np.ndarray:
    """The TCP pose where phase ``key`` began (remembered), ``back`` m out along the approach axis."""
    if key not in ex.memory:
        ex.memory[key] = ex.env.tcp_pose()
    T = ex.memory[key].copy()
    T[:3, 3] -= back * T[:3, 2]
    return T


def make_expert(env, replan: bool = True) -> ScriptedExpert:
    env = env.unwrapped
    s = env.cabinet_spec
    phases = [
        Phase("pregrasp", 0, "approach", lambda ex: handle_target(ex, back=0.06), GRIP_PREOPEN, tol=0.008),
        Phase("descend", 0, "approach", lambda ex: handle_target(ex), GRIP_PREOPEN, speed=0.008, tol=0.005,
              fallback="pregrasp", abort_dist=0.02),
        Phase("close", 0, "interact", lambda ex: handle_target(ex), GRIPPER_CLOSED, dwell=8, tol=0.02, timeout=15),
        Phase("pull", 0, "interact", lambda ex: handle_target(ex, pull=PULL * s.travel), GRIPPER_CLOSED,
              speed=0.005, tol=0.012, timeout=60),
        Phase("release", 0, "interact", lambda ex: held(ex, "release"), GRIP_PREOPEN, dwell=6, tol=0.05, timeout=12),
        Phase("retreat", 0, "interact", lambda ex: held(ex, "release", back=0.08), GRIP_PREOPEN, tol=0.02, timeout=40),
        Phase("return", 0, "return", lambda ex: ex.env.look_pose(), GRIP_PREOPEN, speed=0.02, tol=0.02, timeout=60),
    ]
    return ScriptedExpert(env, phases, replan=replan)


TASK = TaskInfo("open_drawer", "SID-OpenDrawer-v0", OpenDrawerEnv, make_expert)
