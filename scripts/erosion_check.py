"""How much of each object's wrist segment survives ``sid.perception.erode_segment`` at radius 1 and 2
px, against the same erosion of the projected mask with its holes filled (session 17 check).

    .venv/bin/python scripts/erosion_check.py --env SID-PourWater-v0 [--resets 3]

``erode_segment`` rebuilds the segment's pixel mask by projecting its points; where two points land
on one pixel (the projection does not return every point to its own pixel) the mask has holes, and
an erosion of r px then removes more than a boundary of r px. Prints, per reset and object: points,
distinct pixels, and the surviving fraction by ``erode_segment`` and on the hole-filled mask.
Reads privileged state (the renderer's segmentation) for the printout only.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    import gymnasium as gym
    from scipy import ndimage

    import tasks  # noqa: F401 — registers the envs
    from bench.observations import observe_wrist_cloud
    from sid.perception import _image_size, erode_segment
    from tasks.perception import WRIST, intrinsic

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="SID-PourWater-v0")
    ap.add_argument("--resets", type=int, default=3)
    args = ap.parse_args()
    env = gym.make(args.env, placement="id")
    u = env.unwrapped
    for seed in range(args.resets):
        env.reset(seed=seed)
        for _ in range(5):  # settle at the look pose
            env.step(u.look_action())
        wc = observe_wrist_cloud(env, None)
        K = intrinsic(env, WRIST)
        size = _image_size(K)
        labels = list(wc["labels"])
        for key in u.object_keys:
            pts = wc["points"][wc["label"] == labels.index(key)]
            if not len(pts):
                continue
            z = pts[:, 2]
            ui = np.clip((K[0, 0] * pts[:, 0] / z + K[0, 2]).astype(int), 0, size - 1)
            vi = np.clip((K[1, 1] * pts[:, 1] / z + K[1, 2]).astype(int), 0, size - 1)
            mask = np.zeros((size, size), bool)
            mask[vi, ui] = True
            filled = ndimage.binary_fill_holes(ndimage.binary_closing(mask) | mask)
            row = [f"reset {seed}", key, f"points {len(pts)}", f"pixels {int(mask.sum())}"]
            for r in (1, 2):
                full = ndimage.binary_erosion(filled, structure=np.ones((2 * r + 1, 2 * r + 1), bool))
                row.append(f"r={r}: erode_segment {erode_segment(pts, K, size, r).mean():.3f}, hole-filled {full[vi, ui].mean():.3f}")
            print(" | ".join(row))
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
