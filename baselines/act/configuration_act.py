"""ACT's configuration (Zhao et al. 2023, "Learning Fine-Grained Bimanual Manipulation with Low-Cost
Hardware"), LeRobot style: one dataclass, every value with its source in the official code
(github.com/tonyzhaozh/act) and a ``# CPU budget:`` mark where we changed it to train on this 2-core
CPU machine.

Sources are cited as ``file: name``: ``README.md`` (the sim training command: ``--kl_weight 10
--chunk_size 100 --hidden_dim 512 --batch_size 8 --dim_feedforward 3200 --num_epochs 2000 --lr 1e-5
--seed 0``), ``imitate_episodes.py`` (``main``: fixed parameters; ``eval_bc``: temporal
aggregation), ``detr/main.py`` (``get_args_parser`` defaults), ``detr/models/detr_vae.py``
(``DETRVAE``), ``detr/models/backbone.py``, ``detr/models/position_encoding.py``, ``policy.py``
(``ACTPolicy``), ``utils.py`` (``get_norm_stats``).

Observations and actions (where this differs from the official setup, and why):

- Actions: the recorded controller action, the absolute ``pd_ee_pose`` EE target (xyz in the
  robot base) and the gripper command, i.e. ``bench.dataset.actions_of(group, "controller")``.
  Official ACT predicts absolute *joint* targets because ALOHA is joint-position controlled; our
  robot's controller is ``pd_ee_pose`` (absolute TCP targets, IK inside the controller), and every
  demo records exactly the action that controller executed, so the absolute EE target is the same
  kind of quantity (an absolute position target for the low-level controller) in our action space.
  The rotation is learned as a 6-D rotation (first two matrix columns, Zhou et al. 2019) instead of
  the controller's Euler XYZ angles: the demos' top-down grasps sit at roll ≈ ±π, where Euler
  angles wrap (the recorded roll jumps between −3.14 and +3.14), which an L1 regression cannot
  follow. The policy converts its 10-d output (xyz, rot6d, gripper) back to the 7-d controller
  action; the same conversion of a demo's actions is exact (tested).
- Observations: the global camera's RGB image (128 × 128), the wrist camera's RGB image
  block-averaged from 384² to 128 × 128 (``wrist/image`` in the demos, ``wrist_rgb_small`` at
  evaluation: the same function), and the joint positions (``qpos``, 9-d: 7 arm joints + 2
  fingers; official: the 14-d bimanual qpos). Official sim ACT uses one camera (``top``), the real
  ALOHA four (``cam_high``, ``cam_low``, two wrists); the issue asks for global + wrist. An
  earlier configuration saw the global camera only (the demos had no wrist image then):
  ``results/baselines/act/pnp_box_global_only_report.json`` holds its curve.
- Backbone: ResNet-18 trained from scratch. Official ACT uses torchvision's ImageNet-pretrained
  ResNet-18 with frozen BatchNorm (``backbone.py``: ``pretrained=True, norm_layer=FrozenBatchNorm2d``);
  nothing may be downloaded here, and frozen BatchNorm with untrained statistics is the identity, so
  the from-scratch backbone uses GroupNorm (as Diffusion Policy does when it trains its ResNet from
  scratch: ``diffusion_policy/model/vision/model_getter.py`` + ``replace_bn_with_gn``). The ResNet is
  written out in ``modeling_act.py`` (torchvision is not a dependency of this project).
- Training data: as the official ``EpisodicDataset`` (``utils.py``), each sample is a shuffled
  episode and a uniformly random step of it, with the chunk padded past the episode's end; an
  official epoch is one sample per training episode, so 2000 epochs of 80 training episodes at
  batch 8 are 20 000 steps. The official code keeps 20 % of the demos for validation and
  evaluates the best-validation checkpoint; we train on all 100 demos and evaluate the last weights
  (the loss curve is saved beside the checkpoint).
"""

from __future__ import annotations

from dataclasses import dataclass

from bench.config import config_dict, hp
from bench.config import train_dict as config_train_dict


