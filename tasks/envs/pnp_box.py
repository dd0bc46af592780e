"""PnP-Box: push a canvas box's lid flap open, pick an object from the table, place it in the box."""

from __future__ import annotations

import numpy as np
import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose

from tasks.base import ROBOT_BASE, SIDTaskEnv, Stage, TaskInfo
from tasks.box import (
    BOX_REACH_LIMIT,
    FLAP_PUSH_DEGREES,
    BoxSpec,
    box_placement_rule,
    build_box,
    flap_angle,
    flap_push_point,
    flap_push_start,
    inside_box,
)
from tasks.disturbances import DisturbanceCase, Trigger
from tasks.expert import GRIPPER_CLOSED, GRIPPER_OPEN, Phase, ScriptedExpert, tcp_at
from tasks.geometry import look_down, nearest_heading, yaw_of
from tasks.primitives import add_box, add_cylinder_z, add_sphere
from tasks.regions import PlacementSpec, Region

DEFAULT_OBJECT = {"kind": "box", "size": [0.025, 0.025, 0.025], "color": [0.2, 0.45, 0.85, 1.0]}
OBJECT_KINDS = ("box", "cylinder", "sphere")


def object_height(spec: dict) -> float:
    s = spec["size"]
    return 2 * float({"box": s[-1], "cylinder": s[1], "sphere": s[0]}[spec["kind"]])


def build_object(builder, shapes, spec: dict) -> None:
    """A pickable primitive from its shape spec: box (half sizes) | cylinder (r, half h) | sphere (r)."""
    kind, s, colour = spec["kind"], spec["size"], spec.get("color", DEFAULT_OBJECT["color"])
    if kind == "box":
        add_box(builder, shapes, (0, 0, s[2]), s, colour, density=400)
    elif kind == "cylinder":
        add_cylinder_z(builder, shapes, (0, 0, s[1]), s[0], s[1], colour, density=400)
    elif kind == "sphere":
        add_sphere(builder, shapes, (0, 0, s[0]), s[0], colour, density=400)
    else:
        raise ValueError(f"unknown object kind {kind!r}; choose from {OBJECT_KINDS}")


def grasp_yaw(kind: str, size, obj_yaw: float, ref_yaw: float) -> float:
    """Heading of the TCP x axis for a top-down grasp: fingers (TCP y) close across the object's
    narrow side; among the object's symmetric headings, the one nearest ``ref_yaw``."""
    if kind != "box":
        return ref_yaw
    base = obj_yaw if size[0] >= size[1] else obj_yaw + np.pi / 2
    period = np.pi if abs(size[0] - size[1]) > 1e-6 else np.pi / 2
    return nearest_heading(base, period, ref_yaw)


