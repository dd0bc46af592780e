"""Hang-Cup: pick a mug up by its rim and hang it by its handle on the tilted peg of a mug rack."""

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
from tasks.primitives import add_box, add_capsule, add_cylinder_z, add_ring, add_sphere
from tasks.regions import PlacementSpec, Region


@dataclass(frozen=True)
class MugSpec:
    """A mug in its own frame: origin at the centre of its base, handle on +x, the handle's hole
    axis along y (a peg passes through it along the mug's y axis)."""

    r_in: float = 0.034
    r_out: float = 0.040
    height: float = 0.095
    bottom: float = 0.012  # thickness of the bottom disc
    n_seg: int = 20  # wall boxes (even: segments face ±x and ±y, where the fingers close)
    handle_half_y: float = 0.007
    bar: float = 0.010  # thickness of the handle's bars
    hole_x: tuple[float, float] = (0.040, 0.068)  # the hole: 2.8 cm wide (radially) ...
    hole_z: tuple[float, float] = (0.028, 0.072)  # ... and 4.4 cm tall
    density: float = 900.0
    colour: tuple = (0.92, 0.92, 0.88, 1.0)
    handle_colour: tuple = (0.85, 0.3, 0.2, 1.0)

    @property
    def hole_centre(self) -> np.ndarray:
        return np.array([0.5 * sum(self.hole_x), 0.0, 0.5 * sum(self.hole_z)])

    @property
    def r_mid(self) -> float:
        return 0.5 * (self.r_in + self.r_out)


@dataclass(frozen=True)
class RackSpec:
    """A mug tree in its own frame: origin at the centre of its base; the peg leaves the post at
    height ``peg_z`` along +x, tilted up by ``tilt``, and ends in a knob."""

    base_r: float = 0.075
    base_h: float = 0.02
    post_r: float = 0.012
    peg_z: float = 0.24  # where the peg's axis meets the post's axis (high: the hand reaches nearer the base)
    post_top: float = 0.26
    peg_r: float = 0.006
    peg_len: float = 0.06  # from the post's surface to the knob's centre
    tilt: float = np.deg2rad(20.0)
    knob_r: float = 0.0095
    colour: tuple = (0.45, 0.3, 0.18, 1.0)

    @property
    def axis_dir(self) -> np.ndarray:
        return np.array([np.cos(self.tilt), 0.0, np.sin(self.tilt)])

    @property
    def axis_len(self) -> float:
        return self.post_r + self.peg_len

    def axis_point(self, s: float) -> np.ndarray:
        """The point of the peg's axis at ``s`` from the post's axis (rack frame)."""
        return np.array([0.0, 0.0, self.peg_z]) + s * self.axis_dir


def build_mug(builder, shapes, spec: MugSpec) -> None:
    mat = sapien.pysapien.physx.PhysxMaterial(0.8, 0.6, 0.0)
    add_ring(builder, shapes, spec.r_in, spec.r_out, spec.bottom * 0.5, spec.height, spec.colour, n=spec.n_seg,
             density=spec.density, material=mat)
    add_cylinder_z(builder, shapes, (0, 0, spec.bottom / 2), spec.r_out - 0.001, spec.bottom / 2, spec.colour,
                   density=spec.density * 2.0, material=mat)
    (_x0, x1), (z0, z1), b, hy = spec.hole_x, spec.hole_z, spec.bar, spec.handle_half_y
    xs = spec.r_out - 0.004  # the bars start inside the wall
    for zc in (z1 + b / 2, z0 - b / 2):  # top and bottom bars
        add_box(builder, shapes, ((xs + x1 + b) / 2, 0, zc), ((x1 + b - xs) / 2, hy, b / 2), spec.handle_colour,
                density=spec.density, material=mat)
    add_box(builder, shapes, (x1 + b / 2, 0, (z0 + z1) / 2), (b / 2, hy, (z1 - z0) / 2), spec.handle_colour,
            density=spec.density, material=mat)


