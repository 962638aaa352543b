"""The environment used wrongly: calls before ``reset``, bad seeds, non-numeric and extreme
actions. Each ends with an error that says what was wrong, never a silent result."""

import warnings

import gymnasium
import numpy as np
import pytest

import recursive_crowd_env
from recursive_crowd_env import constants as C
from recursive_crowd_env.crowd_env import ResetNeeded


def make(**kw):
    return recursive_crowd_env.parallel_env(scenario="head_on", **kw)


def test_calls_before_reset_raise_reset_needed():
    env = make(render_mode="rgb_array")
    zero = {a: np.zeros(3, np.float32) for a in env.possible_agents}
    for call in (env.render, env.state, lambda: env.step(zero), lambda: env.step({})):
        # The types Gymnasium's and PettingZoo's order-enforcing wrappers raise, so code written
        # for either catches it.
        with pytest.raises(ResetNeeded, match=r"reset\(\) needs to be called before") as info:
            call()
        assert isinstance(info.value, gymnasium.error.ResetNeeded)
        assert isinstance(info.value, AssertionError)
    env.reset(seed=0)
    assert env.render().ndim == 3 and env.state().shape == (16,)
    env.step(zero)


def test_render_without_a_render_mode_still_only_warns():
    env = make()
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


@pytest.mark.parametrize("seed", [1.5, "1", True, -1, [1, 2], np.float64(3.0)])
def test_a_bad_seed_is_a_value_error_naming_it(seed):
    with pytest.raises(ValueError, match="seed") as info:
        make().reset(seed=seed)
    assert repr(seed) in str(info.value) or str(seed) in str(info.value)


def test_numpy_integer_seeds_are_seeds():
    a, _ = make().reset(seed=np.int64(7))
    b, _ = make().reset(seed=7)
    assert all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("bad", [
    ["1.0", "0", "0"],
    np.array(["1.0", "0", "0"]),
    [True, False, True],
    np.array([True, False, False]),
    np.array([1 + 0j, 0, 0]),
    [1.0, None, 0.0],
])
def test_non_numeric_actions_are_refused_naming_the_agent(bad):
    env = make()
    env.reset(seed=0)
    before = env.state()
    actions = {"walker_0": np.zeros(3), "walker_1": bad}
    with pytest.raises(ValueError, match="walker_1.*not numeric"):
        env.step(actions)
    assert np.array_equal(env.state(), before)  # a refused step moves nothing


def test_huge_finite_actions_are_clipped_without_warnings():
    clipped, huge = make(), make()
    clipped.reset(seed=0)
    huge.reset(seed=0)
    top = {a: C.ACTION_HIGH.astype(float) for a in clipped.agents}
    big = {a: np.array([1.7e308, 1.7e308, 1.7e308]) for a in huge.agents}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(5):
            clipped.step(top)
            huge.step(big)
    assert np.array_equal(clipped.state(), huge.state())


@pytest.mark.parametrize("value", [np.inf, -np.inf, np.nan])
def test_non_finite_actions_are_still_refused(value):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="walker_0.*NaN or infinity"):
        env.step({"walker_0": np.array([0.0, value, 0.0]), "walker_1": np.zeros(3)})
