import numpy as np
import pytest

import tasks
from tasks.regions import LOOK_ROT_MAX, LOOK_SHIFT_MAX, OOD_POS_MARGIN, OOD_YAW_MARGIN, Region, sample_placement


@pytest.mark.parametrize("task", sorted(tasks.TASKS))
def test_regions_are_honest(task):
    """ID ≤ 10 × 10 cm, ±10°; workspace ≥ 40 × 50 cm and ±60°, unless a measured reach limit is
    declared (then still ≥ 30 × 50 cm and ±45°)."""
    spec = tasks.get_task(task).env_cls.placement_spec
    for key, r in spec.regions.items():
        assert r.id_half[0] <= 0.05 + 1e-9 and r.id_half[1] <= 0.05 + 1e-9
        assert r.id_yaw_half <= np.deg2rad(10) + 1e-9
        xmin, xmax, ymin, ymax = r.workspace
        dims = sorted([xmax - xmin, ymax - ymin])
        assert dims[1] >= 0.50 - 1e-9, (key, dims)
        assert dims[0] >= (0.30 if r.reach_limit else 0.40) - 1e-9, (key, dims)
        assert r.ws_yaw_half >= np.deg2rad(45 if r.reach_limit else 60) - 1e-9, key


@pytest.mark.parametrize("task", sorted(tasks.TASKS))
def test_placements_fall_in_their_regions(task):
    """Every object of every sampled placement is where its mode says, with its declared symmetry:
    an object symmetric about z is OOD by ≥ 5 cm in position alone (a yaw changes nothing for it)."""
    cls = tasks.get_task(task).env_cls
    spec, sym = cls.placement_spec, cls.symmetries
    for mode in ("id", "ood", "workspace"):
        rng = np.random.RandomState(7)
        for _ in range(200 if mode == "ood" else 50):
            pl = sample_placement(spec, mode, rng, sym)
            for key, (x, y, yaw) in pl.objects.items():
                r = spec.regions[key]
                assert r.in_workspace(x, y, yaw)
                if mode == "id":
                    assert r.in_id(x, y, yaw)
                if mode == "ood":
                    dpos, dyaw = r.ood_margin(x, y, yaw)
                    if sym.get(key) == "z":
                        assert dpos >= OOD_POS_MARGIN - 1e-9, (key, x, y)
                    else:
                        assert dpos >= OOD_POS_MARGIN - 1e-9 or dyaw >= OOD_YAW_MARGIN - 1e-9
                    assert not r.in_id(x, y, yaw)
            shift, rot = map(np.asarray, pl.look_offset)
            if mode == "id":
                assert not shift.any() and not rot.any()
            else:
                assert np.linalg.norm(shift) <= LOOK_SHIFT_MAX + 1e-9 and np.linalg.norm(rot) <= LOOK_ROT_MAX + 1e-9


def test_a_symmetric_object_is_not_ood_by_yaw_alone():
    r = Region(nominal=(0.0, 0.0), id_half=(0.05, 0.05), workspace=(-0.3, 0.3, -0.3, 0.3))
    assert r.is_ood(0.0, 0.0, np.deg2rad(31)) and not r.is_ood(0.0, 0.0, np.deg2rad(31), symmetric=True)
    assert r.is_ood(0.11, 0.0, 0.0, symmetric=True)
    # without its symmetry, pour_water's cup is sometimes "OOD" while inside its ID box by position
    cls = tasks.get_task("pour_water").env_cls
    cup = cls.placement_spec.regions["cup"]
    rng = np.random.RandomState(0)
    plain = [sample_placement(cls.placement_spec, "ood", rng).objects["cup"] for _ in range(200)]
    assert any(cup.ood_margin(x, y, yaw)[0] < OOD_POS_MARGIN for x, y, yaw in plain)


def test_placement_is_a_function_of_the_seed():
    spec = tasks.get_task("pnp_box").env_cls.placement_spec
    a = sample_placement(spec, "ood", np.random.RandomState(123))
    b = sample_placement(spec, "ood", np.random.RandomState(123))
    c = sample_placement(spec, "ood", np.random.RandomState(124))
    assert a == b and a != c


def test_ood_margin_is_measured_outside_the_id_box():
    r = Region(nominal=(0.0, 0.0), id_half=(0.05, 0.05), workspace=(-0.3, 0.3, -0.3, 0.3))
    assert r.ood_margin(0.0, 0.0, 0.0) == (0.0, 0.0)
    assert np.isclose(r.ood_margin(0.09, 0.0, 0.0)[0], 0.04)
    assert not r.is_ood(0.09, 0.0, 0.0)  # only 4 cm outside
    assert r.is_ood(0.11, 0.0, 0.0)
    assert r.is_ood(0.0, 0.0, np.deg2rad(31))  # 21° outside the ±10° range
    assert not r.is_ood(0.0, 0.0, np.deg2rad(25))


def test_region_rejects_id_outside_workspace():
    with pytest.raises(ValueError):
        Region(nominal=(0.28, 0.0), workspace=(-0.3, 0.3, -0.3, 0.3))


@pytest.mark.parametrize("task", ["pnp_box", "multi_pnp_box"])
def test_box_placements_keep_the_flap_push_within_reach(task):
    """The push path of every sampled box placement stays within FLAP_PUSH_REACH of the arm's base
    axis; the rule refuses a box far out and turned toward +yaw (before the rule: ood trial 16 at base
    seed 1000, whose push ended 9.5 cm beyond reach) and keeps the whole ID region."""
    from tasks.base import ROBOT_BASE
    from tasks.box import FLAP_PUSH_REACH, BoxSpec, flap_reach

    spec = tasks.get_task(task).env_cls.placement_spec
    rule = flap_reach(BoxSpec(), ROBOT_BASE[:2])
    base = np.asarray(ROBOT_BASE[:2])

    def farthest(x, y, yaw):
        c, s = np.cos(yaw), np.sin(yaw)
        return max(np.hypot(*(np.array([x + c * px - s * py, y + s * px + c * py]) - base)) for px, py in rule.path)

    assert not rule({"box": (0.0548, 0.2248, 0.5575)}) and farthest(0.0548, 0.2248, 0.5575) > FLAP_PUSH_REACH + 0.1
    box = spec.regions["box"]
    for dx in (-1, 1):
        for dy in (-1, 1):
            for dyaw in (-1, 1):  # the ID region's corners
                p = (box.nominal[0] + dx * box.id_half[0], box.nominal[1] + dy * box.id_half[1], dyaw * box.id_yaw_half)
                assert rule({"box": p}), p
    for mode in ("ood", "workspace"):
        rng = np.random.RandomState(3)
        for _ in range(100):
            x, y, yaw = sample_placement(spec, mode, rng).objects["box"]
            assert farthest(x, y, yaw) <= FLAP_PUSH_REACH + 1e-9


def test_the_ood_stream_places_symmetric_objects_outside_the_id_box():
    """The episodes themselves (the env's own sampling from the episode seed): pour_water's OOD
    episode 25 at base seed 1000 once put the cup inside the ID box, OOD by yaw alone."""
    from bench.episode import make_env
    from bench.seeding import episode_seed

    env = make_env("pour_water", "ood", "ood")
    try:
        cup = env.unwrapped.placement_spec.regions["cup"]
        for i in (25, 26, 27):
            env.reset(seed=episode_seed("pour_water", "ood", "ood", i, 1000))
            x, y, yaw = env.unwrapped.placement.objects["cup"]
            assert cup.ood_margin(x, y, yaw)[0] >= OOD_POS_MARGIN - 1e-9, (i, x, y)
    finally:
        env.close()