def build_rack(builder, shapes, spec: RackSpec) -> None:
    add_cylinder_z(builder, shapes, (0, 0, spec.base_h / 2), spec.base_r, spec.base_h / 2, spec.colour, density=5000)
    h = spec.post_top - spec.base_h
    add_cylinder_z(builder, shapes, (0, 0, spec.base_h + h / 2), spec.post_r, h / 2, spec.colour, density=800)
    a = -spec.tilt  # rotation about y by −tilt turns +x up by tilt
    q = [np.cos(a / 2), 0.0, np.sin(a / 2), 0.0]
    centre = spec.axis_point(spec.axis_len / 2)
    add_capsule(builder, shapes, sapien.Pose(p=list(centre), q=q), spec.peg_r, spec.axis_len / 2, spec.colour,
                density=800)
    add_sphere(builder, shapes, spec.axis_point(spec.axis_len), spec.knob_r, spec.colour, density=800)


@register_env("SID-HangCup-v0", max_episode_steps=350)
class HangCupEnv(SIDTaskEnv):
    """
    **Task Description:**
    Pick a mug up by its rim (a top-down grasp across the wall) and hang it by its handle on the
    peg of a mug rack: the peg, tilted upward and ending in a knob, must pass through the handle's
    loop; the mug is released and comes to rest hanging from the peg.

    **Randomizations:**
    - mug and rack xy and yaw from the placement protocol (``placement`` = id | ood | workspace):
      ID regions 10 × 10 cm, ±10°; workspaces 40 × 50 cm, ±60° (the rack's shifted toward +y for
      reach, see its region); the mug's yaw is its handle's heading; OOD also perturbs the start
      look pose
    - with ``clutter=True``, 3-6 primitive distractors (one a cylinder of the mug's size) near the targets

    **Success Conditions:**
    - grasp_mug: the mug is grasped and ≥ 4 cm above the table
    - hang_mug: the rack's peg passes through the mug's handle loop, the mug is off the table, not
      grasped nor touched by the fingers, still (≤ 1.5 cm/s, ≤ 0.1 rad/s) and hangs at rest (its
      centre of mass within 2.5 cm of the vertical plane through the peg)
    """

    task_id = "hang_cup"
    stages = (Stage("mug", "grasp_mug"), Stage("rack", "hang_mug"))
    symmetries = {"mug": "none", "rack": "none"}
    mug_spec = MugSpec()
    rack_spec = RackSpec()
    placement_spec = PlacementSpec(
        regions={
            # handle toward +x (away from the robot) at the nominal yaw
            "mug": Region(nominal=(-0.12, -0.12), nominal_yaw=0.0, workspace=(-0.30, 0.10, -0.25, 0.25)),
            # The peg (rack +x) points along −y at the nominal yaw: the hand hangs the mug top-down
            # with its heading ≈ the rack's yaw + 90°. Reach-limited (measured with the expert and the
            # IK): top-down, the TCP reaches 0.20-0.79 m from the base 0.30 m up but only 0.29-0.81 m
            # 0.15 m up (hence the peg's height: the hand works 0.27-0.34 m up); at the peg it sits
            # ≈ 5 cm on the robot's side of the peg, which points up to 60° toward or away from it:
            # x ∈ [−0.31, 0.09]; y is shifted to [−0.17, 0.33] (the peg points toward −y, so at
            # y < −0.17 the pre-insertion point leaves the reach at x = 0.09). Yaw ±60°.
            "rack": Region(nominal=(-0.08, 0.15), nominal_yaw=-np.pi / 2, workspace=(-0.31, 0.09, -0.17, 0.33)),
        },
        default_separation=0.22,
    )
    look_tcp = (-0.12, 0.0, 0.42, 0.0)
    disturbance_cases = (
        DisturbanceCase("displace_rotate_mug", Trigger("approach", "mug", 0.08), "mug",
                        distance=(0.05, 0.15), angle=(np.deg2rad(15), np.deg2rad(45))),
        DisturbanceCase("move_rack", Trigger("lifted", "mug", 0.03), "rack", distance=(0.05, 0.15)),
    )
    max_steps = 350  # ≈ 2.5 × the expert's median episode (140 steps, id + ood)

    # At rest, hanging: still, and its centre of mass near the vertical plane through the peg (the
    # mug swings ≈ 60° about the peg on release; released upright its centre of mass is 5 cm off
    # that plane). Not exactly in it: a mug resting against the post, or with the peg in a corner
    # of the loop, stays up to ≈ 1.5 cm off.
    still_lin = 0.015  # m/s
    still_ang = 0.1  # rad/s
    equilibrium_tol = 0.025  # m

    def _build_objects(self) -> None:
        mug = self._new_object("mug", lambda b, s: build_mug(b, s, self.mug_spec))
        self._new_object("rack", lambda b, s: build_rack(b, s, self.rack_spec))
        self._mug_com = np.asarray(mug._bodies[0].cmass_local_pose.p, dtype=np.float64)
        self._mug_points = self.object_shapes["mug"].surface_points(600)

    def _place_objects(self, placement, rng) -> None:
        for key in ("mug", "rack"):
            x, y, yaw = placement.objects[key]
            self._place_at_rest(self.objects[key], (x, y, 1e-3), yaw)

    def clutter_lookalikes(self):
        return [("cylinder", (self.mug_spec.r_out, self.mug_spec.height / 2))]

    # -- success
    def mug_grasped(self) -> torch.Tensor:
        return self.lifted_and_grasped("mug")

    def peg_through_handle(self) -> bool:
        """Does the peg's axis (post to knob) cross the mug's y = 0 plane inside the handle's hole?"""
        T_mr = inv(self.object_pose("mug")) @ self.object_pose("rack")
        rs, ms = self.rack_spec, self.mug_spec
        a = (T_mr @ np.append(rs.axis_point(0.0), 1.0))[:3]
        b = (T_mr @ np.append(rs.axis_point(rs.axis_len), 1.0))[:3]
        if a[1] * b[1] > 0 or abs(a[1] - b[1]) < 1e-9:
            return False
        p = a + (a[1] / (a[1] - b[1])) * (b - a)
        return bool(ms.hole_x[0] <= p[0] <= ms.hole_x[1] and ms.hole_z[0] <= p[2] <= ms.hole_z[1])

    def fingers_touch(self, key: str) -> bool:
        obj, agent = self.objects[key], self.agent
        return any(float(torch.linalg.norm(self.scene.get_pairwise_contact_forces(link, obj), dim=-1).max()) > 1e-3
                   for link in (agent.finger1_link, agent.finger2_link))

    def mug_hanging(self) -> bool:
        T_m, T_r = self.object_pose("mug"), self.object_pose("rack")
        if not self.peg_through_handle() or self.is_grasped("mug") or self.fingers_touch("mug"):
            return False
        if (self._mug_points @ T_m[:3, :3].T + T_m[:3, 3])[:, 2].min() < 0.005:
            return False  # touches the table
        mug = self.objects["mug"]
        if float(torch.linalg.norm(mug.linear_velocity[0])) > self.still_lin:
            return False
        if float(torch.linalg.norm(mug.angular_velocity[0])) > self.still_ang:
            return False
        com = T_m[:3, :3] @ self._mug_com + T_m[:3, 3]
        d = T_r[:3, :3] @ self.rack_spec.axis_dir
        n = np.array([-d[1], d[0], 0.0])
        n /= max(np.linalg.norm(n), 1e-9)
        return abs(float(n @ (com - T_r[:3, 3]))) <= self.equilibrium_tol

    def stage_checks(self) -> list[torch.Tensor]:
        return [self.mug_grasped(), torch.tensor([self.mug_hanging()], device=self.device)]


