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


@pytest.fixture(scope="module")
def drawer_demo(tmp_path_factory):
    """A 1-demo open_drawer set in a temp cache (per module; the modules of one session share the
    cache, so it is recorded once), with SID_BENCH_CACHE pointing there while the module runs."""
    from bench.demos import record_demo_set

    mp = pytest.MonkeyPatch()
    cache = tmp_path_factory.getbasetemp() / "baselines-cache"
    cache.mkdir(exist_ok=True)
    mp.setenv("SID_BENCH_CACHE", str(cache))
    yield record_demo_set("open_drawer", 1, "id", seed=0)
    mp.undo()


@pytest.fixture(scope="module")
def drawer_env():
    from bench.episode import make_env

    env = make_env("open_drawer", "id")
    yield env
    env.close()