@register_env("SID-PnPBox-v0", max_episode_steps=600)
class PnPBoxEnv(SIDTaskEnv):
    """
    **Task Description:**
    Open a canvas box by pushing its lid flap aside (non-prehensile; the flap swivels about a pin at
    the box's back-left corner), then pick the object from the table and place it inside the box.

    **Randomizations:**
    - box and object xy and yaw from the placement protocol (``placement`` = id | ood | workspace):
      ID regions 10 × 10 cm, ±10°; workspace 40 × 50 cm, ±60° (the box: 31 × 56 cm, ±45°, and no
      placement whose flap push leaves the arm's reach, ``tasks.box.FlapReach``); OOD also perturbs the
      start look pose
    - with ``clutter=True``, 3-6 primitive distractors (one of the object's size) near the targets

    **Success Conditions:**
    - open_box: the flap is swung open ≥ 75° about its pin
    - pick: the object is grasped and ≥ 4 cm above its resting height
    - place: the object is inside the box, released, and the flap is open
    """

    task_id = "pnp_box"
    stages = (Stage("box", "open_box"), Stage("object", "pick"), Stage("box", "place"))
    symmetries = {"box": "none", "object": "none"}
    box_spec = BoxSpec()
    placement_spec = PlacementSpec(
        regions={
            # Reach-limited (measured with the expert): the flap's push starts 11 cm in front of the
            # box and ends 17 cm behind it, so the box's centre must stay within x ∈ [−0.25, 0.06]
            # (0.37-0.68 m from the base); the y range is widened to 56 cm instead. Yaw ±45°.
            "box": Region(nominal=(-0.08, 0.13), nominal_yaw=0.0, workspace=(-0.25, 0.06, -0.28, 0.28),
                          ws_yaw_half=np.deg2rad(45.0), reach_limit=BOX_REACH_LIMIT),
            "object": Region(nominal=(-0.12, -0.12), workspace=(-0.30, 0.10, -0.25, 0.25)),
        },
        default_separation=0.20,
        validator=box_placement_rule(BoxSpec(), ROBOT_BASE[:2]),
    )
    disturbance_cases = (
        DisturbanceCase("displace_object", Trigger("approach", "object", 0.12, after_stage=0), "object",
                        distance=(0.05, 0.15)),
        DisturbanceCase("displace_rotate_object", Trigger("approach", "object", 0.12, after_stage=0), "object",
                        distance=(0.05, 0.15), angle=(np.deg2rad(15), np.deg2rad(45))),
        DisturbanceCase("move_box", Trigger("lifted", "object", 0.03), "box", distance=(0.05, 0.15)),
    )
    max_steps = 600  # ≈ 2.5 × the expert's median episode (240 steps, id + ood)

    def __init__(self, *args, object_spec: dict | None = None, **kwargs):
        self.object_spec = dict(object_spec or DEFAULT_OBJECT)
        if self.object_spec["kind"] == "box":
            self.symmetries = {"box": "none", "object": "none"}
        else:
            self.symmetries = {"box": "none", "object": "z"}
        super().__init__(*args, **kwargs)

    def _build_objects(self) -> None:
        art, body, flap, body_shapes, flap_shapes = build_box(self.scene, self.box_spec)
        self.box, self.box_flap = art, flap
        self.objects["box"] = body
        self.object_parts["box"] = [body, flap]
        self.object_articulation["box"] = art
        self.object_shapes["box"] = body_shapes
        self._new_object("object", lambda b, s: build_object(b, s, self.object_spec))

    def _place_objects(self, placement, rng) -> None:
        bx, by, byaw = placement.objects["box"]
        q = [np.cos(byaw / 2), 0, 0, np.sin(byaw / 2)]
        self.box.set_root_pose(Pose.create_from_pq(torch.tensor([[bx, by, 1e-3]]), torch.tensor([q])))
        self.box.set_qpos(torch.zeros(1, 1))
        self.box.set_qvel(torch.zeros(1, 1))
        ox, oy, oyaw = placement.objects["object"]
        self._set_actor_pose(self.objects["object"], (ox, oy, 1e-3), oyaw)

    @property
    def object_specs(self) -> dict[str, dict]:
        return {"object": self.object_spec}

    def clutter_lookalikes(self):
        return [(self.object_spec["kind"], tuple(self.object_spec["size"]))]

    # -- success
    def box_open(self) -> torch.Tensor:
        return flap_angle(self.box) >= self.box_spec.open_angle

    def object_in_box(self, key: str = "object") -> torch.Tensor:
        T_box = self.object_pose("box")
        p = self.object_pose(key)[:3, 3] + np.array([0, 0, 1e-3])
        ok = inside_box(T_box, p, self.box_spec) and not self.is_grasped(key)
        return torch.tensor([ok], device=self.device)

    def object_picked(self, key: str = "object") -> torch.Tensor:
        return self.lifted_and_grasped(key)

    def stage_checks(self) -> list[torch.Tensor]:
        return [self.box_open(), self.object_picked(), self.object_in_box() & self.box_open()]


# ---------------------------------------------------------------------------- expert
def box_point(ex: ScriptedExpert, local) -> np.ndarray:
    return (ex.pose("box") @ np.append(local, 1.0))[:3]


def flap_phases(env, stage: int) -> list[Phase]:
    """Swing the flap open: closed fingers, top-down, against the flap's front edge near its right
    corner, pushing it along an arc about the pin until it is past the open angle."""
    spec = env.box_spec
    start = flap_push_start(spec)

    def R(ex):  # top-down, TCP x along the push (the box's x), heading nearest the look pose's
        ref = yaw_of(ex.env.look_pose()[:3, :3])
        return look_down(nearest_heading(yaw_of(ex.pose("box")[:3, :3]), np.pi, ref))

    phases = [
        Phase("flap_above", stage, "approach", lambda ex: tcp_at(box_point(ex, start + [0, 0, 0.08]), R(ex)),
              GRIPPER_CLOSED, tol=0.008),
        Phase("flap_front", stage, "approach", lambda ex: tcp_at(box_point(ex, start), R(ex)),
              GRIPPER_CLOSED, speed=0.008, tol=0.005, fallback="flap_above"),
    ]
    for deg in FLAP_PUSH_DEGREES:
        phases.append(Phase(f"flap_push_{deg}", stage, "interact",
                            lambda ex, t=np.deg2rad(deg): tcp_at(box_point(ex, flap_push_point(spec, t)), R(ex)),
                            GRIPPER_CLOSED, speed=0.008, tol=0.012, timeout=30))
    end = flap_push_point(spec, np.deg2rad(FLAP_PUSH_DEGREES[-1]))
    phases.append(Phase("flap_clear", stage, "interact",
                        lambda ex: tcp_at(box_point(ex, end + np.array([0, 0, 0.10])), R(ex)),
                        GRIPPER_CLOSED, speed=0.012, tol=0.015, timeout=30))
    return phases