# ---------------------------------------------------------------------------- expert
GRIPPER_RELEASE = -0.2  # ≈ 1 cm per finger: frees the wall without sweeping the inner finger into the mug
GRIP_DEPTH = 0.02  # TCP below the rim when grasping
PRE_INSERT = 0.028  # m beyond the knob, along the peg, where the hole starts its insertion
HANG_S = 0.012 + 0.03  # where the hole is released along the peg (from the post's axis)
CLEAR = 0.025  # m, the carried mug's bottom above the rack's top on its way
REACH_COMFORT = 0.55  # m from the robot's base: the hand's most comfortable distance ...
REACH_MIN, REACH_MAX = 0.25, 0.77  # ... and its limits at the peg's height (measured with the IK)
Q7_LOOK = 0.785  # joint 7 at the look pose (heading 0)
Q7_MAX = 2.6  # rad: joint 7's limit (2.90) less a margin for the other joints' share of the heading


def _look_yaw(ex) -> float:
    return yaw_of(ex.env.look_pose()[:3, :3])


def _distractor_discs(env) -> list[tuple[np.ndarray, float, float]]:
    """(xy, footprint radius, top height) of every active distractor."""
    out = []
    for i in env.active_distractors:
        p = env.distractors[i].pose.p[0].cpu().numpy().astype(np.float64)
        shapes = env.distractor_shapes[i]
        out.append((p[:2], shapes.footprint_radius(), float(p[2]) + shapes.height()))
    return out


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def _headings(yaw: float, look_yaw: float) -> list[float]:
    """The two headings ``yaw`` and ``yaw + π`` (same top-down grasp, fingers swapped), each written
    within ±π of the look heading, which is how the wrist turns to them from the look pose."""
    return [look_yaw + _wrap(yaw + k * np.pi - look_yaw) for k in (0, 1)]


