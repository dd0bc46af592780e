"""Finding methods: by registered name (the ``sid_bench.methods`` entry point group — the project's
own methods register there exactly like a third-party package's), or by a ``module:Class`` /
``path/to/file.py:Class`` spec given on the command line. ``bench`` never imports ``sid/`` or
``baselines/`` by name (docs/design.md §9).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path

from bench.contract import Method

ENTRY_POINT_GROUP = "sid_bench.methods"


@dataclass(frozen=True)
class MethodEntry:
    name: str
    target: str  # module:Class
    source: str  # the distribution that registers it


def registered() -> dict[str, MethodEntry]:
    """Every method registered under the entry point group, by name (first registration wins)."""
    out: dict[str, MethodEntry] = {}
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        dist = ep.dist.name if ep.dist is not None else "?"
        out.setdefault(ep.name, MethodEntry(ep.name, ep.value, dist))
    return out


def _load_target(target: str):
    mod_name, _, attr = target.partition(":")
    if not attr:
        raise KeyError(f"method spec {target!r} must be module:Class or path/to/file.py:Class")
    if mod_name.endswith(".py"):
        path = Path(mod_name).expanduser().resolve()
        if not path.is_file():
            raise KeyError(f"method file {mod_name!r} does not exist")
        name = f"sid_bench_plugin_{path.stem}_{hashlib.sha256(str(path).encode()).hexdigest()[:8]}"
        if name not in sys.modules:
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            try:
                spec.loader.exec_module(module)
            except Exception as e:
                del sys.modules[name]
                raise KeyError(f"method file {mod_name!r} failed to import: {type(e).__name__}: {e}") from None
        module = sys.modules[name]
    else:
        try:
            module = importlib.import_module(mod_name)
        except ImportError as e:
            raise KeyError(f"method module {mod_name!r} cannot be imported: {e}") from None
    try:
        return getattr(module, attr)
    except AttributeError:
        raise KeyError(f"{mod_name!r} has no {attr!r}") from None


def load_method(spec: str) -> Method:
    """A method instance from a registered name or a ``module:Class`` / ``file.py:Class`` spec.
    Raises KeyError with a one-line message when it cannot."""
    reg = registered()
    if spec in reg:
        obj = _load_target(reg[spec].target)
    elif ":" in spec:
        obj = _load_target(spec)
    else:
        raise KeyError(f"unknown method {spec!r}; registered: {', '.join(reg) or '(none: is the project installed?)'}"
                       "; or give module:Class / path/to/file.py:Class")
    method = obj() if isinstance(obj, type) else obj
    missing = [a for a in ("name", "train", "observations") if not hasattr(method, a)]
    if missing or not callable(method.train):
        raise KeyError(f"{spec!r} is not a method (missing {', '.join(missing) or 'a callable train'}; see bench.contract.Method)")
    if not method.name:
        raise KeyError(f"{spec!r} has no name")
    for attr, default in (("demos", None), ("eval_streams", ("workspace",)), ("privileged", False), ("perception", "n/a"),
                          ("description", ""), ("train_group", "")):
        if not hasattr(method, attr):
            setattr(method, attr, default)
    if not hasattr(method, "config"):
        method.config = dict
    if not hasattr(method, "train_config"):
        method.train_config = method.config
    mod_name, _, attr = spec.partition(":")
    if spec not in reg and mod_name.endswith(".py"):
        spec = f"{Path(mod_name).expanduser().resolve()}:{attr}"
    method.spec = spec  # how a worker process loads the same method again
    return method
