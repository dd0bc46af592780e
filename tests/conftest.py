import logging
import os
import warnings

import pytest

os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
warnings.filterwarnings("ignore")
logging.getLogger("mani_skill").setLevel(logging.ERROR)


@pytest.fixture(scope="session")
def pnp_env():
    import gymnasium as gym

    import tasks  # noqa: F401

    env = gym.make("SID-PnPBox-v0", placement="id")
    yield env
    env.close()