def wrist_ok(env, xy: np.ndarray, yaw: float, look_yaw: float) -> bool:
    """Is a top-down heading at xy within joint 7's range, reached from the look pose? For a vertical
    hand q7 ≈ q7(look) + azimuth − (heading − look heading); keep 0.3 rad off the ±2.90 limits."""
    d = xy - env.base_pose()[:2, 3]
    q7 = Q7_LOOK + float(np.arctan2(d[1], d[0])) - (yaw - look_yaw)
    return abs(q7) <= Q7_MAX and abs(yaw - look_yaw) <= np.deg2rad(170.0)


def reach_cost(d: float) -> float:
    return 100.0 * (max(0.0, REACH_MIN - d) + max(0.0, d - REACH_MAX)) + 0.5 * abs(d - REACH_COMFORT)


def outer_finger_cost(env, T_mug: np.ndarray, side: float) -> float:
    """How crowded the outer finger's drop zone is for a grasp at mug-local y = side · r_mid."""
    ms = env.mug_spec
    finger = T_mug[:3, 3] + side * T_mug[:3, 1] * (ms.r_mid + 0.053)  # outer finger's centre (pads 4.0-6.6 cm out)
    finger_bottom = T_mug[2, 3] + ms.height - GRIP_DEPTH - 0.0095
    cost = 0.0
    for c, r, top in _distractor_discs(env):
        if top < finger_bottom - 0.005:
            continue
        gap = np.linalg.norm(finger[:2] - c) - r - 0.02
        if gap < 0.01:
            cost += 10.0 + (0.01 - gap) * 100
    return cost


def plan_grasp(env, T_mug: np.ndarray, T_rack: np.ndarray, look_yaw: float, prev: dict | None = None) -> dict:
    """Choose the grasp (TCP heading ``psi_g`` and wall side ``side``: mug-local y = ±r_mid) and the
    hanging heading ``psi_t`` of the TCP. The fingers close along the mug's y axis, so the TCP's
    heading is the mug's up to π; which of the two the hand takes at the grasp and at the peg
    decides whether the mug hangs on the robot's side of the peg or beyond it. Among the
    combinations within joint 7's range, the cheapest in wrist turn, reach (the hand ≥ 0.25 m and
    ≤ 0.77 m from the base at the peg) and clutter around the outer finger."""
    ms, rs = env.mug_spec, env.rack_spec
    psi_m = yaw_of(T_mug[:3, :3])
    d = T_rack[:3, :3] @ rs.axis_dir
    peg_yaw = float(np.arctan2(d[1], d[0]))
    base = env.base_pose()[:2, 3]
    s_pre = rs.axis_len + PRE_INSERT
    holes = [(T_rack @ np.append(rs.axis_point(s), 1.0))[:2] for s in (HANG_S, s_pre)]
    best = None
    for psi_g in _headings(psi_m, look_yaw):
        delta = psi_m - psi_g  # mug heading in the hand (0 or π)
        for side in (1.0, -1.0):
            grasp_xy = (T_mug @ np.array([0.0, side * ms.r_mid, 0.0, 1.0]))[:2]
            if not wrist_ok(env, grasp_xy, psi_g, look_yaw):
                continue
            for psi_t in _headings(peg_yaw - np.pi / 2 - delta, look_yaw):
                psi_h = psi_t + delta  # the mug's heading on the peg (its y axis along the peg)
                ex_ = np.array([np.cos(psi_h), np.sin(psi_h)])
                ey_ = np.array([-np.sin(psi_h), np.cos(psi_h)])
                tcps = [h - ex_ * ms.hole_centre[0] + side * ey_ * ms.r_mid for h in holes]
                if not all(wrist_ok(env, t, psi_t, look_yaw) for t in tcps):
                    continue
                cost = 0.2 * (abs(psi_g - look_yaw) + abs(psi_t - look_yaw))
                cost += sum(reach_cost(float(np.linalg.norm(t - base))) for t in tcps)
                cost += outer_finger_cost(env, T_mug, side)
                if prev is not None and abs(_wrap(prev["psi_g"] - psi_g)) < 0.5 and prev["side"] == side \
                        and abs(_wrap(prev["psi_t"] - psi_t)) < 0.5:
                    cost -= 0.05  # hysteresis
                if best is None or cost < best["cost"]:
                    best = {"psi_g": psi_g, "side": side, "psi_t": psi_t, "cost": cost}
    if best is None:  # nothing within the wrist's range: the nearest headings
        psi_g = nearest_heading(psi_m, np.pi, look_yaw)
        best = {"psi_g": psi_g, "side": 1.0, "cost": np.inf,
                "psi_t": nearest_heading(peg_yaw - np.pi / 2 - (psi_m - psi_g), np.pi, look_yaw)}
    return best


