"""The object models a pose estimator is given (FoundationPose gets a CAD mesh; docs/design.md §7).

``object_model(env, key)`` samples the surfaces of all the bodies of an object key (``object_parts``:
e.g. the box's body *and* its flap) in the frame of the key's main body, articulated parts at their
current joint pose. ``model_points`` of the task (the main body's recorded shapes) alone would leave
the flap out: a closed box seen from above shows mostly its flap, and a registration against the
body alone fits the body's floor to the lid. The extra parts' geometry is read from their collision
shapes, which in this project are all primitives (``tasks.primitives`` builds both from one list).

These are the reads of the simulator a non-privileged method may make, through
:meth:`bench.contract.EpisodeContext.object_model` and ``EpisodeContext.lookalike_of``: geometry,
never a pose.
"""

from __future__ import annotations

import numpy as np

from tasks.geometry import matrix_to_pose, pose_to_matrix
from tasks.primitives import Shape, ShapeSet

_KINDS = {"PhysxCollisionShapeBox": "box", "PhysxCollisionShapeCylinder": "cylinder",
          "PhysxCollisionShapeCapsule": "capsule", "PhysxCollisionShapeSphere": "sphere"}


def _size(kind: str, s) -> tuple:
    if kind == "box":
        return tuple(float(v) for v in s.half_size)
    if kind == "sphere":
        return (float(s.radius),)
    return float(s.radius), float(s.half_length)


def collision_shapes(body, T_frame_body: np.ndarray) -> list[Shape]:
    """A body's primitive collision shapes as :class:`Shape` s in another frame (T_frame_body: 4×4)."""
    out = []
    for s in body._objs[0].get_collision_shapes():
        kind = _KINDS.get(type(s).__name__)
        if kind is None:
            raise TypeError(f"{body.name}: collision shape {type(s).__name__} has no surface sampler (primitives only)")
        lp = s.get_local_pose()
        out.append(Shape(kind, matrix_to_pose(T_frame_body @ pose_to_matrix(lp)), _size(kind, s)))
    return out


def object_model(env, key: str, n: int = 4096) -> np.ndarray:
    """(n', 3) float32 surface points of ``key``'s bodies in its main body's frame (area-weighted,
    deterministic: the same state gives the same points)."""
    u = getattr(env, "unwrapped", env)
    if key not in u.object_shapes:
        raise KeyError(f"no object model for {key!r}; the task has {', '.join(sorted(u.object_shapes))}")
    main = u.objects[key]
    shapes = list(u.object_shapes[key].shapes)
    extra = [b for b in u.object_parts.get(key, []) if b is not main]
    if extra:
        T_inv = np.linalg.inv(pose_to_matrix(main.pose))
        for b in extra:
            shapes += collision_shapes(b, T_inv @ pose_to_matrix(b.pose))
    return ShapeSet(shapes).surface_points(n).astype(np.float32)


def lookalike_targets(env) -> list[str | None]:
    """Per active distractor of the episode (the order of ``distractor_label``): the object key whose
    look-alike it is, or None. A task declares its look-alikes by shape only
    (``clutter_lookalikes``, the first pool entries); each goes to the object whose extents (sorted)
    are nearest in log ratio — pnp_box's cube to ``object``, not the box; open_drawer's bar to the
    drawer, not the cabinet. Scene geometry, as the renderer's segments are: a perception
    simulator's input, not something a policy reads."""
    u = getattr(env, "unwrapped", env)
    if env is None or not getattr(u, "clutter", False):
        return []
    n_look = len(u.clutter_lookalikes())
    ext = {k: np.sort(np.ptp(s.surface_points(2000), 0)) for k, s in u.object_shapes.items()}

    def nearest(pool: int) -> str:
        e = np.sort(np.ptp(u.distractor_shapes[pool].surface_points(2000), 0))
        return min(ext, key=lambda k: float(np.abs(np.log(np.maximum(e, 1e-4) / np.maximum(ext[k], 1e-4))).max()))

    return [nearest(i) if i < n_look else None for i in u.active_distractors]
