"""The four evaluation settings (docs/design.md §6) and their episode streams.

``id`` and ``ood`` have one stream each. ``dynamic`` and ``clutter`` have two: ``@id`` (placements in
the ID region, for methods trained only on ID demos: ACT, DP3) and ``@workspace`` (anywhere in the
workspace: SID, Ret-BC, MT3). The paper states the rule for ``dynamic`` (§IV-A, Q2); applying it to
``clutter`` is our choice.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Setting:
    name: str
    streams: dict[str, str]  # stream name → placement mode
    disturbances: bool = False
    clutter: bool = False
    corrupt_segmentation: bool = False  # perception corruption model (sid/) is ON
    description: str = ""


SETTINGS: dict[str, Setting] = {
    s.name: s
    for s in (
        Setting("id", {"id": "id"}, description="static scene, objects in the ID (demonstration) region"),
        Setting("ood", {"ood": "ood"}, description="static scene, objects outside the ID region, perturbed look pose"),
        Setting("dynamic", {"id": "id", "workspace": "workspace"}, disturbances=True, corrupt_segmentation=True,
                description="external disturbances move the target or the receiving object"),
        Setting("clutter", {"id": "id", "workspace": "workspace"}, clutter=True, corrupt_segmentation=True,
                description="3-6 primitive distractors near the targets"),
    )
}


def get_setting(name: str) -> Setting:
    try:
        return SETTINGS[name]
    except KeyError:
        raise KeyError(f"unknown setting {name!r}; choose from {', '.join(SETTINGS)}") from None


def default_stream(setting: str) -> str:
    return next(iter(get_setting(setting).streams))
