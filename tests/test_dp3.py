"""DP3: farthest-point sampling, shapes, the [-1, 1] normaliser, the DDIM sampler's determinism,
the EMA schedule, overfitting one batch, the observation protocol (consecutive history), and the
method end to end on a 1-demo open_drawer set (train through Method.train, reload the checkpoint
to identical outputs, refuse a mismatched config, act in the episode loop)."""

import json

import numpy as np
import pytest
import torch

from baselines.common.checkpoint import CHECKPOINT, LOSS_CURVE, CheckpointMismatch, load_checkpoint
from baselines.common.normalization import limits_stats, make_normalizer
from baselines.dp3 import EMA, DP3Config, DP3Model, farthest_point_sample, fps, make_scheduler
from baselines.dp3.method_dp3 import DP3, DP3Policy
from bench.contract import EpisodeContext, checkpoint_dir, get_profile

TINY = dict(point_channels=(16, 32, 32), encoder_output_dim=16, state_mlp_size=(16, 16), diffusion_step_embed_dim=16,
            down_dims=(16, 32), n_groups=4, num_points=64, batch_size=8, train_steps=100, lr_warmup_steps=0, log_every=1)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch thread: on the shared 2-core machine, two OpenMP threads competing with another
    process slow these small models down by orders of magnitude; restored afterwards."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _fps_reference(p: np.ndarray, k: int) -> list[int]:
    chosen, d = [0], np.full(len(p), np.inf)
    for _ in range(k - 1):
        d = np.minimum(d, ((p - p[chosen[-1]]) ** 2).sum(1))
        chosen.append(int(d.argmax()))
    return chosen


def test_fps_returns_the_requested_count_as_a_subset_spread_out():
    g = torch.Generator().manual_seed(0)
    pts = torch.rand(3, 300, 3, generator=g)
    idx = farthest_point_sample(pts, 40)
    assert idx.shape == (3, 40) and idx.dtype == torch.long
    for b in range(3):
        assert len(set(idx[b].tolist())) == 40  # distinct points of the cloud
        assert idx[b].tolist() == _fps_reference(pts[b].numpy(), 40)
    sub = fps(pts, 40, chunk=2)
    assert sub.shape == (3, 40, 3)
    torch.testing.assert_close(sub, torch.gather(pts, 1, idx[..., None].expand(-1, -1, 3)))
    # spread out: the FPS subset's smallest pairwise gap beats a random subset's
    gaps = lambda s: torch.cdist(s, s).add(torch.eye(len(s)) * 9).min()  # noqa: E731
    assert gaps(sub[0]) > gaps(pts[0, :40])
    # fewer distinct points than asked: repeats, still points of the cloud
    few = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [1, 0, 0]]])
    assert set(farthest_point_sample(few, 5)[0].tolist()) <= {0, 1, 2}


def test_shapes_and_the_limits_normaliser():
    cfg = DP3Config(**TINY)
    model = DP3Model(cfg)
    assert model.encoder.out_dim == cfg.encoder_output_dim + cfg.state_mlp_size[-1]
    B = 5
    pts = torch.randn(B, cfg.n_obs_steps, cfg.num_points, 3)
    state = torch.randn(B, cfg.n_obs_steps, cfg.state_dim)
    cond = model.global_cond(pts, state)
    assert cond.shape == (B, cfg.n_obs_steps * model.encoder.out_dim)
    out = model.unet(torch.randn(B, cfg.horizon, cfg.action_dim), torch.tensor(3), cond)
    assert out.shape == (B, cfg.horizon, cfg.action_dim)
    sched = make_scheduler(cfg)
    assert model.sample(pts, state, sched, cfg.num_inference_steps).shape == (B, cfg.horizon, cfg.action_dim)
    assert len(sched.timesteps) == 10 and sched.config.prediction_type == "sample"
    # limits: [min, max] → [-1, 1]; a constant dimension is shifted to 0
    x = np.stack([np.linspace(-3, 5, 11), np.full(11, 2.0)], 1)
    n = make_normalizer({"x": limits_stats(x)}).normalize("x", torch.tensor(x, dtype=torch.float32))
    np.testing.assert_allclose(n[:, 0].min(), -1, atol=1e-6)
    np.testing.assert_allclose(n[:, 0].max(), 1, atol=1e-6)
    np.testing.assert_allclose(n[:, 1], 0, atol=1e-6)


def test_ddim_sampling_with_a_fixed_seed_is_deterministic():
    torch.manual_seed(0)
    cfg = DP3Config(**TINY)
    model = DP3Model(cfg).eval()
    pts, state = torch.randn(2, 2, cfg.num_points, 3), torch.randn(2, 2, cfg.state_dim)
    sched = make_scheduler(cfg)
    a = model.sample(pts, state, sched, 10, torch.Generator().manual_seed(7))
    torch.manual_seed(123)  # the global generator plays no part
    b = model.sample(pts, state, make_scheduler(cfg), 10, torch.Generator().manual_seed(7))
    c = model.sample(pts, state, sched, 10, torch.Generator().manual_seed(8))
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.allclose(a, c)
    assert a.abs().max() <= 1.0  # clip_sample: the sample stays in the normalised range


