"""Builders for objects made only of primitives (boxes, cylinders, spheres, capsules).

Every builder records the shapes it adds in a :class:`ShapeSet` (object-local frame), so the same
geometry gives the sim bodies, surface model points (for pose estimation and tests) and footprints.
Objects are built with their origin at the centre of their base, so ``z = 0`` puts them on the table.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sapien

from tasks.geometry import pq_to_matrix, transform_points

# SAPIEN cylinders and capsules lie along their local x axis; this turns x into z.
X_TO_Z = sapien.Pose(q=[np.cos(-np.pi / 4), 0.0, np.sin(-np.pi / 4), 0.0])


@dataclass
class Shape:
    kind: str  # box | cylinder | sphere | capsule
    pose: sapien.Pose
    size: tuple  # box: half extents; cylinder/capsule: (radius, half_length); sphere: (radius,)


@dataclass
class ShapeSet:
    shapes: list[Shape] = field(default_factory=list)

    def surface_points(self, n: int, rng: np.random.RandomState | None = None) -> np.ndarray:
        """≈ n points on the shapes' surfaces, area-weighted, in the object frame."""
        rng = rng or np.random.RandomState(0)
        areas = np.array([_area(s) for s in self.shapes])
        counts = rng.multinomial(n, areas / areas.sum())
        pts = [_sample_surface(s, c, rng) for s, c in zip(self.shapes, counts, strict=True) if c > 0]
        return np.concatenate(pts, 0) if pts else np.zeros((0, 3))

    def footprint_radius(self) -> float:
        pts = self.surface_points(2000)
        return float(np.linalg.norm(pts[:, :2], axis=1).max())

    def height(self) -> float:
        return float(self.surface_points(2000)[:, 2].max())


def add_box(builder, shapes: ShapeSet | None, center, half, color, density: float = 500.0,
            material=None, q=(1.0, 0.0, 0.0, 0.0), collision: bool = True) -> None:
    pose = sapien.Pose(p=list(center), q=list(q))
    if collision:
        builder.add_box_collision(pose=pose, half_size=list(half), density=density, material=material)
    builder.add_box_visual(pose=pose, half_size=list(half), material=sapien.render.RenderMaterial(base_color=list(color)))
    if shapes is not None:
        shapes.shapes.append(Shape("box", pose, tuple(half)))


def add_cylinder_z(builder, shapes: ShapeSet | None, center, radius: float, half_height: float, color,
                   density: float = 500.0, material=None, collision: bool = True) -> None:
    """A solid cylinder standing along z."""
    pose = sapien.Pose(p=list(center)) * X_TO_Z
    if collision:
        builder.add_cylinder_collision(pose=pose, radius=radius, half_length=half_height, density=density, material=material)
    builder.add_cylinder_visual(pose=pose, radius=radius, half_length=half_height,
                                material=sapien.render.RenderMaterial(base_color=list(color)))
    if shapes is not None:
        shapes.shapes.append(Shape("cylinder", pose, (radius, half_height)))


def add_capsule(builder, shapes: ShapeSet | None, pose: sapien.Pose, radius: float, half_length: float, color,
                density: float = 500.0, material=None) -> None:
    """A capsule along the local x axis of ``pose``."""
    builder.add_capsule_collision(pose=pose, radius=radius, half_length=half_length, density=density, material=material)
    builder.add_capsule_visual(pose=pose, radius=radius, half_length=half_length,
                               material=sapien.render.RenderMaterial(base_color=list(color)))
    if shapes is not None:
        shapes.shapes.append(Shape("capsule", pose, (radius, half_length)))


def add_sphere(builder, shapes: ShapeSet | None, center, radius: float, color, density: float = 500.0, material=None) -> None:
    pose = sapien.Pose(p=list(center))
    builder.add_sphere_collision(pose=pose, radius=radius, density=density, material=material)
    builder.add_sphere_visual(pose=pose, radius=radius, material=sapien.render.RenderMaterial(base_color=list(color)))
    if shapes is not None:
        shapes.shapes.append(Shape("sphere", pose, (radius,)))


