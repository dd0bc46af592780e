"""Versioned method configs, as lm-evaluation-harness versions its tasks.

A method config is a frozen-or-not dataclass with an integer ``version`` field. Its hashed form
(:func:`config_dict`, what ``Method.config()`` returns and every record's method hash is computed
from) is every field's value, plus ``version`` from version 2 on. A change that alters what a
published config does bumps the default's version and gets a line in docs/changelog.md.

Version 1 is the form the published records were hashed with before versions existed: a few
fields added after those records were made are left out of a version-1 hash while they hold the
value that reproduces the behaviour from before them (declared at the field with
:func:`hp`'s ``v1_omit``), so those records keep their keys. From version 2 on nothing is left out.

Fields can also be declared ``inference=True``: they change how a trained policy is run, not what
is trained, so :func:`train_dict` (the checkpoint key) leaves them out and methods differing only
in them share one checkpoint. ``v1_train_omit`` is the same rule as ``v1_omit`` for the checkpoint
key of a version-1 config.
"""

from __future__ import annotations

import dataclasses
from typing import Any

_UNSET = object()


def hp(default: Any, *, inference: bool = False, v1_omit: Any = _UNSET, v1_train_omit: Any = _UNSET) -> Any:
    """A config field with its default and its role (see the module docstring)."""
    meta: dict[str, Any] = {"inference": inference}
    if v1_omit is not _UNSET:
        meta["v1_omit"] = v1_omit
    if v1_train_omit is not _UNSET:
        meta["v1_train_omit"] = v1_train_omit
    if isinstance(default, list | dict | set):
        raise TypeError("a config default must be immutable (use a tuple)")
    return dataclasses.field(default=default, metadata=meta)


def _jsonable(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def _check_version(cfg: Any) -> int:
    v = getattr(cfg, "version", None)
    if not isinstance(v, int) or v < 1:
        raise ValueError(f"{type(cfg).__name__}.version must be an integer ≥ 1, got {v!r}")
    return v


def config_dict(cfg: Any) -> dict:
    """The config as it is hashed into every record's method hash (see the module docstring)."""
    version = _check_version(cfg)
    out = {}
    for f in dataclasses.fields(cfg):
        if f.name == "version":
            continue
        v = getattr(cfg, f.name)
        if version == 1 and "v1_omit" in f.metadata and v == f.metadata["v1_omit"]:
            continue
        out[f.name] = _jsonable(v)
    if version > 1:
        out["version"] = version
    return out


def train_dict(cfg: Any) -> dict:
    """The part of the config that defines the trained weights (the checkpoint's key)."""
    version = _check_version(cfg)
    out = config_dict(cfg)
    for f in dataclasses.fields(cfg):
        if f.metadata.get("inference"):
            out.pop(f.name, None)
        elif version == 1 and "v1_train_omit" in f.metadata and getattr(cfg, f.name) == f.metadata["v1_train_omit"]:
            out.pop(f.name, None)
    return out
