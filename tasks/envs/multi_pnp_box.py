"""Multi-PnP-Box: open the box, then pick three objects and place them in the box in order."""

from __future__ import annotations

import numpy as np
import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose

from tasks.base import ROBOT_BASE, SIDTaskEnv, Stage, TaskInfo
from tasks.box import BOX_REACH_LIMIT, BoxSpec, box_placement_rule, build_box, flap_angle, inside_box
from tasks.disturbances import DisturbanceCase, Trigger
from tasks.envs.pnp_box import build_object, flap_phases, pick_phases, place_phases, return_phase
from tasks.expert import GRIPPER_CLOSED, GRIPPER_OPEN, ScriptedExpert
from tasks.regions import PlacementSpec, Region

OBJECTS = {
    # ≈ 5 cm objects: smaller ones fall under 300 wrist-camera points at the workspace's far corners
    "object_0": {"kind": "box", "size": [0.024, 0.024, 0.024], "color": [0.2, 0.45, 0.85, 1.0]},
    "object_1": {"kind": "cylinder", "size": [0.025, 0.025], "color": [0.85, 0.3, 0.25, 1.0]},
    "object_2": {"kind": "box", "size": [0.028, 0.02, 0.024], "color": [0.3, 0.7, 0.35, 1.0]},
}
# where each object goes, in the box frame (a triangle of slots in the 15 × 13 cm opening)
SLOTS = {"object_0": (-0.035, -0.03), "object_1": (-0.035, 0.03), "object_2": (0.035, 0.0)}
_OBJECT_WS = (-0.30, 0.10, -0.25, 0.25)


@register_env("SID-MultiPnPBox-v0", max_episode_steps=1350)
class MultiPnPBoxEnv(SIDTaskEnv):
    """
    **Task Description:**
    Open a canvas box by pushing its lid flap aside (non-prehensile), then pick three objects from
    the table one after the other, in a fixed order, and place each inside the box. Seven stages;
    report Average Length (consecutive stages completed).

    **Randomizations:**
    - box and the three objects' xy and yaw from the placement protocol (``placement`` = id | ood |
      workspace): ID regions 10 × 10 cm, ±10°; workspace 40 × 50 cm (box: reach-limited, see
      pnp_box), ±60° (box ±45°); OOD also perturbs the start look pose
    - with ``clutter=True``, 3-6 primitive distractors (one of an object's size) near the targets

    **Success Conditions:**
    - open_box: the flap is swung open ≥ 75° about its pin
    - pick (object_i): grasped and ≥ 4 cm above the table
    - place (object_i): inside the box and released; the whole task: all three inside, the flap open,
      each placed in order (stages are only counted in sequence)
    """

    task_id = "multi_pnp_box"
    stages = (Stage("box", "open_box"),
              Stage("object_0", "pick"), Stage("box", "place"),
              Stage("object_1", "pick"), Stage("box", "place"),
              Stage("object_2", "pick"), Stage("box", "place"))
    symmetries = {"box": "none", "object_0": "none", "object_1": "z", "object_2": "none"}
    box_spec = BoxSpec()
    placement_spec = PlacementSpec(
        regions={
            "box": Region(nominal=(-0.08, 0.13), workspace=(-0.25, 0.06, -0.28, 0.28), ws_yaw_half=np.deg2rad(45.0),
                          reach_limit=BOX_REACH_LIMIT),
            "object_0": Region(nominal=(-0.17, -0.07), workspace=_OBJECT_WS),
            "object_1": Region(nominal=(-0.06, -0.15), workspace=_OBJECT_WS),
            "object_2": Region(nominal=(-0.20, -0.20), workspace=_OBJECT_WS),
        },
        min_separation={("object_0", "object_1"): 0.09, ("object_0", "object_2"): 0.09, ("object_1", "object_2"): 0.09},
        default_separation=0.20,
        validator=box_placement_rule(BoxSpec(), ROBOT_BASE[:2]),
    )
    disturbance_cases = (
        DisturbanceCase("displace_object_1", Trigger("approach", "object_1", 0.12, after_stage=2), "object_1",
                        distance=(0.05, 0.15)),
        DisturbanceCase("displace_rotate_object_0", Trigger("approach", "object_0", 0.12, after_stage=0), "object_0",
                        distance=(0.05, 0.15), angle=(np.deg2rad(15), np.deg2rad(45))),
        DisturbanceCase("move_box", Trigger("lifted", "object_0", 0.03), "box", distance=(0.05, 0.15)),
    )
    success_in_order = True  # the objects go into the box in a predefined order (the paper's task)
    max_steps = 1350  # ≈ 2.5 × the expert's median episode (≈ 535 steps in id)

    object_specs = OBJECTS

    def _build_objects(self) -> None:
        art, body, flap, body_shapes, _ = build_box(self.scene, self.box_spec)
        self.box, self.box_flap = art, flap
        self.objects["box"] = body
        self.object_parts["box"] = [body, flap]
        self.object_articulation["box"] = art
        self.object_shapes["box"] = body_shapes
        for key, spec in OBJECTS.items():
            self._new_object(key, lambda b, s, spec=spec: build_object(b, s, spec))

    def _place_objects(self, placement, rng) -> None:
        bx, by, byaw = placement.objects["box"]
        q = [np.cos(byaw / 2), 0, 0, np.sin(byaw / 2)]
        self.box.set_root_pose(Pose.create_from_pq(torch.tensor([[bx, by, 1e-3]]), torch.tensor([q])))
        self.box.set_qpos(torch.zeros(1, 1))
        self.box.set_qvel(torch.zeros(1, 1))
        for key in OBJECTS:
            x, y, yaw = placement.objects[key]
            self._set_actor_pose(self.objects[key], (x, y, 1e-3), yaw)

    def clutter_lookalikes(self):
        return [(OBJECTS["object_0"]["kind"], tuple(OBJECTS["object_0"]["size"]))]

    def box_open(self) -> torch.Tensor:
        return flap_angle(self.box) >= self.box_spec.open_angle

    def in_box(self, key: str) -> bool:
        p = self.object_pose(key)[:3, 3] + np.array([0, 0, 1e-3])
        return inside_box(self.object_pose("box"), p, self.box_spec) and not self.is_grasped(key)

    def picked(self, key: str) -> torch.Tensor:
        return self.lifted_and_grasped(key)

    def stage_checks(self) -> list[torch.Tensor]:
        opened = self.box_open()
        inside = {k: torch.tensor([self.in_box(k)], device=self.device) for k in OBJECTS}
        checks = [opened]
        placed_so_far = torch.ones_like(opened)
        for key in OBJECTS:
            checks.append(self.picked(key))
            placed_so_far = placed_so_far & inside[key]
            checks.append(placed_so_far & opened)
        return checks


def make_expert(env, replan: bool = True) -> ScriptedExpert:
    env = env.unwrapped
    phases = flap_phases(env, 0) + [return_phase(0, "return_0", GRIPPER_OPEN)]
    stage = 1
    for i, key in enumerate(OBJECTS):
        phases += pick_phases(env, stage, key) + [return_phase(stage, f"return_{stage}", GRIPPER_CLOSED, holding=key)]
        phases += place_phases(env, stage + 1, key, target_local=SLOTS[key])
        if i < len(OBJECTS) - 1:
            phases.append(return_phase(stage + 1, f"return_{stage + 1}", GRIPPER_OPEN))
        stage += 2
    return ScriptedExpert(env, phases, replan=replan)


TASK = TaskInfo("multi_pnp_box", "SID-MultiPnPBox-v0", MultiPnPBoxEnv, make_expert)
