"""Method configs are versioned: version 1 hashes as the published records were keyed, a later
version hashes every field, and inference-only fields stay out of the checkpoint key."""

from dataclasses import dataclass, replace

import pytest

from bench.config import config_dict, hp, train_dict
from bench.contract import method_hash
from bench.registry import load_method

# The method hashes of the published records (results/runs/*): a change to a default config that
# moves one of these re-keys published cells and needs a version bump and a changelog line.
PUBLISHED = {"sid-closed": "7681e0e06b9b", "sid-open": "4e64642ed8ab", "sid-closed-icp": "9ce5bc8d037c",
             "sid-closed-noaug": "7e45d788acef", "sid-open-noaug": "886b296842cc", "sid-closed-nofield": "78011c311800",
             "act": "26b282de4a1d", "act-te": "a0d36c622f52", "dp3": "e5448ab7f44e"}


@dataclass(frozen=True)
class Cfg:
    version: int = 1
    lr: float = 1e-3
    shape: tuple[int, ...] = (64, 128)
    steps: int = hp(10, inference=True)
    patience: int = hp(1, inference=True, v1_omit=1)  # added after version-1 records existed
    gain: float = hp(1.0, v1_train_omit=1.0)


def test_version_1_leaves_out_a_later_field_only_at_its_old_behaviour():
    d = config_dict(Cfg())
    assert d == {"lr": 1e-3, "shape": [64, 128], "steps": 10, "gain": 1.0}
    assert config_dict(replace(Cfg(), patience=3))["patience"] == 3  # another value is hashed
    assert "patience" not in train_dict(Cfg()) and "steps" not in train_dict(Cfg())  # inference only
    assert "gain" not in train_dict(Cfg()) and train_dict(replace(Cfg(), gain=0.4))["gain"] == 0.4


def test_a_later_version_hashes_every_field_and_its_version():
    d = config_dict(replace(Cfg(), version=2))
    assert d == {"version": 2, "lr": 1e-3, "shape": [64, 128], "steps": 10, "patience": 1, "gain": 1.0}
    assert train_dict(replace(Cfg(), version=2)) == {"version": 2, "lr": 1e-3, "shape": [64, 128], "gain": 1.0}


def test_a_bad_version_is_refused():
    with pytest.raises(ValueError, match="version"):
        config_dict(replace(Cfg(), version=0))
    with pytest.raises(TypeError, match="immutable"):
        hp([1, 2])


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_the_published_configs_keep_their_hashes(name):
    assert method_hash(load_method(name)) == PUBLISHED[name]
