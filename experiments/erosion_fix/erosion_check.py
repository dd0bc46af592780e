"""Does ``sid.perception.erode_segment`` erode a rendered segment by the pixels it says? Against the
renderer's own mask of the segment, eroded by the same radius (it did not before the fix of
``sid.perception.segment_pixels``, README.md here).

    .venv/bin/python experiments/erosion_fix/erosion_check.py --env SID-PourWater-v0 [--resets 3]

Prints, per reset and object: the segment's points, the distinct pixels their projection recovers
(``segment_pixels``) against the renderer's, and per radius r = 1, 2 px the fraction of points that
survive ``erode_segment`` against the fraction on the renderer's mask eroded by r, and the share of
points on which the two agree. Reads privileged state (the renderer's picture) for the printout only;
``tests/test_sid_sim.py`` asserts the agreement on one pour_water view.
"""

from __future__ import annotations

import argparse

import numpy as np


def rendered_segments(env, keys: list[str]) -> tuple[dict, np.ndarray, int]:
    """One wrist capture on the CPU renderer: {key: (points (N, 3) as the wrist cloud has them, their
    pixels' flat indices (N,))}, the camera's K and the image size. The points come from
    :func:`tasks.perception.capture`, the pixels from the same picture."""
    from tasks.perception import WRIST, capture, intrinsic

    u = env.unwrapped
    cap = capture(env, WRIST, rgb=False)
    ps = u.scene.sensors[WRIST].camera._render_cameras[0].get_picture("PositionSegmentation")
    flat = ps.reshape(-1, 4)
    valid = np.flatnonzero(flat[:, 2] < 0)  # the pixels capture() keeps, in its order
    out = {}
    for key in keys:
        ids = u.segmentation_ids(key)
        out[key] = (cap["points"][np.isin(cap["seg"], ids)], valid[np.isin(flat[valid, 3], ids)])
    K = intrinsic(env, WRIST)
    return out, K, int(round(2 * K[0, 2]))  # the wrist image is square, its principal point at the centre


def erosion_agreement(points: np.ndarray, pixels: np.ndarray, K: np.ndarray, size: int, radius: int) -> dict:
    """erode_segment's survivors against the renderer's mask (from ``pixels``) eroded by ``radius``."""
    from scipy import ndimage

    from sid.perception import erode_segment

    truth = np.zeros(size * size, bool)
    truth[pixels] = True
    eroded = ndimage.binary_erosion(truth.reshape(size, size), structure=np.ones((2 * radius + 1,) * 2, bool))
    want = eroded.ravel()[pixels]
    got = erode_segment(points, K, size, radius)
    return {"kept": float(got.mean()), "kept_true": float(want.mean()), "agree": float((got == want).mean())}


def main() -> int:
    from bench.log import quiet_maniskill

    quiet_maniskill()
    import gymnasium as gym

    import tasks  # noqa: F401 — registers the envs
    from sid.perception import segment_pixels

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
        segs, K, size = rendered_segments(env, list(u.object_keys))
        for key, (pts, pix) in segs.items():
            if not len(pts):
                continue
            pu, pv = segment_pixels(pts, K, size)
            row = [f"reset {seed}", key, f"points {len(pts)}", f"pixels recovered {len(np.unique(pv * size + pu))}",
                   f"on their own pixel {np.mean(pv * size + pu == pix):.3f}"]
            for r in (1, 2):
                a = erosion_agreement(pts, pix, K, size, r)
                row.append(f"r={r}: kept {a['kept']:.3f} (renderer {a['kept_true']:.3f}), agree {a['agree']:.3f}")
            print(" | ".join(row))
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
