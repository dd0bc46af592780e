"""Console hygiene shared by the CLI, its worker processes and the experiments' scripts."""

from __future__ import annotations

import os


def quiet_maniskill() -> None:
    """Silence ManiSkill's asset-download prompt, its warnings and its INFO logging (call before
    importing ``mani_skill`` or ``tasks``)."""
    os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
    import logging
    import warnings

    warnings.filterwarnings("ignore")
    logging.getLogger("mani_skill").setLevel(logging.ERROR)