@dataclass
class ACTConfig:
    version: int = 1  # bumped, with a line in docs/changelog.md, when a change alters what the default does
    # ---- data ----
    cameras: tuple[str, ...] = ("global/rgb", "wrist/image")  # official sim: ['top'] (constants.py SIM_TASK_CONFIGS); ALOHA: 4 incl. wrists
    state_key: str = "qpos"  # official: qpos (imitate_episodes.py main: state_dim = 14, bimanual ALOHA); ours 9-d Panda
    state_dim: int = 9
    action_dim: int = 10  # xyz + rot6d + gripper (see the module docstring; controller action is 7-d)
    chunk_size: int = 40  # official 100 steps at 50 Hz = 2 s (README --chunk_size 100; constants.py DT = 0.02); 2 s at our 20 Hz
    image_size: int = 128  # the global camera's resolution (tasks/base.py); official 480 × 640
    image_mean: tuple[float, float, float] = (0.485, 0.456, 0.406)  # policy.py ACTPolicy.__call__: transforms.Normalize (ImageNet)
    image_std: tuple[float, float, float] = (0.229, 0.224, 0.225)  # policy.py ACTPolicy.__call__
    std_clip: float = 1e-2  # utils.py get_norm_stats: np.clip(std, 1e-2, np.inf) for qpos and action

    # ---- backbone ----
    backbone: str = "resnet18"  # imitate_episodes.py main: backbone = 'resnet18' (ImageNet-pretrained there; from scratch here)
    backbone_width: int = 32  # CPU budget: ResNet-18 stem width 64 (channels 64-128-256-512) → 32 (32-64-128-256), 1/4 the FLOPs
    # detr_vae.py DETRVAE.forward: every camera goes through self.backbones[0] ("# HARDCODED"), one
    # ResNet for all cameras; ours had one per camera before (twice the backbone parameters:
    # results/baselines/act/pnp_box_two_backbones_report.json)
    shared_backbone: bool = True
    backbone_norm: str = "group"  # official FrozenBatchNorm2d on pretrained stats (backbone.py); GroupNorm from scratch (see docstring)

    # ---- transformer ----
    hidden_dim: int = 256  # CPU budget: README --hidden_dim 512 → 256 (detr/main.py default 256)
    dim_feedforward: int = 1024  # CPU budget: README --dim_feedforward 3200 → 1024
    nheads: int = 8  # imitate_episodes.py main: nheads = 8
    enc_layers: int = 4  # imitate_episodes.py main: enc_layers = 4
    dec_layers: int = 1  # imitate_episodes.py main: dec_layers = 7, but DETRVAE.forward keeps only hs[0], the first decoder
    #                      layer's output (LeRobot's ACT config notes the same and uses n_decoder_layers = 1)
    vae_enc_layers: int = 4  # detr_vae.py build_encoder: num_encoder_layers = args.enc_layers (4)
    latent_dim: int = 32  # detr_vae.py DETRVAE.__init__: self.latent_dim = 32
    dropout: float = 0.1  # detr/main.py --dropout 0.1
    pre_norm: bool = False  # detr/main.py --pre_norm (off)
    pos_temperature: float = 10000.0  # position_encoding.py PositionEmbeddingSine(temperature=10000, normalize=True)

    # ---- loss / optimisation ----
    kl_weight: float = 10.0  # README --kl_weight 10
    lr: float = 1e-4  # CPU budget: README --lr 1e-5 over 2000 epochs; we train far fewer steps (detr/main.py default lr 1e-4)
    lr_backbone: float = 1e-4  # CPU budget: imitate_episodes.py lr_backbone = 1e-5 for a pretrained backbone; ours trains from scratch
    weight_decay: float = 1e-4  # detr/main.py --weight_decay 1e-4 (AdamW, build_ACT_model_and_optimizer)
    batch_size: int = 8  # README --batch_size 8
    # CPU budget: README --num_epochs 2000 = 20 000 steps for 80 training demos (see above) → 8000 (× profile.
    # train_scale). Idle, 2 threads: 0.196 s/step with one camera on open_drawer, 0.32–0.38 s on pnp_box's set;
    # both cameras with one backbone each 0.50 s/step on pnp_box, ≈ 76 min, inside the 90 min; one
    # shared backbone 0.62 s/step (a 60-step probe), so 9000 would be ≈ 93 min, over the cap → 8000
    train_steps: int = 8000
    seed: int = 0  # README --seed 0
    log_every: int = 25  # loss-curve resolution (steps averaged per point); not in the official code

    # ---- inference ----
    temporal_ensemble: bool = hp(False, inference=True)  # imitate_episodes.py --temporal_agg (off by default); on: query every step
    # imitate_episodes.py eval_bc: exp_weights = np.exp(-k * i), k = 0.01, i = 0 the oldest prediction
    ensemble_m: float = hp(0.01, inference=True)

    def to_dict(self) -> dict:
        """The method config, hashed into every record's key (``bench.config.config_dict``)."""
        return config_dict(self)

    def train_dict(self) -> dict:
        """The part of the config that defines the trained weights (the checkpoint's key)."""
        return config_train_dict(self)
