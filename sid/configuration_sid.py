"""SID's configuration: every value of the method in one place (LeRobot's ``configuration_*`` style).

The paper (``sid-paper.tex`` §III, Appendix B) fixes the structure but gives almost no numbers: it
names σ_p, σ_r, η(d) ∝ d clipped, α, ε_field, ε_term, ε_ID, ε_pose, H, the 2 → 100 trajectory
count, a decaying ID schedule and a disjoint outer OOD range. Every other value below is ours,
chosen for this benchmark's geometry (20 Hz control, a wrist camera 10–50 cm from its targets,
``pd_ee_pose`` steps of ≤ 15 mm) and for training on 2 CPU cores; each says why. Values marked
``# CPU budget`` are smaller than we would use on a GPU. Values chosen by measurement were tuned on
base seed 0 only (docs/design.md §6); ``experiments/<name>/`` is the investigation that chose or
rejected each. docs/sid.md explains the method and its deviations from the paper; docs/changelog.md
lists the changes of these defaults and the method hashes they re-keyed.
"""

from __future__ import annotations

from dataclasses import dataclass

from bench.config import config_dict, hp
from bench.config import train_dict as config_train_dict

TERM_FROM = ("first", "chunk", "ensemble", "patience", "ensemble-but-last")  # SIDConfig.term_from, each explained there
GRIPPER_LEVELS = ("demos", "binary")
FLOW_INITS = ("noise", "zero")  # SIDConfig.flow_init
RECOVERY_TURNS_WHEN = ("always", "holding")  # SIDConfig.recovery_turns_when


