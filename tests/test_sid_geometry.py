"""Geometry core of SID's motion field and egocentric augmentation (sid/se3.py, motion_field.py, reproject.py)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sid.motion_field import camera_motion_for, ee_motion_for, field_target, field_targets, sample_domain
from sid.reproject import (
    augment_actions,
    camera_transform_for_ee_perturbation,
    decaying_perturbations,
    outer_perturbations,
    perturbation_magnitude,
    reproject,
)
from sid.se3 import apply_twist, closest_symmetric_rotation, nearest, nearest_batch, normalized_distance, rotation_distance, twist
from tasks.geometry import inv, rotation_angle, so3_exp, transform_points

SP, SR = 0.02, np.deg2rad(10.0)  # σ_p = 2 cm, σ_r = 10°


def pose(R=None, p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = np.eye(3) if R is None else R
    T[:3, 3] = p
    return T


def rand_pose(rng, scale=0.3, max_angle=None):
    if max_angle is None:
        R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    else:
        axis = rng.normal(size=3)
        R = so3_exp(axis / np.linalg.norm(axis) * rng.uniform(0, max_angle))
    return pose(R, rng.normal(scale=scale, size=3))


def rot_z(phi):
    return Rotation.from_euler("z", phi).as_matrix()


# --- distance -------------------------------------------------------------------------------------


def test_distance_zero_on_itself_symmetric_and_scaled():
    rng = np.random.default_rng(0)
    for sym in ("none", "z"):
        for _ in range(20):
            x, y = rand_pose(rng), rand_pose(rng)
            assert normalized_distance(x, x, SP, SR, sym) == pytest.approx(0.0, abs=1e-7)
            assert normalized_distance(x, y, SP, SR, sym) == pytest.approx(normalized_distance(y, x, SP, SR, sym), rel=1e-9)
    # the two terms are normalised by σ_p and σ_r and add in quadrature
    x = pose()
    y = pose(so3_exp([0.0, 2 * SR, 0.0]), (3 * SP, 0.0, 0.0))
    assert normalized_distance(x, y, SP, SR) == pytest.approx(np.hypot(3.0, 2.0), rel=1e-9)


def test_z_symmetry_invariance():
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rand_pose(rng)
        phi = rng.uniform(0.2, np.pi)
        y = pose(x[:3, :3] @ rot_z(phi), x[:3, 3])  # same object, spun about its own axis
        assert normalized_distance(x, y, SP, SR, "z") == pytest.approx(0.0, abs=1e-7)
        assert normalized_distance(x, y, SP, SR, "none") == pytest.approx(phi / SR, rel=1e-7)
        other = rand_pose(rng)
        # invariance holds for any pair, and the symmetric distance never exceeds the plain one
        assert normalized_distance(other, y, SP, SR, "z") == pytest.approx(normalized_distance(other, x, SP, SR, "z"), rel=1e-9)
        assert rotation_distance(other[:3, :3], x[:3, :3], "z") <= rotation_distance(other[:3, :3], x[:3, :3]) + 1e-12


def test_rotation_distance_is_the_geodesic_angle():
    A = Rotation.random(200, random_state=20).as_matrix()
    B = Rotation.random(200, random_state=21).as_matrix()
    # include the ill-conditioned ends: tiny angles and angles at or near π
    small = np.array([[1e-9, 0, 0], [0, 1e-7, 0], [0, 0, np.pi - 1e-7], [np.pi, 0, 0], [0, 3.1, 0]])
    B[:5] = A[:5] @ Rotation.from_rotvec(small).as_matrix()
    expected = [rotation_angle(a.T @ b) for a, b in zip(A, B, strict=True)]
    assert np.allclose(rotation_distance(A, B), expected, rtol=1e-9, atol=1e-12)
    assert np.allclose(rotation_distance(A[:5], B[:5]), np.linalg.norm(small, axis=1), rtol=1e-6, atol=1e-15)


def test_unknown_symmetry_is_rejected():
    with pytest.raises(ValueError):
        normalized_distance(pose(), pose(), SP, SR, "xyz")


# --- twist ----------------------------------------------------------------------------------------


def test_twist_full_step_reaches_target():
    rng = np.random.default_rng(2)
    for _ in range(30):
        x, x_star = rand_pose(rng), rand_pose(rng)
        assert np.allclose(apply_twist(x, twist(x, x_star), 1.0), x_star, atol=1e-9)
        # symmetric: reaches the closest equivalent of x*, which is x* up to a spin about its z axis
        x_z = apply_twist(x, twist(x, x_star, "z"), 1.0)
        assert np.allclose(x_z[:3, 3], x_star[:3, 3], atol=1e-12)
        assert np.allclose(x_z[:3, 2], x_star[:3, 2], atol=1e-9)
        spin = x_star[:3, :3].T @ x_z[:3, :3]
        assert np.allclose(spin[:, 2], [0, 0, 1], atol=1e-9)


def test_twist_rotation_is_camera_frame_log():
    rng = np.random.default_rng(3)
    x, x_star = rand_pose(rng), rand_pose(rng)
    w = twist(x, x_star)[3:]
    assert np.allclose(so3_exp(w), x_star[:3, :3] @ x[:3, :3].T, atol=1e-9)
    assert np.linalg.norm(w) == pytest.approx(rotation_angle(x[:3, :3].T @ x_star[:3, :3]), abs=1e-9)


def test_symmetric_twist_uses_closest_equivalent():
    rng = np.random.default_rng(4)
    for _ in range(10):
        x, x_star = rand_pose(rng), rand_pose(rng)
        w = twist(x, x_star, "z")[3:]
        assert np.linalg.norm(w) == pytest.approx(rotation_distance(x[:3, :3], x_star[:3, :3], "z"), abs=1e-9)
        # no spin of x* about its axis is closer than the one chosen
        spun = [rotation_angle(x_star[:3, :3] @ rot_z(phi) @ x[:3, :3].T) for phi in np.linspace(-np.pi, np.pi, 721)]
        assert np.linalg.norm(w) <= min(spun) + 1e-9
        R_eq = closest_symmetric_rotation(x[:3, :3], x_star[:3, :3], "z")
        assert np.allclose(so3_exp(w) @ x[:3, :3], R_eq, atol=1e-9)


def test_symmetric_twist_antiparallel_axes():
    x = pose(rot_z(0.3), (0.1, 0.0, 0.4))
    x_star = pose(x[:3, :3] @ Rotation.from_euler("x", np.pi).as_matrix(), (0.0, 0.0, 0.3))  # upside down
    w = twist(x, x_star, "z")[3:]
    assert np.linalg.norm(w) == pytest.approx(np.pi, abs=1e-9)
    assert np.allclose(apply_twist(x, twist(x, x_star, "z"))[:3, 2], x_star[:3, 2], atol=1e-9)


def test_exp_log_round_trip():
    rng = np.random.default_rng(5)
    for _ in range(30):
        x = rand_pose(rng)
        axis = rng.normal(size=3)
        delta = np.concatenate([rng.normal(scale=0.1, size=3), axis / np.linalg.norm(axis) * rng.uniform(0, 3.0)])
        assert np.allclose(twist(x, apply_twist(x, delta, 1.0)), delta, atol=1e-9)
        # α splits a step: two half steps equal one full step
        assert np.allclose(apply_twist(apply_twist(x, delta, 0.5), delta, 0.5), apply_twist(x, delta, 1.0), atol=1e-9)


def test_batched_twist_and_distance_match_loops():
    rng = np.random.default_rng(6)
    X, Y = np.stack([rand_pose(rng) for _ in range(7)]), np.stack([rand_pose(rng) for _ in range(7)])
    for sym in ("none", "z"):
        assert np.allclose(twist(X, Y, sym), [twist(x, y, sym) for x, y in zip(X, Y, strict=True)])
        assert np.allclose(
            normalized_distance(X, Y, SP, SR, sym), [normalized_distance(x, y, SP, SR, sym) for x, y in zip(X, Y, strict=True)]
        )


# --- nearest and the field target -----------------------------------------------------------------


def demo_states(rng, n=25):
    """An approach-like line of demo states: the camera closes in on the object while turning."""
    s = np.linspace(0, 1, n)
    R0 = Rotation.from_euler("xyz", [0.3, -0.2, 0.5]).as_matrix()
    return np.stack([pose(so3_exp([0.0, 0.4 * t, 0.2 * t]) @ R0, (0.05 * t, -0.02, 0.45 - 0.25 * t)) for t in s])


def test_nearest_matches_brute_force():
    rng = np.random.default_rng(7)
    X_demo = demo_states(rng)
    X = np.stack([rand_pose(rng, scale=0.1, max_angle=1.0) for _ in range(40)])
    for sym in ("none", "z"):
        idx, dist = nearest_batch(X, X_demo, SP, SR, sym)
        for x, i, d in zip(X, idx, dist, strict=True):
            ds = [normalized_distance(x, y, SP, SR, sym) for y in X_demo]
            assert i == int(np.argmin(ds)) and d == pytest.approx(min(ds), rel=1e-9)
        j, d0 = nearest(X_demo[11], X_demo, SP, SR, sym)
        assert j == 11 and d0 == pytest.approx(0.0, abs=1e-7)


def test_field_target_vanishes_on_demo_states():
    X_demo = demo_states(np.random.default_rng(8))
    for sym in ("none", "z"):
        V = field_targets(X_demo, X_demo, SP, SR, eta_gain=0.5, eta_max=2.0, symmetry=sym)
        assert np.abs(V).max() < 1e-9


def test_field_target_points_to_nearest_and_is_capped():
    rng = np.random.default_rng(9)
    X_demo = demo_states(rng)
    scale = np.array([SP] * 3 + [SR] * 3)
    gain, cap = 0.5, 1.5
    for sym in ("none", "z"):
        for _ in range(30):
            x = rand_pose(rng, scale=0.1, max_angle=1.0)
            j, d = nearest(x, X_demo, SP, SR, sym)
            v = field_target(x, X_demo, SP, SR, gain, cap, sym)
            # direction: the σ-normalised twist to the nearest demo state; magnitude: η(d) = min(gain·d, cap)
            u = twist(x, X_demo[j], sym) / scale
            assert np.linalg.norm(v / scale) == pytest.approx(min(gain * d, cap), rel=1e-9)
            assert np.allclose(v / scale / np.linalg.norm(v / scale), u / np.linalg.norm(u), atol=1e-9)
            # a small step along it decreases the distance to the demo set
            d_after = nearest(apply_twist(x, v, 0.05), X_demo, SP, SR, sym)[1]
            assert d_after < d
            # and the distance to x* shrinks by exactly 1 − α·η(d)/d (straight line + geodesic)
            alpha = 0.8
            d_star = normalized_distance(apply_twist(x, v, alpha), X_demo[j], SP, SR, sym)
            assert d_star == pytest.approx((1 - alpha * min(gain * d, cap) / d) * d, rel=1e-7, abs=1e-9)


def test_field_target_uncapped_unit_gain_is_the_full_twist():
    rng = np.random.default_rng(10)
    X_demo = demo_states(rng)
    x = rand_pose(rng, scale=0.1, max_angle=1.0)
    j, _ = nearest(x, X_demo, SP, SR)
    assert np.allclose(field_target(x, X_demo, SP, SR, 1.0, np.inf), twist(x, X_demo[j]), atol=1e-12)


def test_sliding_converges_monotonically():
    rng = np.random.default_rng(11)
    X_demo = demo_states(rng)
    for sym in ("none", "z"):
        x = rand_pose(rng, scale=0.1, max_angle=1.2)
        ds = [nearest(x, X_demo, SP, SR, sym)[1]]
        for _ in range(60):
            x = apply_twist(x, field_target(x, X_demo, SP, SR, 1.0, 1.0, sym), 0.5)
            ds.append(nearest(x, X_demo, SP, SR, sym)[1])
        assert all(b <= a + 1e-12 for a, b in zip(ds, ds[1:], strict=False))
        assert ds[-1] < 1e-3 < ds[0]


# --- executing a field step -----------------------------------------------------------------------


def hand_eye():
    """A non-trivial T^{ee}_c: camera behind and above the TCP, tilted and rolled."""
    return pose(Rotation.from_euler("xyz", [0.2, -0.15, 1.4]).as_matrix(), (0.01, 0.06, -0.07))


def test_ideal_field_step_moves_the_object_to_x_next():
    rng = np.random.default_rng(12)
    T_ee_c = hand_eye()
    X_demo = demo_states(rng)
    for _ in range(20):
        T_w_ee = rand_pose(rng, scale=0.5)
        T_w_c = T_w_ee @ T_ee_c
        x = rand_pose(rng, scale=0.1, max_angle=1.0)
        T_w_obj = T_w_c @ x  # the object is static in the world
        x_next = apply_twist(x, field_target(x, X_demo, SP, SR, 0.5, 2.0), 0.7)
        T_ee_eeprime = ee_motion_for(camera_motion_for(x, x_next), T_ee_c)
        T_w_cprime = T_w_ee @ T_ee_eeprime @ T_ee_c  # the camera rides on the moved EE
        assert np.allclose(inv(T_w_cprime) @ T_w_obj, x_next, atol=1e-9)


# --- domain sampling ------------------------------------------------------------------------------


def test_sample_domain_bounds_and_seeding():
    lo, hi = np.array([-0.1, -0.1, 0.3]), np.array([0.1, 0.05, 0.6])
    R_c = Rotation.from_euler("xyz", [0.4, 0.1, -0.3]).as_matrix()
    kw = dict(pos_low=lo, pos_high=hi, rot_axes=[[0, 0, 1]], rot_low=[-0.5], rot_high=[0.8], R_center=R_c)
    X = sample_domain(500, np.random.default_rng(13), **kw)
    assert np.array_equal(X, sample_domain(500, np.random.default_rng(13), **kw))  # seeded, no global RNG
    assert np.all(X[:, :3, 3] >= lo) and np.all(X[:, :3, 3] <= hi)
    assert np.allclose(X[:, 3], [0, 0, 0, 1])
    for T in X[:50]:
        w = Rotation.from_matrix(T[:3, :3] @ R_c.T).as_rotvec()  # camera-frame axes: R = Exp(θ e_z) R_c
        assert np.allclose(w[:2], 0, atol=1e-9) and -0.5 - 1e-9 <= w[2] <= 0.8 + 1e-9
    Xo = sample_domain(50, np.random.default_rng(14), **kw, axes_frame="object")
    for T in Xo:
        w = Rotation.from_matrix(R_c.T @ T[:3, :3]).as_rotvec()  # object-frame axes: R = R_c Exp(θ e_z)
        assert np.allclose(w[:2], 0, atol=1e-9)
    # two axes, camera frame: R = Exp(θ1 a1) Exp(θ2 a2) R_c, reproduced from the same draws
    X2 = sample_domain(5, np.random.default_rng(15), lo, hi, [[1, 0, 0], [0, 1, 0]], [-0.3, -0.3], [0.3, 0.3])
    g = np.random.default_rng(15)
    g.uniform(lo, hi, size=(5, 3))
    t1, t2 = g.uniform(-0.3, 0.3, size=(5, 1)), g.uniform(-0.3, 0.3, size=(5, 1))
    for k in range(5):
        assert np.allclose(X2[k, :3, :3], so3_exp([t1[k, 0], 0, 0]) @ so3_exp([0, t2[k, 0], 0]), atol=1e-12)


# --- reprojection ---------------------------------------------------------------------------------

W = H = 256
K = np.array([[128.0, 0.0, 128.0], [0.0, 128.0, 128.0], [0.0, 0.0, 1.0]])  # fov 90°, SAPIEN-style c = W/2
NEAR, FAR = 0.01, 2.0
OBJ, GRIP, HELD = 7, 1, 9


def in_image(P):
    """The frustum test written out from K's entries (independent of sid.reproject)."""
    z = P[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = 128.0 * P[:, 0] / z + 128.0, 128.0 * P[:, 1] / z + 128.0
    return (z >= NEAR) & (z <= FAR) & (u >= 0) & (u < W) & (v >= 0) & (v < H)


def test_reprojection_matches_rendering_from_the_perturbed_camera():
    rng = np.random.default_rng(16)
    T_ee_c = hand_eye()
    T_w_ee = rand_pose(rng, scale=0.5)
    T_w_c = T_w_ee @ T_ee_c
    # a static object filling most of the view, and gripper / held-object points fixed to the hand
    obj_c = np.column_stack([rng.uniform(-0.3, 0.3, 400), rng.uniform(-0.3, 0.3, 400), rng.uniform(0.35, 0.5, 400)])
    obj_w = transform_points(T_w_c, obj_c)
    grip_c = np.column_stack([rng.uniform(-0.05, 0.05, 60), rng.uniform(0.05, 0.1, 60), rng.uniform(0.05, 0.1, 60)])
    held_c = grip_c[:20] + [0.0, 0.0, 0.05]
    points = np.concatenate([obj_c, grip_c, held_c])
    labels = np.concatenate([np.full(400, OBJ), np.full(60, GRIP), np.full(20, HELD)])

    T_ee_eeaug = pose(so3_exp([0.1, -0.25, 0.15]), (0.04, -0.03, 0.02))
    T_caug_c = camera_transform_for_ee_perturbation(T_ee_c, T_ee_eeaug)
    new, new_labels, keep = reproject(points, labels, [OBJ], T_caug_c, K, W, H, NEAR, FAR)

    # ground truth: the perturbed camera rides on the perturbed EE and looks at the same world points
    T_w_caug = T_w_ee @ T_ee_eeaug @ T_ee_c
    obj_direct = transform_points(inv(T_w_caug), obj_w)
    visible = in_image(obj_direct)
    assert 0 < visible.sum() < 400  # the perturbation pushes part of the object out of view
    assert np.array_equal(keep[:400], visible) and keep[400:].all()
    assert np.allclose(new[new_labels == OBJ], obj_direct[visible], atol=1e-12)
    assert np.array_equal(new[new_labels == GRIP], grip_c) and np.array_equal(new[new_labels == HELD], held_c)
    assert np.array_equal(new_labels, labels[keep])
    # a boolean mask is the same selection
    new_m, labels_m, keep_m = reproject(points, labels, labels == OBJ, T_caug_c, K, W, H, NEAR, FAR)
    assert np.array_equal(new_m, new) and np.array_equal(labels_m, new_labels) and np.array_equal(keep_m, keep)


def test_reprojection_identity_perturbation_and_depth_culling():
    P = np.array([[0.0, 0.0, 0.5], [0.1, 0.0, 0.3], [0.0, 0.0, 2.5], [0.6, 0.0, 0.5], [0.0, 0.0, -0.5]])
    lab = np.array([OBJ] * 5)
    new, _, keep = reproject(P, lab, [OBJ], np.eye(4), K, W, H, NEAR, FAR)
    assert keep.tolist() == [True, True, False, False, False]  # beyond far, outside the image, behind
    assert np.array_equal(new, P[:2])
    # an identity EE perturbation leaves the camera where it is
    assert np.allclose(camera_transform_for_ee_perturbation(hand_eye(), np.eye(4)), np.eye(4), atol=1e-12)


# --- augmented actions ----------------------------------------------------------------------------


def test_augmented_actions_reproduce_augmented_poses():
    rng = np.random.default_rng(17)
    n = 12
    # a smooth EE trajectory and its relative actions a_t = T^{ee_t}_{ee_{t+1}}
    E = np.stack([pose(so3_exp([0.05 * t, 0.02 * t, -0.03 * t]), (0.3 + 0.01 * t, 0.02 * t, 0.4 - 0.015 * t)) for t in range(n + 1)])
    a = inv(E[:-1]) @ E[1:]
    P = np.stack([rand_pose(rng, scale=0.03, max_angle=0.3) for _ in range(n + 1)])
    a_aug = augment_actions(a, P)
    E_aug = E @ P  # T^w_{ee_aug}(t) = T^w_ee(t) T^{ee_t}_{ee_aug,t}
    assert np.allclose(E_aug[:-1] @ a_aug, E_aug[1:], atol=1e-12)
    # with one perturbation per action, the last frame's is held over the last step
    a_aug_n = augment_actions(a, P[:-1])
    assert np.allclose(a_aug_n[:-1], a_aug[:-1], atol=1e-12)
    assert np.allclose(a_aug_n[-1], inv(P[n - 1]) @ a[-1] @ P[n - 1], atol=1e-12)
    # a decaying schedule ends at the identity: the last action is unchanged and the trajectory rejoins the demo
    D = decaying_perturbations(n, 0.05, 0.3, rng)
    a_dec = augment_actions(a, D)
    assert np.allclose(a_dec[-1], a[-1], atol=1e-12)
    assert np.allclose((E[0] @ D[0]) @ np.linalg.multi_dot(list(a_dec)), E[n], atol=1e-9)


# --- perturbation ranges --------------------------------------------------------------------------


@pytest.mark.parametrize("schedule", ["cosine", "linear"])
def test_decaying_perturbations(schedule):
    rng = np.random.default_rng(18)
    max_t, max_r = 0.05, np.deg2rad(20)
    for _ in range(20):
        D = decaying_perturbations(15, max_t, max_r, rng, schedule)
        assert D.shape == (15, 4, 4)
        assert np.allclose(D[-1], np.eye(4), atol=1e-12)  # identity at the segment end
        m = np.array([perturbation_magnitude(T, max_t, max_r) for T in D])
        assert m[0] <= 1 + 1e-9 and m[0] > 0  # starts inside the ID range
        assert np.all(np.diff(m) <= 1e-12)  # shrinks monotonically
        # smooth: consecutive frames differ by at most the schedule's slope times the initial size
        steps = np.array([perturbation_magnitude(inv(A) @ B, max_t, max_r) for A, B in zip(D, D[1:], strict=False)])
        assert steps.max() <= m[0] * (np.pi / 2 if schedule == "cosine" else 1.0) / 14 * 1.05 + 1e-9
    assert np.allclose(decaying_perturbations(1, max_t, max_r, rng), np.eye(4))


def test_outer_range_is_disjoint_from_id_range():
    rng = np.random.default_rng(19)
    max_t, max_r = 0.05, np.deg2rad(20)
    O = outer_perturbations(2000, max_t, max_r, rng, outer=(1.2, 3.0))
    m = np.array([perturbation_magnitude(T, max_t, max_r) for T in O])
    assert m.min() >= 1.2 - 1e-9 and m.max() <= 3.0 + 1e-9  # never inside the ID range m ≤ 1
    # both kinds of excursion occur: translation-dominated and rotation-dominated samples
    trans = np.linalg.norm(O[:, :3, 3], axis=1) / max_t
    assert (trans >= 1.2 - 1e-9).any() and (trans < 1.0).any()
    ID = [decaying_perturbations(2, max_t, max_r, rng)[0] for _ in range(500)]
    assert max(perturbation_magnitude(T, max_t, max_r) for T in ID) <= 1 + 1e-9
    with pytest.raises(ValueError):
        outer_perturbations(5, max_t, max_r, rng, outer=(0.8, 2.0))  # overlaps the ID range
    with pytest.raises(ValueError):
        outer_perturbations(5, max_t, 1.5, rng, outer=(1.5, 3.0))  # would wrap past π
