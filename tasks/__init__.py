"""The benchmark's scenes: registered ManiSkill3 envs, placement protocol, disturbances, experts.

Importing this package imports every task module (one per task, each defining ``TASK``), which
registers its env with ManiSkill and gymnasium, so ``gym.make("tasks:SID-PnPBox-v0")`` works from
any process (ManiSkill's replay tool included).
"""

from __future__ import annotations

import importlib
import pkgutil

from tasks.base import TaskInfo

_NOT_TASKS = {"base", "box", "disturbances", "expert", "geometry", "primitives", "regions", "robot", "settings",
              "perception"}


def _discover() -> dict[str, TaskInfo]:
    found = {}
    for mod in sorted(m.name for m in pkgutil.iter_modules(__path__)):
        if mod in _NOT_TASKS or mod.startswith("_"):
            continue
        task = getattr(importlib.import_module(f"tasks.{mod}"), "TASK", None)
        if isinstance(task, TaskInfo):
            found[task.task_id] = task
    return found


TASKS: dict[str, TaskInfo] = _discover()


def get_task(task_id: str) -> TaskInfo:
    try:
        return TASKS[task_id]
    except KeyError:
        raise KeyError(f"unknown task {task_id!r}; choose from {', '.join(TASKS)}") from None
