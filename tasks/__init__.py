"""The benchmark's scenes: registered ManiSkill3 envs, placement protocol, disturbances, experts.

The task modules live in ``tasks/envs/`` (one per task, each defining ``TASK``); the scene code they
share (the base env, the robot, regions, settings, disturbances, primitives, the expert's phases)
lives beside this file. Importing this package imports every task module, which registers its env
with ManiSkill and gymnasium, so ``gym.make("tasks:SID-PnPBox-v0")`` works from any process
(ManiSkill's replay tool included).
"""

from __future__ import annotations

import importlib
import pkgutil

from tasks.base import TaskInfo


def _discover() -> dict[str, TaskInfo]:
    """Every module of ``tasks/envs/`` is a task: one without a ``TASK`` is an error, not skipped."""
    from tasks import envs

    found = {}
    for mod in sorted(m.name for m in pkgutil.iter_modules(envs.__path__) if not m.name.startswith("_")):
        task = getattr(importlib.import_module(f"tasks.envs.{mod}"), "TASK", None)
        if not isinstance(task, TaskInfo):
            raise ImportError(f"tasks/envs/{mod}.py defines no TASK = TaskInfo(...); every module there is a task")
        if task.task_id in found:
            raise ImportError(f"task id {task.task_id!r} defined twice (tasks/envs/{mod}.py)")
        found[task.task_id] = task
    return found


TASKS: dict[str, TaskInfo] = _discover()


def get_task(task_id: str) -> TaskInfo:
    try:
        return TASKS[task_id]
    except KeyError:
        raise KeyError(f"unknown task {task_id!r}; choose from {', '.join(TASKS)}") from None
