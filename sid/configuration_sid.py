"""SID's configuration: every value of the method in one place (LeRobot's ``configuration_*`` style).

The paper (``sid-paper.tex`` §III, Appendix B) fixes the structure but gives almost no numbers: it
names σ_p, σ_r, η(d) ∝ d clipped, α, ε_field, ε_term, ε_ID, ε_pose, H, the 2 → 100 trajectory
count, a decaying ID schedule and a disjoint outer OOD range. Every other value below is ours,
chosen for this benchmark's geometry (20 Hz control, a wrist camera 10–50 cm from its targets,
``pd_ee_pose`` steps of ≤ 15 mm) and for training on 2 CPU cores; each says why. Values marked
``# CPU budget`` are smaller than we would use on a GPU. Tune only on base seed 0 (docs/design.md §6).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

TERM_FROM = ("first", "chunk", "ensemble", "patience", "ensemble-but-last")  # SIDConfig.term_from, each explained there
GRIPPER_LEVELS = ("demos", "binary")
FLOW_INITS = ("noise", "zero")  # SIDConfig.flow_init
RECOVERY_TURNS_WHEN = ("always", "holding")  # SIDConfig.recovery_turns_when


@dataclass(frozen=True)
class SIDConfig:
    # ---------------------------------------------------------------- motion field (§III-B)
    # Normalised SE(3) distance: 5 cm of position weighs like 20° of rotation. A 5 cm / 20° error is
    # about what the ID region's ±5 cm / ±10° spread puts between two demos' approach states.
    sigma_p: float = 0.05
    sigma_r: float = 0.35
    # η(d) = min(eta_gain·d, eta_max) in σ units: gain 0.5 halves the distance to x* per step; the cap
    # bounds one sliding step to 0.3 σ = 15 mm / 6°, the expert's transit speed (tasks/expert.py).
    eta_gain: float = 0.5
    eta_max: float = 0.3
    alpha: float = 1.0  # step size on the predicted step (the paper's α); the field already holds η
    # Stop sliding when ‖f‖ (σ-normalised) < ε_field: with eta_gain 0.5 that is d(x, x*) < 0.24 σ,
    # 12 mm / 5° from the nearest demo approach state, well inside the policy's ID augmentation range
    # (4 cm / 15°). It must sit above the field norm the pose noise alone causes: the noisy oracle's
    # 3 mm / 2° per axis is d ≈ 0.2 σ, ‖f‖ ≈ 0.1, so a smaller ε_field would slide until the cap.
    eps_field: float = 0.12
    field_step_cap: int = 120  # sliding steps per field call before giving up (≈ 6 s at 20 Hz)
    field_hidden: int = 256
    field_layers: int = 4
    field_samples: int = 300_000  # regression poses: half uniform in Ω (§III-B), half near the demos
    field_train_steps: int = 10000
    field_batch: int = 1024
    field_lr: float = 1e-3
    # Ω: a box around the demos' approach states and the start views of the task's OOD region
    # (sampled from the env's own OOD placements at the look pose), widened by these margins.
    omega_margin_p: float = 0.04
    omega_margin_r: float = 0.26  # 15°
    omega_ood_views: int = 40  # OOD resets sampled to find the start views Ω must cover

    # ---------------------------------------------------------------- augmentation (§III-C, App. B)
    n_aug_trajectories: int = 100  # the paper: 2 demos → 100 trajectories
    # ID range of the EE perturbation ‖Δp‖ ≤ 4 cm, angle ≤ 15°, decaying (cosine) to zero at the end
    # of each approach segment; larger than the gap between two ID placements' views after sliding.
    id_max_trans: float = 0.04
    id_max_rot: float = 0.26
    id_schedule: str = "cosine"
    # κ, the fraction of a one-step change of the commanded EE target the arm realises before the next
    # (measured-relative) target replaces it (sid/data.py). Measured on hang_cup demo 0 through the
    # pd_ee_pose controller, a 1 cm / 5° change at one step (TCP x at rest and mid-approach, the rest
    # mid-approach; session 32): 0.39–0.40 along each TCP axis (y reaches it over ≈ 7 steps), 0.39–0.41
    # about each TCP axis (results/sid/hang_cup_grasp/achieved.py). 1.0 = the paper's relabelling
    # (the key is then left out of the checkpoint key), which assumes the actions are achieved motions;
    # ours are commanded targets. Adopted at 0.4 in session 32 on hang_cup, base seed 0, 20 paired
    # trials (results/sid/hang_cup_grasp/README.md): sid-closed ood 6 → 13 (7 won, 0 lost), id 5 → 11
    # (7 won, 1 lost); sid-open ood 10 → 10. Every SID checkpoint before it was trained with 1.0.
    tracking_gain: float = 0.4
    # OOD negatives: 1.5–3 × the ID range (6–12 cm, 22–45°), per frame along whole trajectories.
    # (1.0, 3.0), negatives from the ID range's edge, was tried on hang_cup ood (seed 0, session 7):
    # 1/10, the same as (1.5, 3.0) on a retrain; not adopted.
    ood_outer: tuple[float, float] = (1.5, 3.0)
    # The ID head's positives past a stage's reach end (ours; 0 = the paper, Appendix B: the execution
    # segments are unperturbed, so after contact the head's only positives are the demos' own frames).
    # With id_floor f > 0 the head's positives (not the policy's samples, whose labels stay the demos')
    # take their trajectory's ID perturbation scaled by max(s(t), f) wherever the target is visible and
    # not held, so a state a few mm off the demos after contact is ID to the head. Why: pour_water ood,
    # base seed 0 (session 36, scripts/sid_trace.py --index 10), the head called SID's own pour OOD
    # (p_ID 0.07–0.13) 0.14σ from a demo pour state, and the field slid back from the pour until the
    # timeout. Out of the method hash and the checkpoint key while 0.
    id_floor: float = 0.0
    # In-hand augmentation (ours, not the paper's; sid/data.py): in a stage that starts with an object
    # in the hand, each augmented trajectory also gets a constant in-hand offset Δ (‖Δp‖ ≤ trans,
    # angle ≤ rot about the TCP): the held object keeps the demo's world path and the EE is moved by
    # Δ, so the policy learns to aim the held object rather than replay the demo's EE path. Why: on
    # hang_cup (base seed 0, session 11) SID's own grasp left the mug 2–22° off the demos' in-hand
    # rotation (the expert's 100 demos: ≤ 6.8°), and the hang then released the handle beside the peg.
    # 0, 0 = off (the keys are then left out of the checkpoint key, so checkpoints trained before
    # they existed stay valid). Tried at (0.02, 0.35) on hang_cup ood, base seed 0, train_seed 0 and
    # 1 (session 12): closed 9/20 vs 7/20 without, open 7/20 vs 11/20; the traced hang was unchanged
    # (the policy does not read the held object's pose from its 32 hand points). Not adopted.
    in_hand_max_trans: float = 0.0
    in_hand_max_rot: float = 0.0

    # ---------------------------------------------------------------- policy (§III-D)
    # Target points per sample, resampled with replacement from the 256 wrist points a demo frame
    # stores a segment (bench/demos.py:WRIST_POINTS). 128 until session 45 (a CPU-budget choice); 256
    # since: on base seed 0, 20 paired trials, sid-closed ood hang_cup 17/20 against 11/20 (6 won 0
    # lost; every "terminated" hang gone: the rack's peg is a thin part of the rack's segment),
    # pour_water 15/20 against 12/20 (4 / 1), hang_tape 14/20 against 14/20 (2 / 2) (results/sid/target_points/README.md).
    # Training ≈ 20–30 % longer (hang_cup 826 s against 697 s on 2 cores).
    n_target_points: int = 256  # per sample, of the stage's target segment
    n_hand_points: int = 32  # of the gripper, and as many of a grasped object  # CPU budget
    horizon: int = 16  # H, action chunk (DP / ACT use 16–100; 16 = 0.8 s at 20 Hz)
    n_exec: int = 8  # chunk steps executed before the next query (closed loop re-checks p_ID then)
    point_dims: tuple[int, ...] = (64, 128, 256)  # PointNet per-point MLP (as DP3's encoder)
    task_embed: int = 32
    # Our addition to the paper's o_t = (P_t, g_t): "grasp_odometry" = the EE motion since the
    # gripper last closed in this stage (sid/data.py). Without it the policy cannot see how far a
    # pull or a lift has gone (the wrist view of target ∪ hand does not change then), and the stage's
    # end was never seen (pnp_box pick, base seed 0, session 4). "none" = the paper's input.
    progress_input: str = "grasp_odometry"
    # The time since the close, an input of grasp_odometry, saturates here (40 steps = 2 s at 20 Hz:
    # twice the longest expert wait, the 8–10 step dwell while the fingers close): longer waits look alike.
    progress_steps: int = 40
    velocity_hidden: int = 512
    velocity_layers: int = 3
    flow_steps: int = 10  # Euler steps from τ = 0 to 1 at inference
    # Where the Euler integration starts (inference only): "noise" = A⁰ ~ N(0, I), the paper's flow
    # matching; "zero" = A⁰ = 0, the noise's mode, one deterministic chunk per observation (ours).
    # Why try it: on hang_cup's own training frames (stage 1, mug held; session 35) the sampled chunk
    # misses the label by 5.0 / 7.6 / 5.4 mm rms over the 8 executed steps, started from 0 by 2.6 / 5.4 /
    # 4.9 mm; the sampling spread is 1.5–2.7 mm sd. Tried on hang_cup ood, base seed 0, 20 paired trials:
    # 8/20 vs 10/20 (2 won, 4 lost; results/sid/flow_init/). Not adopted. Out of the method hash while "noise".
    flow_init: str = "noise"
    # The termination dimension's target: "step" = 1 from the stage's end step on, on padded chunk
    # steps too; "spike" = 1 at the end step only (sid/data.py says why it is not the default).
    term_target: str = "step"
    train_steps: int = 4000  # CPU budget (paper profile; × profile.train_scale)
    batch: int = 96  # CPU budget
    ood_batch: int = 64
    lr: float = 3e-4
    weight_decay: float = 1e-6
    # Added to the demo set's seed for every draw of the training (field poses, augmentation, the
    # nets' initialisation and batches): 0, 1, 2 … are independent trainings of one config on one
    # demo set, to measure training variance before adopting a change (session 7: two retrains of one
    # hang_cup config gave 1/10 and 4/10 on the same episodes).
    train_seed: int = 0

    # ---------------------------------------------------------------- inference (§III-E, Alg. 1–2)
    eps_term: float = 0.5  # termination dimension is trained on {0, 1}
    # TermDim(A_t): "first" = the chunk's first step, the termination of the state just observed; a
    # later step above ε_term only cuts the executed part there, so the next query decides on a
    # fresh observation. "chunk" = terminate at the first executed step above ε_term (a prediction):
    # it ended open_drawer halfway through the pull, where the wrist view of the handle does not
    # change, so the end's timing is not observable (base seed 0: ood 5/10 with "chunk").
    # "ensemble" = "first", with the first step's value averaged with what the previous chunk, run to
    # its end just before, predicted for this step: ends the "one step from the end" loop where each
    # query predicts the end at its step 1 (> ε_term) but 0.35–0.47 at its step 0 (multi_pnp_box
    # open_box, base seed 0, session 8: the closed loop then drifted, p_ID fell and the field and the
    # policy alternated for 1200 steps). sid-closed there, ood, one checkpoint, 10 trials: 7/10 with
    # "ensemble", 1/10 with "first". Not the default: on the five other tasks (session 9, dcb9019, 70
    # paired episodes) it ended final stages 1–24 steps early, before success held: 36/70 vs 39/70.
    # "patience" (the default) = "first", but after term_patience queries in a row that each planned
    # the end at their step 1 and not at step 0, the last one terminates, and while that loop lasts
    # the closed loop's policy keeps the stage (no p_ID check: the loop drifts the EE, p_ID falls and
    # the field slid back from the stage's end, which is how multi_pnp_box's loop ran for 1200 steps).
    # Session 9, patience 3 without the hold: multi_pnp_box 7/10 vs 4/10, but hang_tape 1/10 vs 2/10
    # (there the loop came at the hang's true end and resolved itself 5 queries later); hence 8.
    # Session 10, patience 8 with the hold, sid-closed on session 9's checkpoints (dcb9019), base seed
    # 0, 10 trials on each of the 8 cells: 46/80 vs 43/80 with "first" (multi_pnp_box 7/10 vs 4/10,
    # 3 won, 0 lost; 72 of the 80 episodes identical). sid-open keeps "first" (SIDOpen: its loop has
    # no field to slide back to; patience not measured there).
    # "ensemble-but-last" (the default since session 48) = "ensemble" on every stage but the task's last,
    # "patience" on the last: on the 256-point checkpoints multi_pnp_box's open_box loop outlasts the
    # patience (seed 0, ood, 20 trials: 4/20 with "patience", 18/20 with "ensemble"), while "ensemble"
    # ends hang_cup's final hang early (12/20 vs 17/20). "ensemble-but-last" on all six tasks, seed 0,
    # ood, 20 paired trials each against "patience": multi_pnp_box 18 vs 4, hang_cup 16 vs 17, pour_water
    # 15 vs 15, hang_tape 14 vs 14, pnp_box 20 vs 20, open_drawer (one stage) the same by construction:
    # 15 won, 2 lost (results/sid/term_256/README.md).
    term_from: str = "ensemble-but-last"
    term_patience: int = 8  # queries in a row (one step each, 0.4 s at 20 Hz); hang_tape's true-end loop ran 5
    # Hysteresis of the gripper command: a switch to another level needs the sampled value more than
    # band past the midpoint between the two levels; 0 = plainly the nearest level (sid/pipeline.py:
    # gripper_command). Tried 0.5 with the binary levels on hang_cup ood (seed 0, session 7): 0/10 vs
    # 1/10 with 0; the drift it aimed at was the partial release below (it never crossed 0).
    gripper_band: float = 0.0
    # Which commands a sampled gripper value snaps to: "demos" = the distinct commands of the demos
    # the policy trained on (sid/data.py: gripper_levels), "binary" = open +1 / closed −1. The experts
    # release with partial openings (hang_cup −0.2: ≈ 1 cm per finger, which frees the handle without
    # sweeping a finger into the mug; hang_tape 0.2 and 0.4; open_drawer 0.12), so "binary" turned
    # hang_cup's release (the policy samples ≈ −0.2 there, as the demos command) into "stay closed":
    # traced in session 11 (scripts/sid_trace.py --task hang_cup --setting ood --index 3: the policy
    # follows the demos' hang to 13 steps before the stage's end, 0.2–0.3 σ from them, and stalls
    # with the fingers closed until the mug slips). The expert tasks with only ±1 are unchanged.
    # Same checkpoints (5347029), base seed 0, 10 trials, closed / open: hang_cup ood 4/10 / 5/10 vs
    # 3/10 / 1/10 binary, hang_tape ood 8/10 / 5/10 vs 1/10 / 0/10, open_drawer id and ood unchanged.
    gripper_levels: str = "demos"
    eps_id: float = 0.5  # p_ID is a calibrated-ish probability from BCE
    eps_pose: float = 0.3  # pose score below this → Recovery (the noisy oracle's dropout level)
    max_recoveries: int = 3  # per stage (docs/design.md §7)
    # Closed loop only (ours, not in Alg. 2; False = the paper): a stage's first decision slides with
    # the field whatever p_ID says, as the open loop always does, and p_ID routes from the stage's
    # first policy chunk on. Why: hang_cup `id`, seed 0, the closed loop skipped the field at the look
    # pose (p_ID > ε_ID) in the episodes it lost and the open loop won (results/sid/eps_id/README.md).
    # Seed 0, 20 paired trials, `id`: hang_cup 11 → 18 (7 won 0 lost), pnp_box 11 → 19 (9 / 1),
    # hang_tape 20 → 20; `ood` 42 → 41 of 60 on the same three (hang_cup 13 → 10, 1 / 4: sampling chaos,
    # the same routes). The default since session 34 (every closed-loop variant); sid-open sets it
    # False (it has no p_ID routing to skip), and to_dict() leaves it out while False, so sid-open's
    # hash and the records made before it stand.
    stage_start_field: bool = True
    # Closed loop only (ours; 1 = Alg. 2): after a policy chunk, this many queries in a row with p_ID ≤
    # ε_ID before the loop leaves the policy for the field or a Recovery; until then the policy keeps
    # the stage. Why: hang_tape ood, seed 1000 (session 34), 16 of sid-closed's 19 failures re-entered
    # the field 3+ times in the hang stage, and most also ran Recoveries, each a trip back to the look
    # pose. Left out of to_dict() while 1, so no method hash changes. Seed 0, 20 paired trials, ood:
    # hang_tape 14/20 → 14 (2), 13 (3); hang_cup 10 → 10, 10 — fewer re-entries, the timeouts become
    # "terminated" hangs (results/sid/reroute_patience/README.md). Not adopted.
    reroute_patience: int = 1
    # Recovery k of a stage (1-based) moves to the start look pose T_init shifted by
    # recovery_shifts[k − 1] (robot base frame, m; missing entries: T_init itself). The paper's
    # Recovery is "a predefined safe observation pose"; with the start look pose alone every
    # Recovery after the first lands where the last one did. Traced on pour_water ood (base seed 0,
    # session 12, scripts/sid_trace.py --index 3, 4, 9): back at T_init for the pour with the teapot
    # in hand, the cup's origin is inside the wrist view but its segment has 0 points (the held
    # teapot covers it), so the three Recoveries ran at once on the same view and the policy then
    # ran blind (p_ID 0, no target points), climbing 30 cm before the cup came into view. Tried
    # there (same checkpoint, 10 trials): ±12 cm sideways 6/10 (the same as without), +15 / +28 cm up
    # 5/10 (the cup still hidden 28 cm up, IK failures at the top). Not adopted: () = T_init.
    recovery_shifts: tuple[tuple[float, float, float], ...] = ()
    # … and turned by recovery_turns[k − 1] (a rotation vector in the TCP frame, rad; missing entries:
    # T_init's orientation). Probed in session 13 (pour_water ood, the expert's grasp, back at the look
    # pose with the teapot in hand, Ω's seeds 1_000_000 + i, not evaluation seeds): the cup's pixels at
    # T_init are < 200 in 4 of 20 resets, ≥ 500 in 15; turned −30° about the TCP's y, ≥ 500 in 19 (3 of
    # the 4) without spilling (turns about x spill up to 24 of 24 spheres; moving up shows less: the cup shrinks
    # behind the same teapot footprint). scripts/held_view_probe.py, results/sid/held_view_pour_water.txt.
    # Session 16 (results/sid/recovery_turns/): ((0, −0.52, 0),) on the first Recovery, pour_water
    # ood seed 0, 50 trials, 24 → 35 (11 won, 0 lost); on the session-36 config 8 → 12 of 20 (4 / 0).
    # The default since session 37, with recovery_turns_when "holding" (below; results/sid/held_turn/).
    recovery_turns: tuple[tuple[float, float, float], ...] = ((0.0, -0.52, 0.0),)
    # When recovery_turns apply: "always", or "holding" — only to a Recovery that starts with an
    # object in the gripper (the wrist cloud's grasped key), the mechanism measured (the held object
    # hides the next stage's target at the look pose); other Recoveries go to the shifted T_init
    # unturned. Left out of to_dict() while "always" (the records made before "holding" existed keep
    # their hashes). "holding" is the default since session 37: seed 0, 20 paired trials, ood, against
    # the unturned config: pour_water 12 / 8 (4 won 0 lost; the unscoped turn), hang_cup 11 / 10 (1 / 0),
    # hang_tape 14 / 14 (19 of 20 step for step), pnp_box 17 / 17 and multi_pnp_box 20 / 20 (every
    # episode step for step: no Recovery there starts holding); results/sid/held_turn/README.md.
    # sid-open keeps the unturned Recovery (SIDOpen.overrides): measured closed-loop only.
    recovery_turns_when: str = "holding"
    look_speed: float = 0.015  # m / step when returning to the look pose (the expert's transit speed)
    look_turn: float = 0.10  # rad / step

    # ---------------------------------------------------------------- perception (docs/design.md §7)
    perception: str = "noisy-oracle"
    # The perception model's revision (sid/perception.py), in the method config so records of an
    # earlier model get another method hash and are never merged with newer ones. 2 (session 27):
    # the noisy oracle's visible fraction uses the current depth, not the lagged pose's.
    perception_rev: int = 2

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
        d = asdict(self)
        if not d["stage_start_field"]:
            d.pop("stage_start_field")
        if d["reroute_patience"] == 1:
            d.pop("reroute_patience")
        if d["flow_init"] == "noise":
            d.pop("flow_init")
        if d["recovery_turns_when"] == "always":
            d.pop("recovery_turns_when")
        if d["id_floor"] == 0.0:
            d.pop("id_floor")
        return d

    def train_dict(self) -> dict:
        """The part that defines training (SID-open and SID-closed share it, and one checkpoint)."""
        d = self.to_dict()
        for k in ("alpha", "eps_field", "field_step_cap", "n_exec", "flow_steps", "eps_term", "term_from",
                  "term_patience", "gripper_band", "gripper_levels",
                  "eps_id", "eps_pose", "max_recoveries", "recovery_shifts", "recovery_turns", "look_speed", "look_turn", "perception",
                  "perception_rev"):
            d.pop(k)
        d.pop("stage_start_field", None)
        d.pop("reroute_patience", None)
        d.pop("flow_init", None)
        d.pop("recovery_turns_when", None)
        if d["tracking_gain"] == 1.0:
            d.pop("tracking_gain")
        if d["in_hand_max_trans"] == 0.0 and d["in_hand_max_rot"] == 0.0:
            d.pop("in_hand_max_trans")
            d.pop("in_hand_max_rot")
        return d