def grasp_phases(env, stage: int, lift: float = 0.10) -> list[Phase]:
    """Top-down grasp of the mug's wall at mug-local ±y (the fingers close across the wall, the
    handle well clear of the outer finger), then lift."""
    ms = env.mug_spec

    def plan(ex) -> dict:
        p = ex.memory.get("plan")
        if p is None or ex.phase.name == "pregrasp":  # re-planned until the descent starts
            p = plan_grasp(ex.env, ex.pose("mug"), ex.pose("rack"), _look_yaw(ex), p)
            ex.memory["plan"] = p
        return p

    def grasp_pose(ex, dz):
        T, p = ex.pose("mug"), plan(ex)
        xyz = (T @ np.array([0.0, p["side"] * ms.r_mid, ms.height - GRIP_DEPTH + dz, 1.0]))[:3]
        # TCP x ∥ mug x (fingers close along mug y), the planned one of its two headings
        yaw = nearest_heading(yaw_of(T[:3, :3]), np.pi, p["psi_g"])
        return tcp_at(xyz, look_down(yaw))

    def lifted(ex):
        T = ex.memory.get("grasp_tcp")
        if T is None:
            T = ex.env.tcp_pose()
            ex.memory["grasp_tcp"] = T
            ex.memory["grasp_in_hand"] = inv(T) @ ex.pose("mug")  # the planned in-hand pose (open loop)
        return tcp_at(T[:3, 3] + np.array([0, 0, lift]), T[:3, :3])

    return [
        Phase("pregrasp", stage, "approach", lambda ex: grasp_pose(ex, 0.10), GRIPPER_OPEN, tol=0.008),
        Phase("descend", stage, "approach", lambda ex: grasp_pose(ex, 0.0), GRIPPER_OPEN, speed=0.008, tol=0.004,
              fallback="pregrasp", abort_dist=0.02),
        Phase("close", stage, "interact", lambda ex: grasp_pose(ex, 0.0), GRIPPER_CLOSED, dwell=8, tol=0.02,
              timeout=15),
        Phase("lift", stage, "interact", lifted, GRIPPER_CLOSED, speed=0.01, tol=0.015),
    ]


def in_hand(ex) -> np.ndarray:
    """The mug's pose in the TCP frame: measured when re-planning, the planned grasp otherwise."""
    if ex.replan:
        return inv(ex.env.tcp_pose()) @ ex.pose("mug")
    return ex.memory.get("grasp_in_hand", inv(ex.env.tcp_pose()) @ ex.env.object_pose("mug"))


