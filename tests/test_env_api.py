"""PettingZoo's own API and seed tests, and determinism over long episodes."""

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import recursive_crowd_env
from recursive_crowd_env import SCENARIOS

SMALL = {"circle": {"n_agents": 4}, "random": {"n_agents": 4}}


def make(scenario, **kw):
    return recursive_crowd_env.parallel_env(
        scenario=scenario, scenario_kwargs=SMALL.get(scenario), **kw)


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_parallel_api(scenario):
    parallel_api_test(make(scenario, max_cycles=1200), num_cycles=1000)


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_parallel_seed(scenario):
    parallel_seed_test(lambda: make(scenario, max_cycles=300))


def test_aec_api():
    api_test(recursive_crowd_env.env(scenario="head_on", max_cycles=300), num_cycles=200)


def test_native_parallel_env_not_a_conversion():
    env = recursive_crowd_env.parallel_env()
    assert type(env).__name__ == "CrowdParallelEnv"
    assert env.metadata["name"] == "recursive_crowd_v0"
    assert set(env.metadata["render_modes"]) == {"human", "rgb_array"}
    assert env.metadata["render_fps"] > 0


def test_versioned_module_as_pettingzoo_names_it():
    from pettingzoo.utils.env import AECEnv

    from recursive_crowd_env import recursive_crowd_v0

    par = recursive_crowd_v0.parallel_env(scenario="crossing")
    assert type(par).__name__ == "CrowdParallelEnv"
    assert par.metadata["name"] == "recursive_crowd_v0"
    for aec in (recursive_crowd_v0.env(scenario="crossing"),
                recursive_crowd_v0.raw_env(scenario="crossing")):
        assert isinstance(aec, AECEnv)
        aec.reset(seed=0)
        assert aec.agent_selection == "walker_0"
    assert recursive_crowd_env.parallel_env is recursive_crowd_v0.parallel_env


def _rollout(seed, steps=500, scenario="six_agents"):
    env = make(scenario, max_cycles=steps + 10)
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out = []
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: env.action_space(a).low + rng.random(3).astype(np.float32)
                   * (env.action_space(a).high - env.action_space(a).low) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(actions)
        out.append((
            {a: o.copy() for a, o in obs.items()}, dict(rew),
            {a: i["position"].copy() for a, i in infos.items()}))
    return out


def test_same_seed_same_actions_identical_for_500_steps():
    a, b = _rollout(7), _rollout(7)
    assert len(a) == len(b) == 500
    for (oa, ra, pa), (ob, rb, pb) in zip(a, b, strict=False):
        assert oa.keys() == ob.keys()
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
            np.testing.assert_array_equal(pa[k], pb[k])
            assert ra[k] == rb[k]


def test_different_seeds_differ():
    a, b = _rollout(1, steps=5), _rollout(2, steps=5)
    assert not np.array_equal(a[0][2]["walker_0"], b[0][2]["walker_0"]) or not np.array_equal(
        a[0][2]["walker_1"], b[0][2]["walker_1"])


def test_reset_rebuilds_physics_so_episodes_do_not_leak():
    env = make("circle")
    env.reset(seed=3)
    for _ in range(300):
        env.step({a: np.array([1.0, 0.0, 0.0], np.float32) for a in env.agents})
    first = env.reset(seed=3)[0]
    fresh = make("circle").reset(seed=3)[0]
    for k in first:
        np.testing.assert_array_equal(first[k], fresh[k])


def test_state_space_and_state():
    env = make("six_agents")
    env.reset(seed=0)
    state = env.state()
    assert state.dtype == np.float32
    assert env.state_space.shape == state.shape == (8 * 6,)
    assert env.state_space.contains(state)


def test_extended_observation():
    env = make("six_agents", observation="extended", n_neighbours=3)
    obs, _ = env.reset(seed=0)
    space = env.observation_space("walker_0")
    assert space.shape == (26 + 2 + 5 * 3,)
    for o in obs.values():
        assert space.contains(o)
    # The default remains the paper's 26 dims.
    assert make("six_agents").observation_space("walker_0").shape == (26,)


def test_goal_reached_terminates_and_removes_agent():
    env = recursive_crowd_env.parallel_env(
        scenario="custom", scenario_kwargs={"starts": [[0, 0], [0, 5]], "goals": [[1, 0], [6, 5]],
                                            "speeds": [1.0, 1.0]})
    obs, infos = env.reset(seed=0)
    done_at = None
    for t in range(300):
        obs, rew, term, trunc, infos = env.step(
            {a: np.array([1.0, 0.0, 0.0], np.float32) for a in env.agents})
        if term.get("walker_0"):
            done_at = t
            assert infos["walker_0"]["goal_reached"]
            assert rew["walker_0"] > 0.5  # arrival bonus
            break
    assert done_at is not None and 60 <= done_at <= 80
    assert env.agents == ["walker_1"]
    # Trainers keep sending actions for finished agents: they are ignored.
    env.step({"walker_0": np.zeros(3, np.float32), "walker_1": np.zeros(3, np.float32)})


def test_truncation_at_max_cycles():
    env = make("head_on", max_cycles=5)
    env.reset(seed=0)
    for _t in range(5):
        _, _, term, trunc, _ = env.step({a: np.zeros(3, np.float32) for a in env.agents})
    assert all(trunc.values()) and env.agents == []


def test_infos_have_exactly_the_typed_keys():
    from typing import NotRequired, get_origin, get_type_hints

    from recursive_crowd_env import NeighbourInfo, WalkerInfo

    hints = get_type_hints(WalkerInfo, include_extras=True)
    every = list(hints)
    required = [k for k, v in hints.items() if get_origin(v) is not NotRequired]
    # A world without obstacles has the required keys; one with them all of them.
    for scenario, keys in (("head_on", required), ("doorway", every)):
        env = recursive_crowd_env.parallel_env(scenario=scenario)
        _, infos = env.reset(seed=0)
        while not any(info["neighbours"] for info in infos.values()):
            _, _, _, _, infos = env.step({a: np.array([1.0, 0, 0], np.float32)
                                          for a in env.agents})
        for info in infos.values():
            assert list(info) == keys
            for neighbour in info["neighbours"].values():
                assert list(neighbour) == list(get_type_hints(NeighbourInfo))
    assert len(every) > len(required)


def test_learned_policies_use_the_environments_extended_observation():
    import policies.learned

    assert policies.learned.extended_observation is recursive_crowd_env.extended_observation
