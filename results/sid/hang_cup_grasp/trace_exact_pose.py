"""scripts/sid_trace.py with the noisy oracle's pose noise set to zero (sigma_t = sigma_r = 0; its
occlusion dropout kept): does the pose noise move the grasp? Same arguments as sid_trace.py."""
import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
sys.path[:0] = [str(ROOT), str(ROOT / "scripts")]

import sid.perception as perception  # noqa: E402

_model = perception.NoisyOracleModel
perception.NoisyOracleModel = lambda *a, **k: dataclasses.replace(_model(*a, **k), sigma_t=0.0, sigma_r=0.0)

import sid_trace  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(sid_trace.main())