def test_ema_follows_the_official_schedule():
    ema = EMA(torch.nn.Linear(1, 1, bias=False), power=0.75, inv_gamma=1.0, max_value=0.9999)
    assert ema.decay(0) == 0.0 and ema.decay(1) == 0.0
    assert ema.decay(11) == pytest.approx(1 - 11 ** -0.75)
    assert ema.decay(10**9) == 0.9999
    model = torch.nn.Linear(1, 1, bias=False)
    ema = EMA(model)
    expect = None
    for step, w in enumerate([1.0, 2.0, 3.0]):
        with torch.no_grad():
            model.weight.fill_(w)
        d = ema.decay(step)
        expect = w if expect is None else d * expect + (1 - d) * w
        ema.step(model)
    assert ema.averaged.weight.item() == pytest.approx(expect)
    assert expect not in (1.0, 3.0)


def test_overfitting_one_batch_drives_the_loss_down():
    torch.manual_seed(0)
    cfg = DP3Config(**TINY)
    model = DP3Model(cfg)
    sched = make_scheduler(cfg)
    g = torch.Generator().manual_seed(0)
    pts, state = torch.randn(4, 2, cfg.num_points, 3, generator=g), torch.randn(4, 2, cfg.state_dim, generator=g)
    actions = torch.rand(4, cfg.horizon, cfg.action_dim, generator=g) * 2 - 1
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(150):
        loss = model.compute_loss(pts, state, actions, sched)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert np.mean(losses[-10:]) < 0.3 * np.mean(losses[:3]), (losses[:3], losses[-10:])


def test_policy_sees_consecutive_observations_before_each_sample():
    cfg = DP3Config(**TINY)
    stats = {k: {"mean": [0.0] * d, "std": [1.0] * d} for k, d in (("state", 10), ("action", 10), ("points", 3))}
    policy = DP3Policy(cfg, DP3Model(cfg), stats)
    seen = []
    policy.predict = lambda: (seen.append([t for t, _ in policy.history]), np.tile([0, 0, 0, 1, 0, 0, 0, 1, 0, 0.0], (cfg.horizon, 1)))[1]
    eye = np.eye(4, dtype=np.float32)
    obs = {"global_cloud": {"points": np.random.default_rng(0).random((200, 3), dtype=np.float32)},
           "proprio": {"ee_pose": eye, "gripper_width": 0.04}}
    policy.reset(EpisodeContext("open_drawer", "id", "id", 0, 1, None))
    lengths = []
    for _ in range(5):
        a = np.asarray(policy.act(obs)["action"])
        lengths.append(1 if a.ndim == 1 else len(a))
    # n_action_steps = 8, n_obs_steps = 2: 7 actions, then 1 more observed step, then the next sample
    assert lengths == [7, 1, 7, 1, 7]
    assert seen == [[0], [7, 8], [15, 16]]  # the start repeats its only frame


# ---------------------------------------------------------------------------------------------- end to end
def test_dp3_trains_reloads_and_acts_in_the_episode_loop(drawer_demo, drawer_env):
    from bench.episode import run_episode
    from bench.observations import make_observer

    smoke = get_profile("smoke")
    method = DP3(DP3Config(**TINY))
    policy = method.train(drawer_demo, "open_drawer", smoke)
    d = checkpoint_dir(method, "open_drawer", drawer_demo.id, smoke)
    assert (d / CHECKPOINT).exists()
    curve = json.loads((d / LOSS_CURVE).read_text())
    assert curve["steps"] == 2 and [p[0] for p in curve["curve"]] == [1, 2] and all(np.isfinite(p[1]) for p in curve["curve"])
    ckpt = torch.load(d / CHECKPOINT, weights_only=True)
    assert set(ckpt["stats"]) == {"state", "action", "points"} and "ema" in ckpt

    env = drawer_env
    raw, _ = env.reset(seed=5)
    obs = make_observer(method.observations)(env, raw)
    assert obs["global_cloud"]["points"].shape[1] == 3 and len(obs["global_cloud"]["points"]) > 1024
    policy.reset(EpisodeContext("open_drawer", "id", "id", 0, 5, env))
    out = policy.act(obs)["action"]
    assert out.shape == (7, 7) and np.isfinite(out).all()

    again = method.train(drawer_demo, "open_drawer", smoke)  # loads the checkpoint: identical outputs
    again.reset(EpisodeContext("open_drawer", "id", "id", 0, 5, env))  # same episode seed, same rng
    np.testing.assert_array_equal(again.act(obs)["action"], out)
    with pytest.raises(CheckpointMismatch, match="horizon"):
        load_checkpoint(d, "dp3", DP3Config(**{**TINY, "horizon": 8}).train_dict())

    r = run_episode(env, policy, EpisodeContext("open_drawer", "id", "id", 0, 5, env), max_steps=10,
                    observe=make_observer(method.observations))
    assert r.failure_reason in ("timeout", None) and r.steps == 10
    assert r.policy_stats == {"queries": 2}  # steps 0 (7 actions), 7 (1 action), 8 (the second sample)
