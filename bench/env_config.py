"""The scene config of a (task, setting, stream): what defines its episodes, hashed into every
record's key (the env hash) and into every demo-set id."""

from __future__ import annotations

from bench.contract import config_hash


def env_config(task: str, setting: str, stream: str, max_steps: int | None = None) -> dict:
    """Everything that defines the episodes of a (task, setting, stream): hashed into every record key."""
    import tasks
    from tasks.settings import get_setting

    info = tasks.get_task(task)
    cls = info.env_cls
    s = get_setting(setting)
    cfg = {
        "env_id": info.env_id, "task": task, "setting": setting, "stream": stream, "placement": s.streams[stream],
        "clutter": s.clutter, "disturbances": [repr(c) for c in cls.disturbance_cases] if s.disturbances else [],
        "max_steps": int(max_steps or cls.max_steps), "placement_spec": repr(cls.placement_spec),
        "look_tcp": list(cls.look_tcp), "stages": [[st.object_key, st.task_key] for st in cls.stages],
    }
    symmetric = sorted(k for k, v in cls.symmetries.items() if v == "z" and k in cls.placement_spec.regions)
    if s.streams[stream] == "ood" and symmetric:  # OOD by position alone for these (tasks/regions.py)
        cfg["ood_symmetric"] = symmetric
    return cfg


def env_hash(task: str, setting: str, stream: str, max_steps: int | None = None) -> str:
    return config_hash(env_config(task, setting, stream, max_steps))
