import logging
import os
import warnings

import pytest

os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
warnings.filterwarnings("ignore")
logging.getLogger("mani_skill").setLevel(logging.ERROR)


@pytest.fixture(autouse=True)
def _results_in_tmp(tmp_path, monkeypatch):
    """No test writes into the repository's results/: records go to a per-test temp dir."""
    monkeypatch.setenv("SID_BENCH_RESULTS", str(tmp_path / "results"))
    return tmp_path / "results"


@pytest.fixture(scope="session")
def pnp_env():
    import gymnasium as gym

    import tasks  # noqa: F401

    env = gym.make("SID-PnPBox-v0", placement="id")
    yield env
    env.close()
