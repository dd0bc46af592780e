"""The common scene of every benchmark task: table, Panda with wrist camera, a fixed global camera,
the placement protocol, the stage contract and optional clutter.

A task subclass declares (class attributes) its ``stages`` [(object key, task key), ...], each
object key's symmetry, its :class:`~tasks.regions.PlacementSpec` and the nominal look pose, and
implements ``_build_objects``, ``_place_objects`` and ``stage_checks``. Everything a method or the
evaluator needs from a task goes through the small public API at the bottom of this class
(``object_pose``, ``segmentation_ids``, ``stage_success``...), never through the task's internals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.structs.pose import Pose
from mani_skill.utils.structs.types import SimConfig

from tasks.geometry import ee_pose_action, look_down, matrix_to_quat_wxyz, pose_to_matrix, so3_exp
from tasks.primitives import ShapeSet, add_box, add_cylinder_z, add_sphere
from tasks.regions import Placement, PlacementSpec, sample_placement
from tasks.robot import WRIST_CAMERA_UID, PandaSID, solve_ik  # noqa: F401  (registers panda_sid)

GLOBAL_CAMERA_UID = "global_camera"
ROBOT_BASE = (-0.615, 0.0, 0.0)
TABLE_HALF = (0.7, 0.6, 0.025)  # table top at z = 0
PARK = (3.0, 3.0)  # where unused distractors wait, far off the table


@dataclass(frozen=True)
class Stage:
    object_key: str
    task_key: str


@dataclass(frozen=True)
class TaskInfo:
    """A task's entry in the registry: every task module defines ``TASK = TaskInfo(...)``."""

    task_id: str
    env_id: str
    env_cls: type
    make_expert: object  # (env, replan: bool) -> tasks.expert.ScriptedExpert


# Symmetries of object keys (docs/design.md §4): "none" or "z" (continuous about the object's z axis)
SYMMETRIES = ("none", "z")

DISTRACTOR_COLOURS = [
    (0.85, 0.2, 0.2, 1), (0.2, 0.6, 0.9, 1), (0.95, 0.8, 0.1, 1),
    (0.5, 0.3, 0.75, 1), (0.25, 0.75, 0.35, 1), (0.95, 0.5, 0.15, 1),
]


