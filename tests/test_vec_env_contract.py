"""``BatchedVecEnv`` keeps SB3's ``VecEnv`` contract: ``set_attr`` reaches what the batch reads or refuses,
indices are checked the same by every method, and ``seed`` refuses what ``reset`` would refuse."""

import numpy as np
import pytest
from conftest import SPREAD

from sb3_maddpg.common.vec_env import BatchedVecEnv, make_vec_env


@pytest.fixture
def venv() -> BatchedVecEnv:
    venv = make_vec_env(SPREAD, n_envs=3, seed=0)
    assert isinstance(venv, BatchedVecEnv)
    return venv


def test_set_attr_changes_what_the_batch_steps_with(venv):
    venv.set_attr("max_cycles", 5)
    assert venv.get_attr("max_cycles") == [5, 5, 5]
    venv.reset()
    for _ in range(5):
        _, _, dones, _ = venv.step(np.zeros((3, *venv.action_space.shape), dtype=np.float32))
    assert dones.all()  # the episodes end after 5 steps, not the default 25


def test_set_attr_refuses_what_it_cannot_reach(venv):
    with pytest.raises(AttributeError, match="has no attribute 'no_such_option'"):
        venv.set_attr("no_such_option", 1)
    with pytest.raises(ValueError, match="holds one 'max_cycles' for all its 3 worlds"):
        venv.set_attr("max_cycles", 5, indices=[1])
    assert venv.get_attr("max_cycles") == [25, 25, 25]


@pytest.mark.parametrize("indices", [[3], [-1], 7, [0, 1.5], [True]])
def test_every_method_refuses_an_index_that_names_no_world(venv, indices):
    for call in (
        lambda: venv.get_attr("max_cycles", indices=indices),
        lambda: venv.set_attr("max_cycles", 5, indices=indices),
        lambda: venv.env_method("state", indices=indices),
        lambda: venv.env_is_wrapped(object, indices=indices),
    ):
        with pytest.raises(IndexError, match="name no world of this BatchedVecEnv, whose worlds are 0 to 2"):
            call()


@pytest.mark.parametrize("seed", [-1, 1.5, "0", True])
def test_seed_refuses_what_reset_would_refuse(venv, seed):
    with pytest.raises(ValueError, match=f"seed={seed!r} is not valid"):
        venv.seed(seed)
    venv.reset()  # nothing was kept
    venv.seed(2**40)
    venv.reset()
