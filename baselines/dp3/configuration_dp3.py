"""DP3's configuration (Ze et al. 2024, "3D Diffusion Policy"), LeRobot style: one dataclass, every
value with its source in the official code (github.com/YanjieZe/3D-Diffusion-Policy, under
``3D-Diffusion-Policy/diffusion_policy_3d/``) and a ``# CPU budget:`` mark where we changed it to
train on this 2-core CPU machine.

Sources are cited as ``file: key``: ``config/dp3.yaml`` (the policy, scheduler, EMA, optimiser and
training keys), ``config/task/metaworld_*.yaml`` (``shape_meta``), ``model/vision/pointnet_extractor.py``
(``PointNetEncoderXYZ``, ``DP3Encoder``), ``model/diffusion/conditional_unet1d.py``
(``ConditionalUnet1D``), ``policy/dp3.py`` (``DP3``: loss, sampling, action window),
``dataset/metaworld_dataset.py`` (``get_normalizer(mode='limits')``).

Observations and actions (where this differs from the official setup, and why):

- Point cloud: the global camera's cloud in the world frame, cropped to the workspace above the
  table (``bench.observations.GLOBAL_CROP``; official: ``use_point_crop``), xyz only
  (``use_pc_color: false``), FPS-sampled to ``num_points``. The demos store 1024 points per frame
  drawn uniformly from the cropped cloud (``bench/demos.py``); at evaluation the policy draws 1024
  the same way (from ``episode.rng``) before the same FPS, so training and evaluation clouds come
  from one distribution.
- State (``agent_pos``): the TCP pose in the robot base (xyz + 6-D rotation) and the gripper width,
  10-d (official: the benchmark's robot state, e.g. Meta-World's 9-d hand/gripper state).
- Actions: the recorded controller action (absolute ``pd_ee_pose`` EE target + gripper command)
  with the rotation as a 6-D rotation instead of Euler XYZ (10-d): the demos' roll angle sits at
  ±π and wraps; Diffusion Policy, DP3's parent, converts absolute EE rotations to 6-D for the same
  reason (``diffusion_policy/dataset/robomimic_replay_lowdim_dataset.py``: ``RotationTransformer
  ('axis_angle', 'rotation_6d')``). The policy converts back to the 7-d controller action.
- The action window follows ``policy/dp3.py`` and ``common/sampler.py`` (``pad_before =
  n_obs_steps − 1``, ``pad_after = n_action_steps − 1``): ``horizon`` actions starting at the first
  observation step t − n_obs_steps + 1, the first observation repeated before an episode's start and
  the last action after its end, for every current step t ≤ T − n_action_steps (so the executed
  actions are never padding); the policy executes ``n_action_steps`` of them from index
  n_obs_steps − 1 (the current step).
"""

from __future__ import annotations

from dataclasses import dataclass

from bench.config import config_dict, hp
from bench.config import train_dict as config_train_dict