def return_phase(stage: int, name: str = "return", gripper: float = GRIPPER_OPEN, holding: str | None = None) -> Phase:
    """Back to the episode's look pose (between stages); ``holding`` = the key that must stay grasped."""
    return Phase(name, stage, "return", lambda ex: ex.env.look_pose(), gripper, speed=0.02, tol=0.01,
                 guard=_holding(holding) if holding else None, on_guard_fail=f"pregrasp_{holding}" if holding else None)


def _holding(key: str):
    return lambda ex: ex.env.is_grasped(key)


def pick_phases(env, stage: int, key: str, lift: float = 0.15) -> list[Phase]:
    """Top-down grasp of a primitive object, then lift."""
    spec = env.object_specs[key]
    h = object_height(spec)
    grip_z = max(h / 2, h - 0.02)  # pads on the upper part of tall objects, the middle of short ones

    def R(ex):
        T = ex.pose(key)
        ref = yaw_of(ex.env.look_pose()[:3, :3])
        return look_down(grasp_yaw(spec["kind"], spec["size"], yaw_of(T[:3, :3]), ref))

    def above(ex, dz):
        T = ex.pose(key)
        return tcp_at(T[:3, 3] + np.array([0, 0, grip_z + dz]), R(ex))

    def lifted(ex):
        T = ex.memory.get(f"grasp_{key}")
        if T is None:
            T = ex.env.tcp_pose()
            ex.memory[f"grasp_{key}"] = T
        return tcp_at(T[:3, 3] + np.array([0, 0, lift]), T[:3, :3])

    return [
        Phase(f"pregrasp_{key}", stage, "approach", lambda ex: above(ex, 0.10), GRIPPER_OPEN, tol=0.008),
        Phase(f"descend_{key}", stage, "approach", lambda ex: above(ex, 0.0), GRIPPER_OPEN, speed=0.008, tol=0.005,
              fallback=f"pregrasp_{key}", abort_dist=0.02, timeout=40),
        Phase(f"close_{key}", stage, "interact", lambda ex: above(ex, 0.0), GRIPPER_CLOSED, dwell=8, tol=0.02,
              timeout=15),
        Phase(f"lift_{key}", stage, "interact", lifted, GRIPPER_CLOSED, speed=0.01, tol=0.015,
              guard=_holding(key), on_guard_fail=f"pregrasp_{key}"),
    ]


def place_phases(env, stage: int, key: str, target_local=(0.0, 0.0)) -> list[Phase]:
    """Carry the grasped object over the box and release it just above the rim."""
    spec = env.box_spec

    def over(ex, dz):
        if f"inhand_{key}" not in ex.memory:  # the object's offset from the TCP, measured once
            ex.memory[f"inhand_{key}"] = ex.env.tcp_pose()[:3, 3] - ex.env.object_pose(key)[:3, 3]
        offset = ex.memory[f"inhand_{key}"]
        T_box = ex.pose("box")
        p = (T_box @ np.array([target_local[0], target_local[1], spec.height + dz, 1.0]))[:3]
        return tcp_at(p + offset, look_down(yaw_of(ex.env.tcp_pose()[:3, :3])))

    held = dict(guard=_holding(key), on_guard_fail=f"pregrasp_{key}")
    return [
        Phase(f"carry_{key}", stage, "approach", lambda ex: over(ex, 0.10), GRIPPER_CLOSED, tol=0.012, **held),
        Phase(f"lower_{key}", stage, "interact", lambda ex: over(ex, 0.01), GRIPPER_CLOSED, speed=0.008, tol=0.01,
              fallback=f"carry_{key}", abort_dist=0.03, **held),
        Phase(f"release_{key}", stage, "interact", lambda ex: over(ex, 0.01), GRIPPER_OPEN, dwell=6, tol=0.03,
              timeout=12),
        Phase(f"clear_{key}", stage, "interact",
              lambda ex: tcp_at((ex.pose("box") @ np.array([0, 0, spec.height + 0.15, 1.0]))[:3], ex.env.tcp_pose()[:3, :3]),
              GRIPPER_OPEN, tol=0.02, timeout=40),
    ]


def make_expert(env, replan: bool = True) -> ScriptedExpert:
    env = env.unwrapped
    phases = (flap_phases(env, 0) + [return_phase(0, "return_0", GRIPPER_OPEN)]
              + pick_phases(env, 1, "object") + [return_phase(1, "return_1", GRIPPER_CLOSED, holding="object")]
              + place_phases(env, 2, "object"))
    return ScriptedExpert(env, phases, replan=replan)



TASK = TaskInfo("pnp_box", "SID-PnPBox-v0", PnPBoxEnv, make_expert)