class SIDTaskEnv(BaseEnv):
    SUPPORTED_ROBOTS = ["panda_sid"]
    SUPPORTED_REWARD_MODES = ["none", "sparse"]

    task_id: str = ""
    stages: tuple[Stage, ...] = ()
    symmetries: dict[str, str] = {}
    placement_spec: PlacementSpec
    look_tcp: tuple[float, float, float, float] = (-0.12, 0.0, 0.42, 0.0)  # x, y, z, yaw of the TCP
    max_steps: int = 300
    disturbance_cases: tuple = ()  # tasks.disturbances.DisturbanceCase, ≥ 2 per task
    # True when the task's definition includes the order of its stages (multi_pnp_box: "in a predefined
    # order"): its success is then the stages completed in order; otherwise the task's final check
    # holding, in whatever order it was reached (bench/scoring.py)
    success_in_order: bool = False

    def __init__(self, *args, robot_uids="panda_sid", placement: str = "id", clutter: bool = False, **kwargs):
        self.placement_mode = placement
        self.clutter = bool(clutter)
        self.placement: Placement | None = None
        self.objects: dict = {}  # object key → Actor or Link whose pose is the key's pose
        self.object_parts: dict[str, list] = {}  # object key → bodies whose segments belong to it
        self.object_articulation: dict = {}  # object key → its articulation, if it is one's root
        self.object_shapes: dict[str, ShapeSet] = {}
        self.distractors: list = []
        self.distractor_shapes: list[ShapeSet] = []
        self.active_distractors: list[int] = []
        self._look_qpos_cache: dict = {}
        # Rebuild the physics scene at every reset: PhysX carries state across resets (contact
        # caches, sleeping bodies), and with it episode i would depend on the episodes run before
        # it — measured on pour_water. Costs ≈ 1 s a reset; pairing across methods needs it.
        kwargs.setdefault("reconfiguration_freq", 1)
        kwargs.setdefault("control_mode", "pd_ee_pose")
        kwargs.setdefault("obs_mode", "state_dict")
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    # ---------------------------------------------------------------- ManiSkill hooks
    @property
    def _default_sim_config(self):
        return SimConfig(sim_freq=100, control_freq=20)

    @property
    def _default_sensor_configs(self):
        pose = sapien_utils.look_at(eye=[-0.50, 0.50, 0.55], target=[-0.05, 0.0, 0.05])
        return [CameraConfig(GLOBAL_CAMERA_UID, pose, 128, 128, np.deg2rad(70), 0.01, 4.0)]

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at(eye=[-0.50, 0.50, 0.55], target=[-0.05, 0.0, 0.05])
        return CameraConfig("render_camera", pose, 384, 384, np.deg2rad(70), 0.01, 4.0)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=list(ROBOT_BASE)))

    def _load_lighting(self, options: dict):
        self.scene.set_ambient_light([0.45, 0.45, 0.45])
        self.scene.add_directional_light([0.3, 0.4, -1.0], [0.8, 0.8, 0.8], shadow=False)
        self.scene.add_directional_light([-0.5, -0.2, -1.0], [0.3, 0.3, 0.3], shadow=False)

    def _load_scene(self, options: dict):
        self.objects, self.object_shapes, self.object_parts, self.object_articulation = {}, {}, {}, {}
        self.distractors, self.distractor_shapes, self.active_distractors = [], [], []
        b = self.scene.create_actor_builder()
        add_box(b, None, (0, 0, -TABLE_HALF[2]), TABLE_HALF, (0.62, 0.52, 0.42, 1))
        b.initial_pose = sapien.Pose()
        self.table = b.build_kinematic(name="table")
        g = self.scene.create_actor_builder()
        g.add_plane_collision(sapien.Pose(p=[0, 0, -0.75], q=[0.7071068, 0, -0.7071068, 0]))
        g.add_box_visual(sapien.Pose(p=[0, 0, -0.76]), [4, 4, 0.01], sapien.render.RenderMaterial(base_color=[0.3, 0.3, 0.32, 1]))
        g.initial_pose = sapien.Pose()
        self.ground = g.build_static(name="ground")
        self._build_objects()
        missing = {s.object_key for s in self.stages} - set(self.objects)
        if missing:
            raise RuntimeError(f"{self.task_id}: stage object keys without an object: {missing}")
        if self.clutter:
            self._build_distractors()

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            rng = self._batched_episode_rng[int(env_idx[0])]
            self.placement = sample_placement(self.placement_spec, self.placement_mode, rng, self.symmetries)
            self._place_objects(self.placement, rng)
            if self.clutter:
                self._place_distractors(rng)
            q = self._look_qpos(self.placement.look_offset)
            self.agent.reset(q)
            arm = self.agent.controller.controllers.get("arm")
            if hasattr(arm, "q_rest"):  # null-space posture of the IK: this episode's look configuration
                arm.q_rest = q.cpu().numpy().astype(np.float64)

    def evaluate(self) -> dict:
        checks = self.stage_checks()
        stage_success = torch.stack(checks, dim=-1)
        return {"stage_success": stage_success, "success": self.task_success(checks)}

    def task_success(self, checks: list[torch.Tensor]) -> torch.Tensor:
        """Whole-task success at this step; by default the last stage's check."""
        return checks[-1]

    def _get_obs_extra(self, info: dict):
        return dict(tcp_pose=self.agent.tcp.pose.raw_pose)

    def compute_dense_reward(self, obs, action, info):  # not a learning benchmark for RL
        return torch.zeros(self.num_envs, device=self.device)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)

    # ---------------------------------------------------------------- subclass hooks
    def _build_objects(self) -> None:
        raise NotImplementedError

    def _place_objects(self, placement: Placement, rng: np.random.RandomState) -> None:
        raise NotImplementedError

    def stage_checks(self) -> list[torch.Tensor]:
        """One boolean tensor (num_envs,) per stage: is that stage's goal state reached now."""
        raise NotImplementedError

    def clutter_lookalikes(self) -> list[tuple[str, tuple]]:
        """Distractor shapes of the targets' size: [(kind, size)], kind in box|cylinder|sphere."""
        return []

    # ---------------------------------------------------------------- public task API
    @property
    def object_keys(self) -> list[str]:
        return list(self.objects)

    def object_pose(self, key: str) -> np.ndarray:
        """World pose (4×4) of an object key (first env)."""
        return pose_to_matrix(self.objects[key].pose)

    def segmentation_ids(self, key: str) -> list[int]:
        """Per-scene segmentation ids of an object key (all its bodies)."""
        out = []
        for body in self.object_parts.get(key, [self.objects[key]]):
            ids = body.per_scene_id
            out += [int(i) for i in np.atleast_1d(ids.cpu().numpy() if torch.is_tensor(ids) else ids)]
        return out

    def gripper_segmentation_ids(self) -> list[int]:
        return [int(self.agent.robot.links_map[n].per_scene_id[0]) for n in
                ("panda_hand", "panda_leftfinger", "panda_rightfinger")]

    def model_points(self, key: str, n: int = 1024) -> np.ndarray:
        """Surface points of an object key in its own frame (the pose-estimation model)."""
        return self.object_shapes[key].surface_points(n)

    def tcp_pose(self) -> np.ndarray:
        return pose_to_matrix(self.agent.tcp.pose)

    def base_pose(self) -> np.ndarray:
        return pose_to_matrix(self.agent.robot.pose)

    def look_pose(self) -> np.ndarray:
        """This episode's start look pose of the TCP (world, 4×4)."""
        return self._look_matrix(self.placement.look_offset)

    def look_action(self, gripper: float = 1.0) -> np.ndarray:
        """The ``pd_ee_pose`` action that holds the episode's look pose."""
        return ee_pose_action(np.linalg.inv(self.base_pose()) @ self.look_pose(), gripper)

    def is_grasped(self, key: str) -> bool:
        return bool(self.grasping(key).any())

    def grasping(self, key: str) -> torch.Tensor:
        """ManiSkill's ``is_grasping`` of the key's body (per env), skipped when a finger does not touch it."""
        if not self._fingers_both_touch(key):
            return torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        return self.agent.is_grasping(self.objects[key])

    def _fingers_both_touch(self, key: str) -> bool:
        """Whether both fingers are in contact with the key's body. ManiSkill's ``is_grasping`` needs
        ≥ 0.5 N from each finger, so without both contacts it is false: one scan of the contact list
        answers that exactly (CPU sim) without its force and angle tensors (≈ 1.2 ms a call, a fifth of
        a multi_pnp_box demo frame's Python time). Always true on the GPU sim (no shortcut there)."""
        if self.scene.gpu_sim_enabled:
            return True
        body = self.objects[key]._bodies[0].entity
        fingers = [self.agent.finger1_link._bodies[0].entity, self.agent.finger2_link._bodies[0].entity]
        touched = [False, False]
        for contact in self.scene.px.get_contacts():
            a, b = contact.bodies[0].entity, contact.bodies[1].entity
            other = b if a == body else a if b == body else None
            if other is None:
                continue
            for i, finger in enumerate(fingers):
                touched[i] = touched[i] or other == finger
            if all(touched):
                return True
        return False

    def set_object_pose(self, key: str, T_world: np.ndarray) -> None:
        """Kinematic teleport of an object (disturbances); zeroes its velocity."""
        pose = Pose.create_from_pq(torch.tensor(T_world[:3, 3], dtype=torch.float32)[None],
                                   torch.tensor(matrix_to_quat_wxyz(T_world[:3, :3]), dtype=torch.float32)[None])
        if key in self.object_articulation:
            art = self.object_articulation[key]
            art.set_root_pose(pose)
            art.set_root_linear_velocity(torch.zeros(1, 3))
            art.set_root_angular_velocity(torch.zeros(1, 3))
            return
        obj = self.objects[key]
        obj.set_pose(pose)
        self._stop(obj)

    def lifted_and_grasped(self, key: str, height: float = 0.04) -> torch.Tensor:
        """The grasp stages' check: the key's origin is above ``height`` and the gripper holds it."""
        return (self.objects[key].pose.p[:, 2] > height) & self.grasping(key)

    # ---------------------------------------------------------------- helpers for subclasses
    def _new_object(self, key: str, build, kinematic: bool = False, color=None):
        """Build an actor from ``build(builder, shapes)`` and register it under ``key``."""
        shapes = ShapeSet()
        b = self.scene.create_actor_builder()
        build(b, shapes)
        b.initial_pose = sapien.Pose(p=[0, 0, 0.5])
        actor = b.build_kinematic(name=key) if kinematic else b.build(name=key)
        self.objects[key] = actor
        self.object_shapes[key] = shapes
        return actor

    def _set_actor_pose(self, actor, xyz, yaw: float = 0.0) -> None:
        q = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        actor.set_pose(Pose.create_from_pq(torch.tensor([xyz], dtype=torch.float32), torch.tensor([q], dtype=torch.float32)))

    @staticmethod
    def _stop(actor) -> None:
        actor.set_linear_velocity(torch.zeros(1, 3))
        actor.set_angular_velocity(torch.zeros(1, 3))

    def _place_at_rest(self, actor, xyz, yaw: float = 0.0) -> None:
        """Pose an actor (z-yaw) and zero its velocity: how objects are placed at reset."""
        self._set_actor_pose(actor, xyz, yaw)
        self._stop(actor)

    def _look_matrix(self, look_offset) -> np.ndarray:
        x, y, z, yaw = self.look_tcp
        T = np.eye(4)
        T[:3, :3] = look_down(yaw)
        T[:3, 3] = (x, y, z)
        shift, rotvec = look_offset
        T[:3, :3] = so3_exp(np.asarray(rotvec)) @ T[:3, :3]
        T[:3, 3] += np.asarray(shift)
        return T

    def _look_qpos(self, look_offset) -> torch.Tensor:
        key = (tuple(look_offset[0]), tuple(look_offset[1]))
        if key in self._look_qpos_cache:
            return self._look_qpos_cache[key].clone()
        T_base = np.linalg.inv(self.base_pose()) @ self._look_matrix(look_offset)
        kin = self.agent.controller.controllers["arm"].kinematics
        rest = np.asarray(self.agent.keyframes["rest"].qpos, dtype=np.float64)
        limits = self.agent.robot.get_qlimits()[0].cpu().numpy()
        q_arm, ok = solve_ik(kin.pmodel, kin.end_link_idx, T_base, rest, limits[:, 0], limits[:, 1], rest, iters=300)
        if not ok:
            raise RuntimeError(f"{self.task_id}: the look pose {T_base[:3, 3]} is not reachable")
        q = torch.tensor(np.concatenate([q_arm, [0.04, 0.04]]), dtype=torch.float32)[None]  # gripper open
        self._look_qpos_cache[key] = q[0]
        return q[0].clone()

    # ---------------------------------------------------------------- clutter (docs/design.md §6)
    def _build_distractors(self) -> None:
        kinds: list[tuple[str, tuple]] = list(self.clutter_lookalikes())
        kinds += [("box", (0.025, 0.025, 0.025)), ("cylinder", (0.022, 0.035)), ("sphere", (0.024,)),
                  ("box", (0.04, 0.018, 0.02)), ("cylinder", (0.03, 0.02)), ("box", (0.015, 0.035, 0.03))]
        kinds = kinds[:7]
        for i, (kind, size) in enumerate(kinds):
            colour = DISTRACTOR_COLOURS[i % len(DISTRACTOR_COLOURS)]
            shapes = ShapeSet()
            b = self.scene.create_actor_builder()
            if kind == "box":
                add_box(b, shapes, (0, 0, size[2]), size, colour, density=300)
            elif kind == "cylinder":
                add_cylinder_z(b, shapes, (0, 0, size[1]), size[0], size[1], colour, density=300)
            else:
                add_sphere(b, shapes, (0, 0, size[0]), size[0], colour, density=300)
            b.initial_pose = sapien.Pose(p=[PARK[0] + i, PARK[1], 0.0])
            self.distractors.append(b.build(name=f"distractor_{i}"))
            self.distractor_shapes.append(shapes)

    def _occupied(self) -> list[tuple[float, float, float]]:
        """(x, y, footprint radius) of every task object, for non-overlapping distractors."""
        out = []
        for key, shapes in self.object_shapes.items():
            T = self.object_pose(key)
            out.append((float(T[0, 3]), float(T[1, 3]), shapes.footprint_radius()))
        return out

    def _place_distractors(self, rng: np.random.RandomState) -> None:
        """3-6 distractors, non-overlapping (1 cm gaps), the first ones each within 10 cm (surface
        to surface) of a stage's target, the others anywhere in the workspace; a target-sized one
        always among them."""
        n = int(rng.randint(3, 7))
        order = list(rng.permutation(len(self.distractors)))
        lookalikes = len(self.clutter_lookalikes())
        if lookalikes:
            first = [i for i in order if i < lookalikes][0]
            order.remove(first)
            order.insert(0, first)
        occupied = self._occupied()
        targets = []
        for s in self.stages:
            if s.object_key not in [t[0] for t in targets]:
                T = self.object_pose(s.object_key)
                targets.append((s.object_key, T[:2, 3], self.object_shapes[s.object_key].footprint_radius()))
        xmin, xmax, ymin, ymax = next(iter(self.placement_spec.regions.values())).workspace
        self.active_distractors = []
        for idx in order:
            if len(self.active_distractors) == n:
                break
            r = self.distractor_shapes[idx].footprint_radius()
            j = len(self.active_distractors)
            for _ in range(500):
                if j < len(targets):
                    _, c, rt = targets[j]
                    ang, gap = rng.uniform(0, 2 * np.pi), rng.uniform(0.01, 0.10)
                    x, y = c[0] + (rt + r + gap) * np.cos(ang), c[1] + (rt + r + gap) * np.sin(ang)
                else:
                    x, y = rng.uniform(xmin - 0.05, xmax + 0.05), rng.uniform(ymin - 0.05, ymax + 0.05)
                if abs(y) < TABLE_HALF[1] - 0.05 and x > ROBOT_BASE[0] + 0.25 and all(
                        np.hypot(x - ox, y - oy) >= r + orad + 0.01 for ox, oy, orad in occupied):
                    self._set_actor_pose(self.distractors[idx], (x, y, 0.0), rng.uniform(-np.pi, np.pi))
                    occupied.append((x, y, r))
                    self.active_distractors.append(int(idx))
                    break
        for idx in range(len(self.distractors)):
            if idx not in self.active_distractors:
                self._set_actor_pose(self.distractors[idx], (PARK[0] + idx, PARK[1], -0.75))

    def distractor_segmentation_ids(self) -> list[int]:
        return [int(self.distractors[i].per_scene_id[0]) for i in self.active_distractors]