@dataclass
class DP3Config:
    version: int = 1  # bumped, with a line in docs/changelog.md, when a change alters what the default does
    # ---- data / windows ----
    horizon: int = 16  # config/dp3.yaml: horizon (16 at commit d0508b9, where 4 is commented out; 4 in an earlier version)
    n_obs_steps: int = 2  # config/dp3.yaml: n_obs_steps
    n_action_steps: int = 8  # config/dp3.yaml: n_action_steps (8 at d0508b9; 3 with horizon 4 earlier)
    num_points: int = 512  # config/task/metaworld_*.yaml and adroit_*.yaml: shape_meta.obs.point_cloud.shape [512, 3]
    state_dim: int = 10  # ours: TCP xyz + rot6d + gripper width (official agent_pos: the benchmark's robot state)
    action_dim: int = 10  # ours: xyz + rot6d + gripper (see the module docstring)
    range_eps: float = 1e-4  # diffusion_policy's LinearNormalizer._fit(range_eps=1e-4), mode 'limits' → [-1, 1]

    # ---- point / state encoder ----
    point_channels: tuple[int, ...] = (64, 128, 256)  # pointnet_extractor.py PointNetEncoderXYZ: block_channel = [64, 128, 256]
    use_layernorm: bool = True  # config/dp3.yaml: pointcloud_encoder_cfg.use_layernorm
    final_norm: str = "layernorm"  # config/dp3.yaml: pointcloud_encoder_cfg.final_norm
    encoder_output_dim: int = 64  # config/dp3.yaml: policy.encoder_output_dim
    state_mlp_size: tuple[int, ...] = (64, 64)  # pointnet_extractor.py DP3Encoder: state_mlp_size=(64, 64)

    # ---- Conv1D UNet ----
    diffusion_step_embed_dim: int = 128  # config/dp3.yaml: policy.diffusion_step_embed_dim
    down_dims: tuple[int, ...] = (128, 256, 512)  # CPU budget: config/dp3.yaml policy.down_dims [512, 1024, 2048] (≈ 255M params)
    kernel_size: int = 5  # config/dp3.yaml: policy.kernel_size
    n_groups: int = 8  # config/dp3.yaml: policy.n_groups
    condition_type: str = "film"  # config/dp3.yaml: policy.condition_type (use_down/mid/up_condition: true)

    # ---- diffusion (diffusers DDIMScheduler) ----
    num_train_timesteps: int = 100  # config/dp3.yaml: noise_scheduler.num_train_timesteps
    beta_start: float = 0.0001  # config/dp3.yaml: noise_scheduler.beta_start
    beta_end: float = 0.02  # config/dp3.yaml: noise_scheduler.beta_end
    beta_schedule: str = "squaredcos_cap_v2"  # config/dp3.yaml: noise_scheduler.beta_schedule
    clip_sample: bool = True  # config/dp3.yaml: noise_scheduler.clip_sample
    set_alpha_to_one: bool = True  # config/dp3.yaml: noise_scheduler.set_alpha_to_one
    steps_offset: int = 0  # config/dp3.yaml: noise_scheduler.steps_offset
    prediction_type: str = "sample"  # config/dp3.yaml: noise_scheduler.prediction_type
    num_inference_steps: int = hp(10, inference=True)  # config/dp3.yaml: policy.num_inference_steps

    # ---- EMA (diffusion_policy EMAModel schedule) ----
    use_ema: bool = hp(True, inference=True)  # config/dp3.yaml: training.use_ema (evaluation with the EMA weights)
    ema_power: float = 0.75  # config/dp3.yaml: ema.power
    ema_inv_gamma: float = 1.0  # config/dp3.yaml: ema.inv_gamma
    ema_min_value: float = 0.0  # config/dp3.yaml: ema.min_value
    ema_max_value: float = 0.9999  # config/dp3.yaml: ema.max_value
    ema_update_after_step: int = 0  # config/dp3.yaml: ema.update_after_step

    # ---- optimisation ----
    batch_size: int = 64  # CPU budget: config/dp3.yaml dataloader.batch_size 128
    lr: float = 1e-4  # config/dp3.yaml: optimizer.lr (AdamW)
    betas: tuple[float, float] = (0.95, 0.999)  # config/dp3.yaml: optimizer.betas
    adam_eps: float = 1e-8  # config/dp3.yaml: optimizer.eps
    weight_decay: float = 1e-6  # config/dp3.yaml: optimizer.weight_decay
    lr_warmup_steps: int = 500  # config/dp3.yaml: training.lr_warmup_steps (cosine schedule: training.lr_scheduler)
    # CPU budget: config/dp3.yaml training.num_epochs 3000 (≈ 10⁵–10⁶ steps) → 5000 (× profile.train_scale),
    # inside the 90 min: ≈ 1 s/step, 2 threads, idle (the point encoder's LayerNorm/ReLU over
    # 64 × 2 × 512 points is ~45 % of a step); pnp_box's 100 demos trained in 4881 s;
    # 5000 × 64 windows ≈ 14 epochs of pnp_box's 22 701
    train_steps: int = 5000
    seed: int = 42  # config/dp3.yaml: training.seed
    log_every: int = 25  # loss-curve resolution (steps averaged per point); not in the official code

    def to_dict(self) -> dict:
        """The method config, hashed into every record's key (``bench.config.config_dict``)."""
        return config_dict(self)

    def train_dict(self) -> dict:
        """The part of the config that defines the trained weights (the checkpoint's key)."""
        return config_train_dict(self)