@dataclass(frozen=True)
class SIDConfig:
    version: int = 1  # bumped, with a line in docs/changelog.md, when a change alters what the default does
    # ---------------------------------------------------------------- motion field (§III-B)
    # Normalised SE(3) distance (eq. se3_metric): 5 cm of position weighs like 20° of rotation, about
    # what the ID region's ±5 cm / ±10° spread puts between two demos' approach states.
    sigma_p: float = 0.05
    sigma_r: float = 0.35
    # η(d) = min(eta_gain·d, eta_max) in σ units (the paper's "η(d) ∝ d with clipping"): gain 0.5 halves
    # the distance to x* per step; the cap bounds one step to 0.3 σ = 15 mm / 6°, the expert's transit speed.
    eta_gain: float = 0.5
    eta_max: float = 0.3
    alpha: float = hp(1.0, inference=True)  # step size on the predicted step (the paper's α); the field already holds η
    # Stop sliding when ‖f‖ (σ units) < ε_field, i.e. d(x, x*) < 0.24 σ (12 mm / 5°): well inside the
    # policy's ID range, and above the ‖f‖ ≈ 0.1 the noisy oracle's pose noise alone causes.
    eps_field: float = hp(0.12, inference=True)
    # Sliding steps per field call before handing over anyway (≈ 6 s at 20 Hz); 40 and 60 did not
    # help where mid-hang field calls ran long (experiments/field_cap/).
    field_step_cap: int = hp(120, inference=True)
    field_hidden: int = 256
    field_layers: int = 4
    # Regression poses: half uniform in Ω (§III-B), half near the demos, where v* turns and a uniform
    # draw alone left ‖f‖ at half ‖v*‖, stopping the slide 2–4 cm early.
    field_samples: int = 300_000
    field_train_steps: int = 10000
    field_batch: int = 1024
    field_lr: float = 1e-3
    # Ω: a box around the demos' approach states and the start views of the task's OOD region
    # (sampled from the env's own OOD placements at the look pose), widened by these margins.
    omega_margin_p: float = 0.04
    omega_margin_r: float = 0.26  # 15°
    omega_ood_views: int = 40  # OOD resets sampled to find the start views Ω must cover

    # ---------------------------------------------------------------- augmentation (§III-C, App. B)
    n_aug_trajectories: int = 100  # the paper's 2 demos → 100 (§IV-A; its Appendix A ablation says 50)
    # ID range of the EE perturbation: ‖Δp‖ ≤ 4 cm, angle ≤ 15°, larger than the gap between two ID
    # placements' views after sliding; decayed (cosine) to zero at the end of each approach segment
    # (Appendix B). A linear decay changed nothing (experiments/target_points/).
    id_max_trans: float = 0.04
    id_max_rot: float = 0.26
    id_schedule: str = "cosine"
    # κ: the fraction of a one-step change of the commanded EE target the arm realises before the next
    # target replaces it, 0.39–0.41 per TCP axis (experiments/hang_cup_grasp/achieved.py). 1.0 = the paper's
    # relabelling, which assumes achieved motions; our actions are commanded targets (sid/data.py).
    tracking_gain: float = hp(0.4, v1_train_omit=1.0)
    # OOD negatives at 1.5–3 × the ID range, one per frame along whole trajectories (Appendix B: "each
    # point along the original trajectory"); (1.0, 3.0), negatives from the ID range's edge, was no better.
    ood_outer: tuple[float, float] = (1.5, 3.0)
    # Ours, off (0 = the paper: after contact the ID head's positives are the demos' own frames); f > 0
    # perturbs those positives by max(s(t), f) of their trajectory's ID perturbation where the target is
    # visible and not held. 0.25 did not help pour_water's pour (experiments/id_floor/).
    id_floor: float = hp(0.0, v1_omit=0.0)
    # In-hand augmentation (ours, off; sid/data.py): a constant in-hand offset Δ per augmented trajectory
    # in stages that start holding an object. No gain on hang_cup's hang: the policy does not read the
    # held object's pose from its hand points (experiments/in_hand_aug/).
    in_hand_max_trans: float = hp(0.0, v1_train_omit=0.0)
    in_hand_max_rot: float = hp(0.0, v1_train_omit=0.0)

    # ---------------------------------------------------------------- policy (§III-D)
    # Target points per sample, resampled with replacement from the 256 wrist points a demo frame stores
    # a segment (bench/demos.py:WRIST_POINTS): at 128 thin parts such as the rack's peg kept too few
    # points (experiments/target_points/). Training ≈ 20–30 % longer than at 128.
    n_target_points: int = 256  # per sample, of the stage's target segment
    n_hand_points: int = 32  # of the gripper, and as many of a grasped object  # CPU budget
    horizon: int = 16  # H, action chunk (DP / ACT use 16–100; 16 = 0.8 s at 20 Hz)
    # Chunk steps executed before the next query (the closed loop re-checks p_ID then); 4 did not make
    # the open loop's flap push land better (experiments/open_nexec/).
    n_exec: int = hp(8, inference=True)
    point_dims: tuple[int, ...] = (64, 128, 256)  # PointNet per-point MLP (as DP3's encoder)
    task_embed: int = 32
    # Our addition to the paper's o_t = (P_t, g_t) (sid/data.py): "grasp_odometry" = the EE motion since
    # the gripper last closed in this stage. While the hand pulls or lifts, the wrist view of target ∪ hand
    # does not change, so without it the policy never saw a stage's end (pnp_box, seed 0). "none" = the
    # paper's input (sid-closed-noprogress).
    progress_input: str = "grasp_odometry"
    # The time since the close, an input of grasp_odometry, saturates here (40 steps = 2 s at 20 Hz:
    # twice the longest expert wait, the 8–10 step dwell while the fingers close): longer waits look alike.
    progress_steps: int = 40
    velocity_hidden: int = 512
    velocity_layers: int = 3
    flow_steps: int = hp(10, inference=True)  # Euler steps from τ = 0 to 1 at inference
    # Where the Euler integration starts (inference only): "noise" = A⁰ ~ N(0, I), the paper's flow
    # matching; "zero" = A⁰ = 0, one deterministic chunk per observation (ours; no gain, experiments/flow_init/).
    flow_init: str = hp("noise", inference=True, v1_omit="noise")
    # The termination dimension's target: "step" = 1 from the stage's end step on, on padded chunk
    # steps too; "spike" = 1 at the end step only (sid/data.py says why it is not the default).
    term_target: str = "step"
    train_steps: int = 4000  # CPU budget (× profile.train_scale); 8000 changed nothing (experiments/train_budget/)
    batch: int = 96  # CPU budget
    ood_batch: int = 64
    lr: float = 3e-4
    weight_decay: float = 1e-6
    # Added to the demo set's seed for every draw of the training (field poses, augmentation, the nets'
    # initialisation and batches): 0, 1, 2 … are independent trainings of one config on one demo set, to
    # measure training variance before adopting a change (one retrain can move a 10-trial cell by 3).
    train_seed: int = 0

    # ---------------------------------------------------------------- inference (§III-E, Alg. 1–2)
    eps_term: float = hp(0.5, inference=True)  # termination dimension is trained on {0, 1}
    # TermDim(A_t), the step of the chunk the termination is read from (ours in detail):
    # "first" = the chunk's first step, the termination of the state just observed; a later step above
    #   ε_term only cuts the executed part there, so the next query decides on a fresh observation.
    # "chunk" = the first executed step above ε_term, a prediction: it ended open_drawer halfway through
    #   the pull, where the wrist view does not change, so the end's timing is not observable.
    # "ensemble" = "first" with step 0 averaged with what the previous chunk, run to its end just before,
    #   predicted for this step: ends the "one step from the end" loop (each query plans the end at its
    #   step 1, step 0 just under ε_term), but ends final stages a few steps early, before success holds.
    # "patience" = "first", and after term_patience such queries in a row the last one terminates; while
    #   that loop lasts the closed loop keeps the policy (no p_ID check: the field would slide back from
    #   the stage's end) (experiments/term_patience_hold/).
    # "ensemble-but-last" = "ensemble" on every stage but the task's last, "patience" on the last:
    #   multi_pnp_box's open_box loop outlasts the patience, and "ensemble" ends hang_cup's final hang
    #   early (experiments/term_256/). sid-open keeps "first" (SIDOpen).
    term_from: str = hp("ensemble-but-last", inference=True)
    # Queries in a row (one step each, 0.4 s at 20 Hz): more than the 5 that the loop at hang_tape's true
    # end of the hang ran before it resolved itself (3 ended that stage too early).
    term_patience: int = hp(8, inference=True)
    # Hysteresis: a switch to another gripper level needs the sample more than band past the midpoint
    # (sid/pipeline.py: gripper_command); 0 = the nearest level. 0.5 did not help hang_cup, whose
    # apparent drift was the experts' partial release (gripper_levels).
    gripper_band: float = hp(0.0, inference=True)
    # What a sampled gripper value snaps to: "demos" = the demos' distinct commands (sid/data.py), "binary"
    # = ±1. The experts release with partial openings (hang_cup −0.2, hang_tape 0.2 / 0.4, open_drawer
    # 0.12: fingers that free the handle without sweeping into the mug), which "binary" made "stay closed".
    gripper_levels: str = hp("demos", inference=True)
    # p_ID is a calibrated-ish probability from BCE; 0.3 and 0.15 did not help (experiments/eps_id/)
    eps_id: float = hp(0.5, inference=True)
    eps_pose: float = hp(0.3, inference=True)  # pose score below this → Recovery (the noisy oracle's dropout level)
    max_recoveries: int = hp(3, inference=True)  # per stage (docs/design.md §7)
    # Closed loop only (ours; False = Alg. 2): a stage's first decision slides with the field whatever p_ID
    # says, as the open loop does: at the look pose an ID placement can look in-distribution, and the
    # policy then grasped off the demos (experiments/eps_id/). sid-open sets it False.
    stage_start_field: bool = hp(True, inference=True, v1_omit=False)
    # Closed loop only (ours; 1 = Alg. 2): after a policy chunk, this many queries in a row with p_ID ≤
    # ε_ID before the loop leaves the policy for the field or a Recovery. 2 and 3 gave fewer field
    # re-entries but no fewer failures: the re-entries are a symptom (experiments/reroute_patience/).
    reroute_patience: int = hp(1, inference=True, v1_omit=1)
    # Recovery k of a stage (1-based) goes to the start look pose T_init (the paper: "a predefined safe
    # observation pose") shifted by recovery_shifts[k − 1] (base frame, m; missing: T_init). Shifts
    # sideways or up did not show pour_water's cup behind the held teapot, hence () = T_init.
    recovery_shifts: tuple[tuple[float, float, float], ...] = hp((), inference=True)
    # … and turned by recovery_turns[k − 1] (a rotation vector in the TCP frame, rad; missing entries:
    # T_init's orientation): −30° about the TCP's y on the first Recovery looks past a held teapot without
    # spilling (experiments/held_view_probe/, experiments/recovery_turns/, experiments/held_turn/).
    recovery_turns: tuple[tuple[float, float, float], ...] = hp(((0.0, -0.52, 0.0),), inference=True)
    # When recovery_turns apply: "always", or "holding" = only to a Recovery that starts with an object in
    # the gripper, the mechanism measured (the held object hides the next target at the look pose;
    # experiments/held_turn/). sid-open keeps the unturned Recovery: the turn was measured closed-loop only.
    recovery_turns_when: str = hp("holding", inference=True, v1_omit="always")
    look_speed: float = hp(0.015, inference=True)  # m / step when returning to the look pose (the expert's transit speed)
    look_turn: float = hp(0.10, inference=True)  # rad / step

    # ---------------------------------------------------------------- perception (docs/design.md §7)
    perception: str = hp("noisy-oracle", inference=True)  # or "icp" (sid/perception.py)
    # The perception model's revision (sid/perception.py), in the method config so records of an earlier
    # model get another method hash and are never merged with newer ones. 2: the noisy oracle's visible
    # fraction uses the current depth, not the lagged pose's.
    perception_rev: int = hp(2, inference=True)

    def __post_init__(self) -> None:
        if self.reroute_patience < 1:
            raise ValueError(f"reroute_patience {self.reroute_patience}: expected ≥ 1 (1 = Alg. 2)")
        if not 0.0 <= self.id_floor <= 1.0:
            raise ValueError(f"id_floor {self.id_floor}: expected 0 ≤ f ≤ 1 (a fraction of the ID range)")
        if not 0.0 < self.tracking_gain <= 1.0:
            raise ValueError(f"tracking_gain {self.tracking_gain}: expected 0 < κ ≤ 1")
        if self.term_from not in TERM_FROM:
            raise ValueError(f"term_from {self.term_from!r}: expected one of {', '.join(TERM_FROM)}")
        if self.flow_init not in FLOW_INITS:
            raise ValueError(f"flow_init {self.flow_init!r}: expected one of {', '.join(FLOW_INITS)}")
        if self.recovery_turns_when not in RECOVERY_TURNS_WHEN:
            raise ValueError(f"recovery_turns_when {self.recovery_turns_when!r}: expected one of {', '.join(RECOVERY_TURNS_WHEN)}")
        if self.gripper_levels not in GRIPPER_LEVELS:
            raise ValueError(f"gripper_levels {self.gripper_levels!r}: expected one of {', '.join(GRIPPER_LEVELS)}")

    def to_dict(self) -> dict:
        """The method config, hashed into every record's key (``bench.config.config_dict``)."""
        return config_dict(self)

    def train_dict(self) -> dict:
        """The part that defines training (SID-open and SID-closed share it, and one checkpoint)."""
        return config_train_dict(self)
