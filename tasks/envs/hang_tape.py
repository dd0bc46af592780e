"""Hang-Tape: pick a roll of tape up by its wall and hang it by its hole on the peg of a hook."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien
import torch
from mani_skill.utils.registration import register_env
from scipy.spatial.transform import Rotation

from tasks.base import SIDTaskEnv, Stage, TaskInfo
from tasks.disturbances import DisturbanceCase, Trigger
from tasks.expert import GRIPPER_CLOSED, Phase, ScriptedExpert, tcp_at
from tasks.geometry import inv, look_down
from tasks.primitives import add_box, add_capsule, add_ring
from tasks.regions import PlacementSpec, Region


@dataclass(frozen=True)
class TapeSpec:
    """A roll of tape lying flat: a hollow cylinder, origin at the centre of its base, axis z."""

    r_in: float = 0.030
    r_out: float = 0.045
    height: float = 0.028
    n_seg: int = 16
    density: float = 700.0  # ≈ 70 g
    colour: tuple = (0.86, 0.78, 0.52, 1.0)

    @property
    def r_mid(self) -> float:
        return 0.5 * (self.r_in + self.r_out)

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.5 * self.height])


@dataclass(frozen=True)
class HookSpec:
    """A hook in its own frame: origin on its heavy base plate, under the hanging tape; a square
    post at +x whose peg leaves the post's axis at height ``peg_z`` toward −x, tilted up by
    ``tilt`` (the tape slides toward the post, never off the tip). The hand hangs the tape moving
    along the peg toward the post: at yaw ψ its heading is ψ.

    Why the origin is not under the post: the placement yaw turns the hook about its origin, and
    where the hand works relative to it decides what the arm must reach. With the hanging hand
    (TCP) above the origin (the post 12 cm further on), the hand at the peg stays inside the
    reachable band over the whole workspace and yaw range (measured with the expert's IK: with
    the TCP 4.5 cm on the tip's side of the origin, 13 % of workspace × yaw placements were out of
    reach, with it 1.5 cm on the post's side, 3 %)."""

    base_half: tuple = (0.0875, 0.055, 0.01)
    base_x: float = 0.0575  # the base's centre: it reaches from 3 cm behind the origin to past the post
    post_x: float = 0.12
    post_half: float = 0.011
    post_top: float = 0.27
    peg_z: float = 0.23
    tilt: float = np.deg2rad(15.0)
    peg_r: float = 0.006
    peg_len: float = 0.10  # from the post's axis to the centre of the tip's cap
    colour: tuple = (0.25, 0.27, 0.32, 1.0)
    base_colour: tuple = (0.35, 0.35, 0.38, 1.0)

    @property
    def axis_dir(self) -> np.ndarray:
        """Unit direction of the peg from the post to its tip (hook frame)."""
        return np.array([-np.cos(self.tilt), 0.0, np.sin(self.tilt)])

    def axis_point(self, s: float) -> np.ndarray:
        return np.array([self.post_x, 0.0, self.peg_z]) + s * self.axis_dir


def build_tape(builder, shapes, spec: TapeSpec) -> None:
    mat = sapien.pysapien.physx.PhysxMaterial(static_friction=1.0, dynamic_friction=0.9, restitution=0.0)
    add_ring(builder, shapes, spec.r_in, spec.r_out, 0.0, spec.height, spec.colour, n=spec.n_seg,
             density=spec.density, material=mat)


def build_hook(builder, shapes, spec: HookSpec) -> None:
    bx, by, bz = spec.base_half
    add_box(builder, shapes, (spec.base_x, 0, bz), spec.base_half, spec.base_colour, density=8000)
    h = 0.5 * (spec.post_top - 2 * bz)
    add_box(builder, shapes, (spec.post_x, 0, 2 * bz + h), (spec.post_half, spec.post_half, h), spec.colour,
            density=800)
    # capsules lie along their local x: rotate +x onto the peg's direction (about y by π + tilt)
    a = np.pi + spec.tilt
    q = [np.cos(a / 2), 0.0, np.sin(a / 2), 0.0]
    centre = spec.axis_point(0.5 * spec.peg_len)
    add_capsule(builder, shapes, sapien.Pose(p=list(centre), q=q), spec.peg_r, 0.5 * spec.peg_len, spec.colour,
                density=800)


@register_env("SID-HangTape-v0", max_episode_steps=400)
class HangTapeEnv(SIDTaskEnv):
    """
    **Task Description:**
    Pick up a roll of tape lying flat on the table (a top-down grasp across its wall), turn it up
    so that its hole faces the hook, slide it onto the hook's peg (horizontal but for a 15° upward
    tilt, so that the tape cannot slide off) and let go: the tape hangs from the peg.

    **Randomizations:**
    - tape and hook xy and yaw from the placement protocol (``placement`` = id | ood | workspace):
      ID regions 10 × 10 cm, ±10°; workspace 40 × 50 cm, ±60° (the hook ±45°: reach, see its
      region); OOD also perturbs the start look pose
    - with ``clutter=True``, 3-6 primitive distractors (one a cylinder of the tape's size) near the targets

    **Success Conditions:**
    - grasp_tape: the tape is grasped and ≥ 4 cm above the table
    - hang_tape: the hook's peg passes through the tape's hole (the peg's axis crosses the ring's
      mid-plane inside the hole), the tape is off the table, released (not grasped, no contact
      with the gripper), still (≤ 3 cm/s, ≤ 0.5 rad/s) and in equilibrium (its centre within 8 mm of the
      vertical plane through the peg)
    """

    task_id = "hang_tape"
    stages = (Stage("tape", "grasp_tape"), Stage("hook", "hang_tape"))
    symmetries = {"tape": "z", "hook": "none"}
    tape_spec = TapeSpec()
    hook_spec = HookSpec()
    placement_spec = PlacementSpec(
        regions={
            "tape": Region(nominal=(-0.10, -0.14), workspace=(-0.30, 0.10, -0.25, 0.25)),
            # Reach-limited (measured with the expert's IK over the workspace): the hand at the peg
            # is pitched 60° from top-down toward the hook's heading (the peg's direction), which puts
            # the wrist 18 cm behind the TCP. Headings beyond [0°, 90°] (the peg pointing back at the
            # robot's left or its right) run joints 4/6 into their limits near the base or out of reach
            # at the far right; yaw ±45° about 45°. The box is shifted 5 cm away from the base
            # (x ∈ [−0.25, 0.15]: nearer, forward headings fold the arm to joint 4's limit) and
            # 5 cm left (far right with a leftward heading is out of reach).
            "hook": Region(nominal=(-0.05, 0.12), nominal_yaw=np.deg2rad(45.0), workspace=(-0.25, 0.15, -0.20, 0.30),
                           ws_yaw_half=np.deg2rad(45.0),
                           reach_limit="hand at the peg pitched 60 deg: headings outside [0, 90] deg hit joints 4/6 (see comment)"),
        },
        default_separation=0.26,  # origins; the hook's post is 12 cm from its origin
    )
    look_tcp = (-0.12, 0.0, 0.42, 0.0)
    disturbance_cases = (
        DisturbanceCase("displace_tape", Trigger("approach", "tape", 0.12), "tape", distance=(0.05, 0.15)),
        DisturbanceCase("move_hook", Trigger("lifted", "tape", 0.03), "hook", distance=(0.05, 0.15)),
    )
    max_steps = 400  # ≈ 2.5 × the expert's median episode (≈ 160 steps, id + ood)

    still_lin = 0.03  # m/s
    still_ang = 0.5  # rad/s
    equilibrium_tol = 0.008  # m

    def _build_objects(self) -> None:
        self._new_object("tape", lambda b, s: build_tape(b, s, self.tape_spec))
        self._new_object("hook", lambda b, s: build_hook(b, s, self.hook_spec))
        self._tape_points = self.object_shapes["tape"].surface_points(400)

    def _place_objects(self, placement, rng) -> None:
        for key in ("tape", "hook"):
            x, y, yaw = placement.objects[key]
            self._place_at_rest(self.objects[key], (x, y, 1e-3), yaw)

    def clutter_lookalikes(self):
        return [("cylinder", (self.tape_spec.r_out, self.tape_spec.height / 2))]

    # -- success
    def tape_grasped(self) -> torch.Tensor:
        return self.lifted_and_grasped("tape")

    def peg_through_hole(self) -> bool:
        """Does the peg's axis (post to tip) cross the ring's mid-plane inside its hole?"""
        T_th = inv(self.object_pose("tape")) @ self.object_pose("hook")
        ts, hs = self.tape_spec, self.hook_spec
        a = (T_th @ np.append(hs.axis_point(0.0), 1.0))[:3] - ts.centre
        b = (T_th @ np.append(hs.axis_point(hs.peg_len + hs.peg_r), 1.0))[:3] - ts.centre
        if a[2] * b[2] > 0 or abs(a[2] - b[2]) < 1e-9:
            return False
        p = a + (a[2] / (a[2] - b[2])) * (b - a)
        return bool(np.hypot(p[0], p[1]) < ts.r_in)

    def tape_touches_gripper(self) -> bool:
        tape = self.objects["tape"]
        links = (self.agent.finger1_link, self.agent.finger2_link, self.agent.robot.links_map["panda_hand"])
        return any(float(torch.linalg.norm(self.scene.get_pairwise_contact_forces(link, tape)[0])) > 1e-3 for link in links)

    def tape_hanging(self) -> bool:
        if not self.peg_through_hole() or self.is_grasped("tape") or self.tape_touches_gripper():
            return False
        T = self.object_pose("tape")
        if (self._tape_points @ T[:3, :3].T + T[:3, 3])[:, 2].min() < 0.01:
            return False  # touches the table
        tape = self.objects["tape"]
        if (float(torch.linalg.norm(tape.linear_velocity[0])) > self.still_lin
                or float(torch.linalg.norm(tape.angular_velocity[0])) > self.still_ang):
            return False
        # in equilibrium, not at the turning point of a swing: the centre of mass below the peg
        root, d, _ = peg_frame(self.object_pose("hook"), self.hook_spec)
        c = (T @ np.append(self.tape_spec.centre, 1.0))[:3]
        across = np.cross(d, [0.0, 0.0, 1.0])
        return abs(float((c - root) @ across)) / max(float(np.linalg.norm(across)), 1e-9) <= self.equilibrium_tol

    def stage_checks(self) -> list[torch.Tensor]:
        return [self.tape_grasped(), torch.tensor([self.tape_hanging()], device=self.device)]


# ---------------------------------------------------------------------------- expert
def gripper_action(width: float) -> float:
    """Normalised gripper action for a per-finger opening (m): −1 → −0.01, +1 → 0.04."""
    return float(np.clip((width + 0.01) / 0.05 * 2.0 - 1.0, -1.0, 1.0))


GRIPPER_PRE = gripper_action(0.025)  # pads 2.5 cm off the TCP: the inner finger fits in the hole
GRIPPER_RELEASE = gripper_action(0.02)
GRASP_Z = 0.016  # TCP height at the grasp (finger tips 6.5 mm above the table)
INSERT_TILT = np.deg2rad(15.0)  # the ring's axis pitched this much below the peg's while hung on
# the peg's axis this far above the hole's centre while inserting: its tip clears the inner finger,
# the ring's front face clears the peg (for the tilt above: 1.35-1.6 cm)
OFF_IN = 0.015
SEAT_GAP = 0.002  # the hole's top 2 mm above the peg when the fingers open
PRE_GAP = 0.03  # the ring's face this far beyond the tip before it slides on
HANG_BACK = 0.022  # the ring's centre this far from the tip (toward the post) when released
VIA_Z = 0.40  # TCP height on the way to the hook over its post (the hand's lower edge clears the post)
HOOK_PATH_CLEAR = 0.10  # the turned hand and tape reach this far below the TCP
LIFT = 0.12
HOOK_CLEAR = 0.15  # m: a top-down hand passing nearer the hook's post or peg (xy) goes over it ...
SAFE_ABOVE = 0.06  # ... this much above the post's top (finger tips and the tape's bottom 4 cm clear)
MARGIN = 0.25  # rad: a planned path keeps every joint this far off its limits (the real path differs a little)
RETRACT = 0.08
# Where the hand holds the ring at the hook: the hole's centre at ``roll`` from straight above the
# TCP (about the peg); the inner finger is the one on +y (s = +1) or −y (s = −1). |roll| ≤ 60° keeps
# the inner finger clear of the peg. Tried in this order; the first whose whole path the IK reaches wins.
HOLDS = tuple((s, np.deg2rad(r)) for r in (0, 30, -30, 60, -60) for s in (1, -1))


def peg_frame(T_hook: np.ndarray, hs: HookSpec):
    """World peg root, unit direction (root → tip) and the unit normal 'up' across the peg."""
    root = (T_hook @ np.append(hs.axis_point(0.0), 1.0))[:3]
    d = T_hook[:3, :3] @ hs.axis_dir
    up = np.array([0.0, 0.0, 1.0])
    n = up - (up @ d) * d
    return root, d, n / np.linalg.norm(n)


def hang_rotation(T_hook: np.ndarray, hs: HookSpec, hold) -> tuple[np.ndarray, np.ndarray]:
    """TCP rotation at the hook: z along the peg toward the post, pitched ``INSERT_TILT`` further
    down (a milder turn from top-down; the hole is wide enough), the hole's centre (s·y) at
    ``roll`` from the ring's up normal about z. Also returns that up normal n' (⟂ z)."""
    s, roll = hold
    _, d, n = peg_frame(T_hook, hs)
    z = -np.cos(INSERT_TILT) * d - np.sin(INSERT_TILT) * n
    n2 = np.cos(INSERT_TILT) * n - np.sin(INSERT_TILT) * d
    y = s * (np.cos(roll) * n2 + np.sin(roll) * np.cross(z, n2))
    return np.stack([np.cross(y, z), y, z], 1), n2


def grasp_rotation(R_hang: np.ndarray) -> np.ndarray:
    """The top-down TCP rotation nearest to ``R_hang`` (the least turn from grasp to hook)."""
    x, y = R_hang[:, 0], R_hang[:, 1]
    return look_down(float(np.arctan2(x[1] + y[0], x[0] - y[1])))


def grasp_tcp(T_tape: np.ndarray, T_hook: np.ndarray, hs: HookSpec, ts: TapeSpec, hold, dz: float = 0.0):
    R = grasp_rotation(hang_rotation(T_hook, hs, hold)[0])
    c = T_tape[:3, 3]
    xy = c[:2] - hold[0] * ts.r_mid * R[:2, 1]
    return tcp_at(np.array([xy[0], xy[1], c[2] + GRASP_Z + dz]), R)


def near_hook(a, b, T_hook: np.ndarray, hs: HookSpec, clearance: float, radius: float = HOOK_CLEAR,
              peg_part: float = 1.0) -> bool:
    """Does the straight TCP path a → b (world xyz) pass within ``radius`` (xy) of the hook's post
    or peg (its first ``peg_part`` from the post) less than ``clearance`` above it?"""
    a, b = np.asarray(a, dtype=np.float64)[:3], np.asarray(b, dtype=np.float64)[:3]
    ab = b[:2] - a[:2]
    for t in np.linspace(0.0, peg_part * hs.peg_len, 5):
        q = hs.axis_point(t)
        top = hs.post_top if t == 0.0 else q[2] + hs.peg_r
        p = (T_hook @ np.array([q[0], q[1], 0.0, 1.0]))[:2]
        k = float(np.clip((p - a[:2]) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
        if np.linalg.norm(a[:2] + k * ab - p) < radius and a[2] + k * (b[2] - a[2]) < top + clearance:
            return True
    return False


def grasp_waypoints(T_tape, T_hook, hs: HookSpec, ts: TapeSpec, hold, look: np.ndarray) -> list[np.ndarray]:
    """Top-down TCP poses of the grasp: over the tape (above the hook's top when the way from
    the look pose passes the hook), above the grasp, the grasp, the lift (as high, when the way back
    passes the hook)."""
    G = grasp_tcp(T_tape, T_hook, hs, ts, hold)
    high = hs.post_top + SAFE_ABOVE
    up = G.copy()
    up[2, 3] += 0.10
    over = up.copy()
    if near_hook(look[:3, 3], up[:3, 3], T_hook, hs, SAFE_ABOVE):
        over[2, 3] = high
    lift = G.copy()
    lift[2, 3] += LIFT
    if near_hook(lift[:3, 3], look[:3, 3], T_hook, hs, SAFE_ABOVE):
        lift[2, 3] = max(lift[2, 3], high)
    return [over, up, G, lift]


def nominal_in_hand(ts: TapeSpec, hold) -> np.ndarray:
    """The tape's pose in the TCP frame right after the planned grasp."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = (0.0, hold[0] * ts.r_mid, GRASP_Z)
    return T


def ring_tcp(T_hook: np.ndarray, hs: HookSpec, ts: TapeSpec, hold, T_rt: np.ndarray, s_ax: float, off: float,
             dz: float = 0.0) -> np.ndarray:
    """TCP target that puts the ring's centre on the peg's axis point s_ax (from the post), ``off``
    below the axis (across it), the ring's axis along the peg (+ dz up); ``T_rt`` is the tape in the
    TCP frame (measured), whose tilt in the hand is corrected."""
    a_t = T_rt[:3, 2]  # the ring's axis in the TCP frame, nominally −z
    c_t = (T_rt @ np.append(ts.centre, 1.0))[:3]
    Q, _ = Rotation.align_vectors([[0, 0, -1.0 if a_t[2] <= 0 else 1.0]], [a_t])
    R_h, n2 = hang_rotation(T_hook, hs, hold)
    R = R_h @ Q.as_matrix()
    root, d, _ = peg_frame(T_hook, hs)
    return tcp_at(root + s_ax * d - off * n2 + np.array([0, 0, dz]) - R @ c_t, R)


def hook_via(T_pre: np.ndarray, look: np.ndarray, T_hook: np.ndarray, hs: HookSpec) -> np.ndarray:
    """Where the carried tape heads first: straight to the pre-insertion pose, unless that way
    passes low over the hook (the look pose on the post's side): then to the lowest point above
    it (≤ VIA_Z) from which the way is clear, and down."""
    T = T_pre.copy()
    for z in np.arange(T_pre[2, 3], VIA_Z, 0.02):
        T[2, 3] = z
        if not near_hook(look[:3, 3], T[:3, 3], T_hook, hs, HOOK_PATH_CLEAR, peg_part=0.5):
            return T
    T[2, 3] = max(T_pre[2, 3], VIA_Z)
    return T


class Planner:
    """Checks with the controller's IK that a hold's whole path is reachable (grasp: look → above
    the grasp → grasp → lift; hook: look → via → pre-insertion → hang → retract)."""

    def __init__(self, env):
        self.env = env
        arm = env.agent.controller.controllers["arm"]
        self.kin = arm.kinematics
        lim = env.agent.robot.get_qlimits()[0].cpu().numpy()
        self.lo, self.hi = lim[:, 0], lim[:, 1]
        self.q_look = env._look_qpos(env.placement.look_offset).cpu().numpy().astype(np.float64)
        self.T_base_inv = inv(env.base_pose())

    def _solve(self, q, T):
        from tasks.robot import solve_ik

        Tb = self.T_base_inv @ T
        qa, ok = solve_ik(self.kin.pmodel, self.kin.end_link_idx, Tb, q, self.lo, self.hi, self.q_look)
        if not ok:
            qb, ok = solve_ik(self.kin.pmodel, self.kin.end_link_idx, Tb, self.q_look, self.lo, self.hi, self.q_look,
                              iters=100)
            if ok:
                qa = qb
        q = q.copy()
        q[:7] = qa
        return q, ok

    def path_failures(self, q, poses) -> tuple[int, float, np.ndarray]:
        """IK failures along the straight-line path through ``poses``, the least joint-limit
        margin (rad) on the way, and the final configuration."""
        fails, margin = 0, np.inf
        for A, B in zip(poses[:-1], poses[1:], strict=True):
            ang = np.linalg.norm(Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).as_rotvec())
            n = int(max(1, np.ceil(ang / 0.2), np.ceil(np.linalg.norm(B[:3, 3] - A[:3, 3]) / 0.05)))
            rots = Rotation.from_matrix(np.stack([A[:3, :3], B[:3, :3]]))
            for k in range(1, n + 1):
                t = k / n
                T = np.eye(4)
                T[:3, :3] = (rots[0] * Rotation.from_rotvec(t * (rots[0].inv() * rots[1]).as_rotvec())).as_matrix()
                T[:3, 3] = (1 - t) * A[:3, 3] + t * B[:3, 3]
                q, ok = self._solve(q, T)
                fails += not ok
                margin = min(margin, float(np.min(np.minimum(q[:7] - self.lo[:7], self.hi[:7] - q[:7]))))
        return fails, margin, q

    def hook_poses(self, T_hook, hold, T_rt):
        ts, hs = self.env.tape_spec, self.env.hook_spec
        pre = ring_tcp(T_hook, hs, ts, hold, T_rt, s_pre(ts, hs), OFF_IN)
        via = hook_via(pre, self.env.look_pose(), T_hook, hs)
        hang = ring_tcp(T_hook, hs, ts, hold, T_rt, s_hang(hs), off_seat(ts, hs))
        retract = hang.copy()
        retract[:3, 3] += -RETRACT * hang[:3, 2] + np.array([0, 0, 0.02])
        return [via, pre, hang, retract]

    def obstacles(self, T_hook) -> list[tuple[np.ndarray, float, float]]:
        """(xy, radius, top height) discs of what the hand must not touch at the grasp: the active
        distractors and the hook (its post, its peg, its base plate)."""
        env, hs = self.env, self.env.hook_spec
        out = []
        for i in env.active_distractors:
            c = env.distractors[i].pose.p[0].cpu().numpy().astype(np.float64)
            shapes = env.distractor_shapes[i]
            out.append((c[:2], shapes.footprint_radius(), float(c[2]) + shapes.height()))

        def at(x, y):
            return (T_hook @ np.array([x, y, 0.0, 1.0]))[:2]

        out.append((at(hs.post_x, 0.0), hs.post_half * 1.42, hs.post_top))
        for t in np.linspace(0.0, hs.peg_len, 5):
            p = hs.axis_point(t)
            out.append((at(p[0], 0.0), hs.peg_r, p[2] + hs.peg_r))
        bx, by, bz = hs.base_half
        for x in np.linspace(hs.base_x - bx + by / 2, hs.base_x + bx - by / 2, 4):
            for y in (-by / 2, by / 2):
                out.append((at(x, y), by / 2 * 1.42, 2 * bz))
        return out

    def clutter_cost(self, T_grasp, T_hook) -> float:
        """Obstacles under the outer finger or the hand at the grasp (and above it)."""
        cost = 0.0
        p, x, y = T_grasp[:3, 3], T_grasp[:3, 0], T_grasp[:3, 1]
        for c, r, top in self.obstacles(T_hook):
            rel = c - p[:2]
            u, v = float(rel @ x[:2]), float(rel @ y[:2])
            # fingers: |u| ≤ 1.1 cm, |v| ∈ [2.5, 5.1] cm, down to the table; the hand: |u| ≤ 3.2, |v| ≤ 10.4 cm, above 5 cm
            if abs(u) < 0.011 + r + 0.01 and 0.025 - r - 0.01 < abs(v) < 0.051 + r + 0.01:
                cost += 10.0
            if top > p[2] + 0.03 and abs(u) < 0.032 + r + 0.015 and abs(v) < 0.104 + r + 0.015:
                cost += 10.0
        return cost

    def plan(self, T_tape, T_hook, holds=HOLDS, q_hook=None, T_rt=None) -> tuple:
        """The first hold whose paths the IK reaches everywhere with every joint ≥ MARGIN off its
        limits, else the one with the fewest failures (then clutter, then the widest margin)."""
        ts, hs = self.env.tape_spec, self.env.hook_spec
        look = self.env.look_pose()
        best = None
        for hold in holds:
            cost, margin = 0.0, np.inf
            if q_hook is None:  # the grasp is still to come
                ways = grasp_waypoints(T_tape, T_hook, hs, ts, hold, look)
                cost += self.clutter_cost(ways[2], T_hook)
                f, margin, _ = self.path_failures(self.q_look, [look] + ways)
                cost += f
            rt = T_rt if T_rt is not None else nominal_in_hand(ts, hold)
            f, m, _ = self.path_failures(self.q_look if q_hook is None else q_hook,
                                         [look] + self.hook_poses(T_hook, hold, rt))
            cost += f
            key = (cost, -min(margin, m))
            if best is None or key < best[0]:
                best = (key, hold)
            if cost == 0 and min(margin, m) >= MARGIN:
                break
        return best[1]


def s_hang(hs: HookSpec) -> float:
    return hs.peg_len - HANG_BACK


def s_pre(ts: TapeSpec, hs: HookSpec) -> float:
    return hs.peg_len + hs.peg_r + PRE_GAP + 0.5 * ts.height


def off_seat(ts: TapeSpec, hs: HookSpec) -> float:
    """The peg's axis above the hole's centre when the hole's top (at the ring's front face, the
    tilt lifting the peg there) is SEAT_GAP above the peg."""
    t = INSERT_TILT
    return ts.r_in - 0.5 * ts.height * np.tan(t) - hs.peg_r / np.cos(t) - SEAT_GAP


def make_expert(env, replan: bool = True) -> ScriptedExpert:
    env = env.unwrapped
    ts, hs = env.tape_spec, env.hook_spec

    def hold(ex):
        """The planned hold; re-planned while the hand approaches the tape if the tape or hook
        moved, and at the hook's approach if the hook moved since (keeping the inner finger)."""
        m = ex.memory
        T_tape, T_hook = ex.pose("tape"), ex.pose("hook")
        if "planner" not in m:
            m["planner"] = Planner(ex.env)
        name = ex.phase.name
        moved = "plan_at" not in m or np.linalg.norm(T_tape[:2, 3] - m["plan_at"][0]) > 0.02 \
            or np.linalg.norm(T_hook[:2, 3] - m["plan_at"][1]) > 0.02
        if moved and name in ("over_tape", "pregrasp", "descend"):
            m["hold"] = m["planner"].plan(T_tape, T_hook)
            m["plan_at"] = (T_tape[:2, 3].copy(), T_hook[:2, 3].copy())
        elif name in ("return_0", "carry") and np.linalg.norm(T_hook[:2, 3] - m["plan_at"][1]) > 0.02:
            s = m["hold"][0]
            q = ex.env.agent.robot.get_qpos()[0].cpu().numpy().astype(np.float64)
            m["hold"] = m["planner"].plan(None, T_hook, [h for h in HOLDS if h[0] == s], q_hook=q,
                                          T_rt=inv(ex.env.tcp_pose()) @ ex.env.object_pose("tape"))
            m["plan_at"] = (m["plan_at"][0], T_hook[:2, 3].copy())
        return m["hold"]

    def grasp_pose(ex, dz: float) -> np.ndarray:
        return grasp_tcp(ex.pose("tape"), ex.pose("hook"), hs, ts, hold(ex), dz)

    def over_tape(ex) -> np.ndarray:
        return grasp_waypoints(ex.pose("tape"), ex.pose("hook"), hs, ts, hold(ex), ex.env.look_pose())[0]

    def lifted(ex):
        T = ex.memory.get("grasp_tcp")
        if T is None:
            T = ex.env.tcp_pose()
            ex.memory["grasp_tcp"] = T
        z = T[2, 3] + LIFT
        if near_hook(T[:3, 3] + [0, 0, LIFT], ex.env.look_pose()[:3, 3], ex.pose("hook"), hs, SAFE_ABOVE):
            z = max(z, hs.post_top + SAFE_ABOVE)
        return tcp_at(np.array([T[0, 3], T[1, 3], z]), T[:3, :3])

    def ring_at(ex, s_ax: float, off: float, freeze: str | None = None) -> np.ndarray:
        if freeze is not None:
            T_rt = ex.memory.setdefault(f"in_hand_{freeze}", inv(ex.env.tcp_pose()) @ ex.env.object_pose("tape"))
        else:
            T_rt = inv(ex.env.tcp_pose()) @ ex.env.object_pose("tape")
        return ring_tcp(ex.pose("hook"), hs, ts, hold(ex), T_rt, s_ax, off)

    def via(ex):
        return hook_via(ring_at(ex, s_pre(ts, hs), OFF_IN), ex.env.look_pose(), ex.pose("hook"), hs)

    def retract(ex):
        T = ex.memory.get("release_tcp")
        if T is None:
            T = ex.env.tcp_pose()
            ex.memory["release_tcp"] = T
        return tcp_at(T[:3, 3] - RETRACT * T[:3, 2] + np.array([0, 0, 0.02]), T[:3, :3])

    def look(ex):
        return ex.env.look_pose()

    sh, sp, so = s_hang(hs), s_pre(ts, hs), off_seat(ts, hs)
    phases = [
        Phase("over_tape", 0, "approach", over_tape, GRIPPER_PRE, tol=0.015),
        Phase("pregrasp", 0, "approach", lambda ex: grasp_pose(ex, 0.10), GRIPPER_PRE, tol=0.008),
        Phase("descend", 0, "approach", lambda ex: grasp_pose(ex, 0.0), GRIPPER_PRE, speed=0.008, tol=0.004,
              fallback="pregrasp", abort_dist=0.02),
        Phase("close", 0, "interact", lambda ex: grasp_pose(ex, 0.0), GRIPPER_CLOSED, dwell=8, tol=0.02, timeout=15),
        Phase("lift", 0, "interact", lifted, GRIPPER_CLOSED, speed=0.01, tol=0.015),
        Phase("return_0", 0, "return", look, GRIPPER_CLOSED, speed=0.02, tol=0.01),
        Phase("carry", 1, "approach", via, GRIPPER_CLOSED, tol=0.015),
        Phase("align", 1, "approach", lambda ex: ring_at(ex, sp, OFF_IN), GRIPPER_CLOSED, speed=0.01, tol=0.005,
              fallback="carry", abort_dist=0.03),
        Phase("insert", 1, "interact", lambda ex: ring_at(ex, sh, OFF_IN, freeze="insert"), GRIPPER_CLOSED,
              speed=0.005, tol=0.004, fallback="carry", abort_dist=0.03),
        Phase("seat", 1, "interact", lambda ex: ring_at(ex, sh, so, freeze="insert"), GRIPPER_CLOSED,
              speed=0.003, tol=0.003, timeout=30),
        Phase("release", 1, "interact", lambda ex: ring_at(ex, sh, so, freeze="insert"), GRIPPER_RELEASE,
              dwell=8, tol=0.02, timeout=20),
        Phase("retract", 1, "interact", retract, GRIPPER_RELEASE, speed=0.008, tol=0.01, timeout=40),
        Phase("settle", 1, "return", look, GRIPPER_RELEASE, speed=0.015, tol=0.01, dwell=60, timeout=200),
    ]
    return ScriptedExpert(env, phases, replan=replan)


TASK = TaskInfo("hang_tape", "SID-HangTape-v0", HangTapeEnv, make_expert)