def add_ring(builder, shapes: ShapeSet | None, r_in: float, r_out: float, z0: float, z1: float, color,
             n: int = 16, density: float = 500.0, material=None, axis_pose: sapien.Pose | None = None) -> None:
    """A hollow cylinder (axis z, from z0 to z1) approximated by n boxes; ``axis_pose`` re-orients it."""
    thick, mid = r_out - r_in, 0.5 * (r_in + r_out)
    half_chord = mid * np.tan(np.pi / n) + 0.5 * thick * np.tan(np.pi / n) + 1e-4
    for i in range(n):
        a = 2 * np.pi * i / n
        local = sapien.Pose(p=[mid * np.cos(a), mid * np.sin(a), 0.5 * (z0 + z1)], q=[np.cos(a / 2), 0, 0, np.sin(a / 2)])
        pose = (axis_pose or sapien.Pose()) * local
        add_box(builder, shapes, pose.p, (0.5 * thick, half_chord, 0.5 * (z1 - z0)), color,
                density=density, material=material, q=pose.q)


def add_open_container(builder, shapes: ShapeSet | None, inner_half_xy, height: float, wall: float, color,
                       density: float = 500.0, material=None, walls: str = "+x-x+y-y") -> None:
    """An open-top box (floor + up to four walls), base at z = 0."""
    hx, hy = inner_half_xy
    add_box(builder, shapes, (0, 0, wall / 2), (hx + wall, hy + wall, wall / 2), color, density, material)
    zc, hz = wall + (height - wall) / 2, (height - wall) / 2
    if "+x" in walls:
        add_box(builder, shapes, (hx + wall / 2, 0, zc), (wall / 2, hy + wall, hz), color, density, material)
    if "-x" in walls:
        add_box(builder, shapes, (-hx - wall / 2, 0, zc), (wall / 2, hy + wall, hz), color, density, material)
    if "+y" in walls:
        add_box(builder, shapes, (0, hy + wall / 2, zc), (hx, wall / 2, hz), color, density, material)
    if "-y" in walls:
        add_box(builder, shapes, (0, -hy - wall / 2, zc), (hx, wall / 2, hz), color, density, material)


def _area(s: Shape) -> float:
    if s.kind == "box":
        a, b, c = (2 * np.asarray(s.size))
        return 2 * (a * b + b * c + a * c)
    if s.kind == "sphere":
        return 4 * np.pi * s.size[0] ** 2
    r, h = s.size
    if s.kind == "cylinder":
        return 2 * np.pi * r * 2 * h + 2 * np.pi * r**2
    return 2 * np.pi * r * 2 * h + 4 * np.pi * r**2


def _sample_surface(s: Shape, n: int, rng: np.random.RandomState) -> np.ndarray:
    if s.kind == "box":
        h = np.asarray(s.size)
        dims = 2 * h
        face_areas = np.array([dims[1] * dims[2], dims[0] * dims[2], dims[0] * dims[1]] * 2)
        faces = rng.choice(6, n, p=face_areas / face_areas.sum())
        p = rng.uniform(-1, 1, (n, 3)) * h
        ax = faces % 3
        p[np.arange(n), ax] = np.where(faces < 3, 1, -1) * h[ax]
    elif s.kind == "sphere":
        v = rng.normal(size=(n, 3))
        p = v / np.linalg.norm(v, axis=1, keepdims=True) * s.size[0]
    else:  # cylinder / capsule along local x
        r, h = s.size
        t = rng.uniform(0, 2 * np.pi, n)
        p = np.stack([rng.uniform(-h, h, n), r * np.cos(t), r * np.sin(t)], 1)
        caps = rng.uniform(size=n) < (r / (r + 2 * h))
        if s.kind == "cylinder":
            rr = r * np.sqrt(rng.uniform(size=n))
            p[caps] = np.stack([np.sign(rng.uniform(-1, 1, n)) * h, rr * np.cos(t), rr * np.sin(t)], 1)[caps]
        else:
            v = rng.normal(size=(n, 3))
            v = v / np.linalg.norm(v, axis=1, keepdims=True) * r
            v[:, 0] += np.sign(v[:, 0]) * h
            p[caps] = v[caps]
    return transform_points(pq_to_matrix(s.pose.p, s.pose.q), p)
