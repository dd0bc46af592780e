"""Observations a method can ask for: what they hold and in which frame."""

import numpy as np
import pytest

from bench.episode import make_env
from bench.observations import GLOBAL_CROP, make_observer
from tasks.geometry import inv
from tasks.perception import WRIST, extrinsic_cv


@pytest.fixture(scope="module")
def env():
    e = make_env("pnp_box", "id")
    raw, _ = e.reset(seed=3)
    yield e, raw
    e.close()


def test_wrist_cloud_is_labelled_and_in_the_camera_frame(env):
    e, raw = env
    obs = make_observer(["wrist_cloud", "proprio"])(e, raw)
    wc = obs["wrist_cloud"]
    assert wc["labels"] == [*e.unwrapped.object_keys, "gripper"]
    assert len(wc["points"]) == len(wc["label"]) == len(wc["rgb"]) > 0
    seen = {wc["labels"][i] for i in np.unique(wc["label"])}
    assert {"box", "object", "gripper"} <= seen  # the look pose sees both objects and the fingers
    assert np.all(wc["points"][:, 2] > 0)  # OpenCV frame: in front of the camera
    # the box's points, mapped to the world, lie around the box's pose
    T_w_c = inv(extrinsic_cv(e, WRIST))
    box = wc["points"][wc["label"] == wc["labels"].index("box")]
    box_w = box @ T_w_c[:3, :3].T + T_w_c[:3, 3]
    assert np.linalg.norm(box_w[:, :2].mean(0) - e.unwrapped.object_pose("box")[:2, 3]) < 0.12
    assert wc["grasped"] is None
    # the hand-eye transform: camera pose = TCP pose · T^{ee}_c
    u = e.unwrapped
    np.testing.assert_allclose(u.tcp_pose() @ wc["T_ee_c"], T_w_c, atol=1e-4)
    p = obs["proprio"]
    np.testing.assert_allclose(u.base_pose() @ p["ee_pose"], u.tcp_pose(), atol=1e-5)
    assert 0.0 < p["gripper_width"] < 0.09


def test_global_cloud_is_cropped_to_the_workspace(env):
    e, raw = env
    obs = make_observer(["global_cloud", "global_rgb"])(e, raw)
    pts = obs["global_cloud"]["points"]
    assert len(pts) > 100
    for axis, (lo, hi) in enumerate(GLOBAL_CROP):
        assert pts[:, axis].min() >= lo and pts[:, axis].max() <= hi
    assert obs["global_rgb"].shape[-1] == 3


def test_unknown_observation_is_refused():
    with pytest.raises(KeyError, match="unknown observation"):
        make_observer(["x_ray"])


def test_label_segments_matches_a_membership_pass_per_group():
    from bench.observations import label_segments

    rng = np.random.default_rng(0)
    seg = rng.integers(0, 40, 5000)
    groups = [[3, 4], [7], [10, 11, 12], [45]]  # an id beyond every pixel's is fine
    ref = np.full(len(seg), -1)
    for i, g in enumerate(groups):
        ref[np.isin(seg, g)] = i
    assert np.array_equal(label_segments(seg, groups), ref)
    assert (label_segments(seg, []) == -1).all()


def test_capture_points_convert_gl_millimetres_to_opencv_metres():
    from tasks.perception import _mm_to_cv_m

    sel = np.array([[1000, 2000, -500, 9], [-3, 0, -1, 1]], np.int16)
    assert np.allclose(_mm_to_cv_m(sel), [[1.0, -2.0, 0.5], [-0.003, 0.0, 0.001]])


def test_downsample_is_the_rounded_block_mean():
    from bench.observations import downsample

    img = np.random.default_rng(0).integers(0, 256, (384, 384, 3), dtype=np.uint8)
    ref = np.round(img.reshape(128, 3, 128, 3, 3).astype(np.float64).mean(axis=(1, 3)))
    assert np.array_equal(downsample(img, 128), ref.astype(np.uint8))
    flat = np.full((6, 6, 3), 7, np.uint8)
    assert np.array_equal(downsample(flat, 2), np.full((2, 2, 3), 7, np.uint8))
    with pytest.raises(ValueError):
        downsample(img, 100)
