"""A baseline training killed part-way resumes from its last snapshot and ends with the same
weights, EMA and loss curve as a run that was never stopped: nothing lost, nothing repeated."""

import pytest
import torch

from baselines.act import ACTConfig
from baselines.act.training_act import train_act
from baselines.common.checkpoint import CHECKPOINT, RESUME
from baselines.dp3 import DP3Config
from baselines.dp3.training_dp3 import train_dp3

ACT_TINY = dict(backbone_width=8, hidden_dim=32, dim_feedforward=64, nheads=2, enc_layers=1, vae_enc_layers=1,
                latent_dim=4, chunk_size=8, batch_size=4, log_every=1)
DP3_TINY = dict(point_channels=(16, 32, 32), encoder_output_dim=16, state_mlp_size=(16, 16), diffusion_step_embed_dim=16,
                down_dims=(16, 32), n_groups=4, num_points=64, batch_size=8, lr_warmup_steps=0, log_every=1)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


class Killed(Exception):
    pass


def _kill_at(at: int):
    def progress(step, n_steps, loss):
        if step == at:
            raise Killed
    return progress


@pytest.mark.parametrize("name", ["act", "dp3"])
def test_a_killed_training_resumes_to_the_same_result(name, drawer_demo, tmp_path):
    train, cfg = (train_act, ACTConfig(**ACT_TINY)) if name == "act" else (train_dp3, DP3Config(**DP3_TINY))
    n = 7
    full = train(cfg, drawer_demo, n, tmp_path / "full", snapshot_every=2)
    assert not (tmp_path / "full" / RESUME).exists()

    d = tmp_path / "killed"
    with pytest.raises(Killed):
        train(cfg, drawer_demo, n, d, _kill_at(5), snapshot_every=2)  # dies after step 5: its last snapshot is step 4
    assert (d / RESUME).exists() and not (d / CHECKPOINT).exists()
    assert torch.load(d / RESUME, weights_only=False)["step"] == 4

    seen = []
    resumed = train(cfg, drawer_demo, n, d, lambda s, *_: seen.append(s), snapshot_every=2)
    assert seen == [5, 6, 7]  # the steps after the snapshot, once each
    assert (d / CHECKPOINT).exists() and not (d / RESUME).exists()
    assert [p[0] for p in resumed["curve"]] == list(range(1, n + 1))
    assert resumed["curve"] == full["curve"]
    for part in ("model", "ema") if name == "dp3" else ("model",):
        for k, v in full[part].items():
            assert torch.equal(v, resumed[part][k]), (part, k)

    # a snapshot of another run (here: another step budget) is not resumed from
    with pytest.raises(Killed):
        train(cfg, drawer_demo, n, tmp_path / "other", _kill_at(3), snapshot_every=2)
    seen = []
    train(cfg, drawer_demo, n + 1, tmp_path / "other", lambda s, *_: seen.append(s), snapshot_every=2)
    assert seen[0] == 1
