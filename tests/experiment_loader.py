"""Import a script of experiments/<name>/ (a folder, not a package) by its path, for the tests of its pure functions."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def load_experiment(name: str, script: str | None = None) -> ModuleType:
    """experiments/<name>/<script or name>.py, executed once as module ``<name>_<script>``."""
    path = EXPERIMENTS / name / f"{script or name}.py"
    spec = importlib.util.spec_from_file_location(f"{name}_{script or name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
