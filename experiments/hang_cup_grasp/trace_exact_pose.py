"""experiments/sid_trace/sid_trace.py with the noisy oracle's pose noise set to zero (sigma_t = sigma_r = 0;
its occlusion dropout kept): does the pose noise move the grasp? Same arguments as sid_trace.py.

    .venv/bin/python experiments/hang_cup_grasp/trace_exact_pose.py --task hang_cup --setting ood --index 3 --seed 0
"""
import dataclasses
import importlib.util
from pathlib import Path

import sid.perception as perception

SID_TRACE = Path(__file__).resolve().parents[1] / "sid_trace" / "sid_trace.py"


def load_sid_trace():
    """experiments/sid_trace/sid_trace.py as a module (a file, not a package: loaded by its path)."""
    spec = importlib.util.spec_from_file_location("sid_trace", SID_TRACE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


if __name__ == "__main__":
    model = perception.NoisyOracleModel
    perception.NoisyOracleModel = lambda *a, **k: dataclasses.replace(model(*a, **k), sigma_t=0.0, sigma_r=0.0)
    raise SystemExit(load_sid_trace().main())
