"""ACT: the action representation, shapes and the padding mask, the KL term, temporal ensembling,
overfitting one batch, and the method end to end on a 1-demo open_drawer set (train through
Method.train, reload the checkpoint to identical outputs, refuse a mismatched config, act in the
episode loop)."""

import json

import numpy as np
import pytest
import torch

from baselines.act import ACTConfig, ACTModel, TemporalEnsembler, act_loss
from baselines.act.method_act import ACT, ACTTemporalEnsemble
from baselines.common.checkpoint import CHECKPOINT, LOSS_CURVE, CheckpointMismatch, load_checkpoint
from baselines.common.data import from_controller, to_controller
from bench.contract import EpisodeContext, checkpoint_dir, get_profile
from tasks.geometry import action_to_ee_pose


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch thread: on the shared 2-core machine, two OpenMP threads competing with another
    process slow these small models down by orders of magnitude; restored afterwards."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


TINY = dict(backbone_width=8, hidden_dim=32, dim_feedforward=64, nheads=2, enc_layers=1, vae_enc_layers=1, latent_dim=4,
            chunk_size=8, batch_size=4, train_steps=100, log_every=1)


def _batch(cfg, B=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    state = torch.randn(B, cfg.state_dim, generator=g)
    images = torch.randn(B, len(cfg.cameras), 3, 64, 64, generator=g)
    actions = torch.randn(B, cfg.chunk_size, cfg.action_dim, generator=g)
    pad = torch.zeros(B, cfg.chunk_size, dtype=torch.bool)
    pad[0, 5:] = True
    pad[1, 2:] = True
    return state, images, actions, pad


def test_controller_actions_round_trip_through_rot6d_across_the_roll_wrap():
    rng = np.random.default_rng(0)
    a = np.concatenate([rng.uniform(-0.5, 0.5, (50, 3)), rng.uniform(-np.pi, np.pi, (50, 3)), rng.uniform(-1, 1, (50, 1))], 1)
    a[:2, 3] = [np.pi - 1e-4, -np.pi + 1e-4]  # the demos' top-down roll, on both sides of the wrap
    a[1, 4:6] = a[0, 4:6]
    a = a.astype(np.float32)
    b = from_controller(a)
    assert b.shape == (50, 10)
    assert np.abs(b[0, 3:9] - b[1, 3:9]).max() < 1e-3  # continuous where the Euler roll jumps by 2π
    back = to_controller(b)
    np.testing.assert_allclose(back[:, :3], a[:, :3], atol=1e-6)
    np.testing.assert_allclose(back[:, 6], a[:, 6])
    for x, y in zip(a, back, strict=True):
        np.testing.assert_allclose(action_to_ee_pose(y), action_to_ee_pose(x), atol=1e-5)


def test_shapes_and_the_padding_mask():
    torch.manual_seed(0)
    cfg = ACTConfig(**TINY)
    model = ACTModel(cfg).eval()
    state, images, actions, pad = _batch(cfg)
    a_hat, mu, logvar = model(state, images, actions, pad)
    assert a_hat.shape == (4, cfg.chunk_size, cfg.action_dim) and mu.shape == logvar.shape == (4, cfg.latent_dim)
    a0, mu0, lv0 = model(state, images)  # inference: z = 0, no encoder
    assert a0.shape == a_hat.shape and mu0 is None and lv0 is None
    tokens, pos = model.image_tokens(images)
    n = 4 * len(cfg.cameras)  # per camera 64² / stride 32 = 2 × 2 tokens
    assert len(cfg.cameras) == 2 and tokens.shape == (4, n, cfg.hidden_dim) and pos.shape == (n, cfg.hidden_dim)
    # one ResNet for both cameras (the official DETRVAE); its one batched call equals a call per camera
    assert len(model.backbones) == 1 and len(ACTModel(ACTConfig(**TINY, shared_backbone=False)).backbones) == 2
    per_cam = [model.input_proj(model.backbones[0](images[:, i])).flatten(2).transpose(1, 2) for i in range(2)]
    assert torch.allclose(tokens, torch.cat(per_cam, dim=1), atol=1e-5) and torch.equal(pos[:4], pos[4:])
    # padded targets change neither the CVAE posterior nor the L1 loss; a supervised one does both
    other = actions.clone()
    other[pad] += 100.0
    mu1, _ = model.encode_latent(state, actions, pad)
    mu2, _ = model.encode_latent(state, other, pad)
    torch.testing.assert_close(mu1, mu2)
    torch.manual_seed(1)
    l_a = act_loss(model, state, images, actions, pad, cfg.kl_weight)
    torch.manual_seed(1)
    l_b = act_loss(model, state, images, other, pad, cfg.kl_weight)
    torch.testing.assert_close(l_a["l1"], l_b["l1"])
    changed = actions.clone()
    changed[0, 0] += 1.0
    torch.manual_seed(1)
    assert act_loss(model, state, images, changed, pad, cfg.kl_weight)["l1"] != l_a["l1"]
    torch.testing.assert_close(l_a["loss"], l_a["l1"] + cfg.kl_weight * l_a["kl"])


def test_temporal_ensembling_weights_the_oldest_prediction_most():
    ens = TemporalEnsembler(m=0.5)
    ens.add(0, np.zeros((4, 2)))
    np.testing.assert_allclose(ens.action(0), 0.0)
    ens.add(1, np.ones((4, 2)))
    w = np.exp(-0.5 * np.arange(2))
    w /= w.sum()
    np.testing.assert_allclose(ens.action(1), w[1] * 1.0)  # step 1: chunk 0 (oldest, weight w0) says 0, chunk 1 says 1
    ens.add(5, np.full((4, 2), 3.0))  # chunks that no longer cover the present are dropped
    np.testing.assert_allclose(ens.action(5), 3.0)


def test_overfitting_one_batch_drives_the_loss_down():
    torch.manual_seed(0)
    cfg = ACTConfig(**{**TINY, "dropout": 0.0})
    model = ACTModel(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    batch = _batch(cfg)
    losses = []
    for _ in range(120):
        loss = act_loss(model, *batch, cfg.kl_weight)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert np.mean(losses[-5:]) < 0.3 * losses[0], (losses[0], losses[-5:])


# ---------------------------------------------------------------------------------------------- end to end
def test_act_trains_reloads_and_acts_in_the_episode_loop(drawer_demo, drawer_env):
    from bench.episode import run_episode
    from bench.observations import make_observer

    smoke = get_profile("smoke")
    method = ACT(ACTConfig(**TINY))
    policy = method.train(drawer_demo, "open_drawer", smoke)
    d = checkpoint_dir(method, "open_drawer", drawer_demo.id, smoke)
    assert (d / CHECKPOINT).exists()
    curve = json.loads((d / LOSS_CURVE).read_text())
    assert curve["steps"] == 2 and [p[0] for p in curve["curve"]] == [1, 2] and all(np.isfinite(p[1]) for p in curve["curve"])

    env = drawer_env
    raw, _ = env.reset(seed=5)
    obs = make_observer(method.observations)(env, raw)
    assert obs["global_rgb"].shape == obs["wrist_rgb_small"].shape == (128, 128, 3)  # the demos' image sizes
    ctx = EpisodeContext("open_drawer", "id", "id", 0, 5, env)
    policy.reset(ctx)
    out = policy.act(obs)
    assert out["action"].shape == (TINY["chunk_size"], 7) and np.isfinite(out["action"]).all()

    again = method.train(drawer_demo, "open_drawer", smoke)  # loads the checkpoint: identical outputs
    again.reset(ctx)
    np.testing.assert_array_equal(again.act(obs)["action"], out["action"])
    with pytest.raises(CheckpointMismatch, match="chunk_size"):
        load_checkpoint(d, "act", ACTConfig(**{**TINY, "chunk_size": 4}).train_dict())

    r = run_episode(env, policy, EpisodeContext("open_drawer", "id", "id", 0, 5, env), max_steps=10,
                    observe=make_observer(method.observations))
    assert r.failure_reason in ("timeout", None) and r.steps == 10
    assert r.policy_stats == {"queries": 2}  # a chunk of 8, then a second query

    te = ACTTemporalEnsemble(ACTConfig(**TINY))  # the registered variant `act-te`
    assert te.cfg.temporal_ensemble and te.config() != method.config()  # its own method hash in the records
    assert checkpoint_dir(te, "open_drawer", drawer_demo.id, smoke) == d  # and ACT's checkpoint
    p_te = te.train(drawer_demo, "open_drawer", smoke)
    p_te.reset(ctx)
    a0 = p_te.act(obs)["action"]
    assert a0.shape == (7,)
    np.testing.assert_allclose(a0, out["action"][0], atol=1e-5)  # the first step: only one chunk to ensemble
    assert p_te.act(obs)["action"].shape == (7,) and p_te.queries == 2  # queried every step