def hang_phases(env, stage: int) -> list[Phase]:
    """Carry the mug so that the handle's hole lies on the peg's axis beyond the knob, slide it
    along the axis toward the post, lower it onto the peg, open the fingers and back away."""
    ms, rs = env.mug_spec, env.rack_spec
    hole = np.append(ms.hole_centre, 1.0)
    drop = (ms.hole_z[1] - ms.hole_centre[2]) - rs.peg_r / np.cos(rs.tilt) - 0.002  # bar 2 mm above the peg

    def hang_yaw(ex, T_th) -> float:
        """TCP heading that puts the mug's y axis along the peg, nearest the previous choice."""
        d = ex.pose("rack")[:3, :3] @ rs.axis_dir
        peg_yaw = float(np.arctan2(d[1], d[0]))
        delta = yaw_of(look_down(0.0) @ T_th[:3, :3])  # mug heading when the TCP heading is 0
        plan = ex.memory.get("plan")
        ref = plan["psi_t"] if plan else _look_yaw(ex)
        yaw = nearest_heading(peg_yaw - np.pi / 2 - delta, np.pi, ref)
        ex.memory["hang_yaw"] = yaw
        return yaw

    def hole_at(ex, s: float, dz: float = 0.0, frozen: bool = False):
        """TCP target that puts the handle's hole centre on the peg axis at s (+ dz up)."""
        if frozen:  # lowering onto the peg: the grasp as it was when the hole reached the peg
            T_th = ex.memory.get("hang_in_hand")
            if T_th is None:
                T_th = ex.memory["hang_in_hand"] = in_hand(ex)
        else:
            ex.memory.pop("hang_in_hand", None)
            T_th = in_hand(ex)
        q = (ex.pose("rack") @ np.append(rs.axis_point(s), 1.0))[:3] + np.array([0, 0, dz])
        R = look_down(hang_yaw(ex, T_th))
        return tcp_at(q - R @ (T_th @ hole)[:3], R)

    s_pre = rs.axis_len + PRE_INSERT
    # the hole above the pre-insertion point, the mug's bottom clear of the rack's top; from there
    # the mug descends vertically: beside the peg, its body and handle clear the knob
    above_dz = rs.post_top + CLEAR - (rs.axis_point(s_pre)[2] - ms.hole_centre[2])

    def above_pre(ex):
        return hole_at(ex, s_pre, above_dz)

    def retreat(ex):
        T = ex.memory.get("release_tcp")
        if T is None:
            T = ex.env.tcp_pose()
            ex.memory["release_tcp"] = T
        return tcp_at(T[:3, 3] + np.array([0, 0, 0.10]), T[:3, :3])

    return [
        Phase("carry_above", stage, "approach", above_pre, GRIPPER_CLOSED, tol=0.01),
        Phase("carry_pre", stage, "approach", lambda ex: hole_at(ex, s_pre), GRIPPER_CLOSED, speed=0.008, tol=0.004,
              fallback="carry_above", abort_dist=0.03),
        Phase("insert", stage, "interact", lambda ex: hole_at(ex, HANG_S), GRIPPER_CLOSED, speed=0.005, tol=0.004,
              fallback="carry_above", abort_dist=0.03),
        Phase("lower", stage, "interact", lambda ex: hole_at(ex, HANG_S, -drop, frozen=True), GRIPPER_CLOSED,
              speed=0.003, tol=0.003, timeout=30),
        Phase("release", stage, "interact", lambda ex: hole_at(ex, HANG_S, -drop, frozen=True), GRIPPER_RELEASE,
              dwell=8, tol=0.02, timeout=20),
        Phase("retreat", stage, "interact", retreat, GRIPPER_RELEASE, speed=0.008, tol=0.01, timeout=40),
        Phase("settle", stage, "return", lambda ex: ex.env.look_pose(), GRIPPER_OPEN, speed=0.015, tol=0.01,
              dwell=80, timeout=200),
    ]


def return_phase(stage: int, name: str, gripper: float) -> Phase:
    return Phase(name, stage, "return", lambda ex: ex.env.look_pose(), gripper, speed=0.02, tol=0.01)


def make_expert(env, replan: bool = True) -> ScriptedExpert:
    env = env.unwrapped
    phases = grasp_phases(env, 0) + [return_phase(0, "return_0", GRIPPER_CLOSED)] + hang_phases(env, 1)
    return ScriptedExpert(env, phases, replan=replan)


TASK = TaskInfo("hang_cup", "SID-HangCup-v0", HangCupEnv, make_expert)
