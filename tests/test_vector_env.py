"""The batched environment: every world is, to the bit, an episode of the parallel one."""

import numpy as np
import pytest

from recursive_crowd_env import parallel_env
from recursive_crowd_env.vector import CrowdVectorEnv
from recursive_crowd_env.vector_learner import CrowdLearnerVectorEnv


def _index(agent: str) -> int:
    return int(agent.rsplit("_", 1)[1])


def _actions(rng, shape, lateral=0.2):
    acts = np.empty((*shape, 3), dtype=np.float32)
    acts[..., 0] = rng.uniform(0.9, 1.3, size=shape)
    acts[..., 1:] = rng.uniform(-lateral, lateral, size=(*shape, 2))
    return acts


def _same_info(a, b):
    assert a.keys() == b.keys()
    for key in a:
        if key == "neighbours":
            assert a[key].keys() == b[key].keys()
            for name in a[key]:
                for field in a[key][name]:
                    assert np.array_equal(np.asarray(a[key][name][field]),
                                          np.asarray(b[key][name][field]))
        else:
            assert np.array_equal(np.asarray(a[key]), np.asarray(b[key])), key


CASES = [
    ({"scenario": "six_agents", "max_cycles": 150}, 320, 0.2),
    ({"scenario": "circle", "scenario_kwargs": {"n_agents": 8}, "max_cycles": 400,
      "observation": "extended"}, 420, 0.01),
    ({"scenario": "random", "scenario_kwargs": {"n_agents": 14}, "max_cycles": 120,
      "partner_frame": "reference"}, 260, 0.2),
    ({"scenario": "head_on", "max_cycles": 700, "terminate_on_collision": True}, 720, 0.01),
]


@pytest.mark.parametrize(("kwargs", "steps", "lateral"), CASES)
def test_every_world_equals_the_parallel_env_with_the_same_seed_and_actions(kwargs, steps,
                                                                            lateral):
    n_worlds, seed = 3, 11
    venv = CrowdVectorEnv(n_worlds, walker_infos=True, **kwargs)
    envs = [parallel_env(**kwargs) for _ in range(n_worlds)]
    obs, infos = venv.reset(seed=seed)
    current = [env.reset(seed=seed + e) for e, env in enumerate(envs)]
    rng = np.random.default_rng(0)
    ended = collisions = 0
    for _ in range(steps):
        for e, (p_obs, p_infos) in enumerate(current):
            assert {_index(a) for a in p_obs} == set(np.flatnonzero(infos["live"][e]).tolist())
            for agent, x in p_obs.items():
                assert np.array_equal(x, obs[e, _index(agent)])
            assert infos["walkers"][e].keys() == p_infos.keys()
        actions = _actions(rng, (n_worlds, venv.n_agents), lateral)
        obs, rewards, terms, truncs, infos = venv.step(actions)
        for e, env in enumerate(envs):
            p_obs, p_rew, p_term, p_trunc, p_infos = env.step(
                {a: actions[e, _index(a)] for a in env.agents})
            for agent in p_rew:
                k = _index(agent)
                assert (p_rew[agent], p_term[agent], p_trunc[agent]) == (
                    rewards[e, k], terms[e, k], truncs[e, k])
                collisions += len(p_infos[agent]["new_collisions"])
            if env.agents:
                for agent in p_infos:
                    _same_info(p_infos[agent], infos["walkers"][e][agent])
                current[e] = (p_obs, p_infos)
            else:  # the world was reset in the same step
                ended += 1
                assert infos["_final_obs"][e]
                for agent, x in p_obs.items():
                    assert np.array_equal(x, infos["final_obs"][e, _index(agent)])
                current[e] = env.reset()
    assert ended >= n_worlds  # every world went through an autoreset
    if kwargs["scenario"] in ("circle", "random"):
        assert collisions > 0  # contacts were resolved and counted the same way


def _held(env, actions, repeat):
    """A held action over the parallel env, as the multi-agent training scripts hold it."""
    observations, terminations, truncations, infos = {}, {}, {}, {}
    rewards = dict.fromkeys(env.agents, 0.0)
    for _ in range(repeat):
        obs, rew, term, trunc, info = env.step({a: actions[a] for a in env.agents})
        for part, new in ((observations, obs), (terminations, term), (truncations, trunc),
                          (infos, info)):
            part.update(new)
        for a, r in rew.items():
            rewards[a] += r
        if not env.agents:
            break
    return observations, rewards, terminations, truncations, infos


def test_action_repeat_equals_held_actions_over_the_parallel_env():
    kwargs = {"scenario": "random", "scenario_kwargs": {"n_agents": 6}, "max_cycles": 95}
    venv = CrowdVectorEnv(2, action_repeat=10, walker_infos=True, **kwargs)
    envs = [parallel_env(**kwargs) for _ in range(2)]
    obs, infos = venv.reset(seed=3)
    for e, env in enumerate(envs):
        env.reset(seed=3 + e)
    rng = np.random.default_rng(1)
    for step in range(25):
        actions = _actions(rng, (2, 6))
        obs, rewards, terms, truncs, infos = venv.step(actions)
        for e, env in enumerate(envs):
            p_obs, p_rew, p_term, p_trunc, p_infos = _held(
                env, {a: actions[e, _index(a)] for a in env.possible_agents}, 10)
            for agent in p_rew:
                k = _index(agent)
                assert (p_rew[agent], p_term[agent], p_trunc[agent]) == (
                    rewards[e, k], terms[e, k], truncs[e, k])
            if env.agents:
                for agent, x in p_obs.items():
                    assert np.array_equal(x, obs[e, _index(agent)])
                for agent in p_infos:
                    _same_info(p_infos[agent], infos["walkers"][e][agent])
            else:
                assert infos["_final_obs"][e] and step % 10 == 9  # 95 steps: every 10th action
                for agent, x in p_obs.items():
                    assert np.array_equal(x, infos["final_obs"][e, _index(agent)])
                env.reset()


def test_finished_walkers_are_zero_slots_until_their_world_resets():
    venv = CrowdVectorEnv(2, scenario="head_on", max_cycles=1000)
    obs, infos = venv.reset(seed=0)
    assert obs.shape == (2, 2, 26) and obs.dtype == np.float32
    assert infos["live"].all()
    actions = np.zeros((2, 2, 3), np.float32)
    actions[0, 0] = [1.0, 0.0, 0.0]  # walker 0 of world 0 walks, the others stand
    saw_zero_slot = False
    for _ in range(1000):
        obs, rewards, terms, truncs, infos = venv.step(actions)
        if terms[0, 0]:
            break
    else:
        raise AssertionError("walker 0 never reached its goal")
    assert infos["goal_reached"][0, 0] and not infos["live"][0, 0] and infos["live"][0, 1]
    actions[0, 0] = np.nan  # ignored: the slot is empty
    obs, rewards, terms, truncs, infos = venv.step(actions)
    saw_zero_slot = not obs[0, 0].any() and rewards[0, 0] == 0.0 and not terms[0, 0]
    assert saw_zero_slot and not infos["active"][0, 0] and infos["active"][0, 1]


def test_body_by_body_path_gives_the_same_floats_as_the_batch_buffers():
    """The path for pymunk versions without ``pymunk.batch``."""
    kwargs = {"scenario": "random", "scenario_kwargs": {"n_agents": 14}, "max_cycles": 60}
    fast, slow = CrowdVectorEnv(2, **kwargs), CrowdVectorEnv(2, **kwargs)
    slow._physics.use_batch = False
    out_fast, out_slow = fast.reset(seed=1), slow.reset(seed=1)
    rng = np.random.default_rng(2)
    for _ in range(130):  # through an autoreset
        assert np.array_equal(out_fast[0], out_slow[0])
        actions = _actions(rng, (2, 14))
        out_fast, out_slow = fast.step(actions), slow.step(actions)
        assert np.array_equal(out_fast[1], out_slow[1])
    assert np.array_equal(out_fast[4]["collisions"], out_slow[4]["collisions"])


def test_reset_seeds_worlds_as_seed_plus_index():
    a = CrowdVectorEnv(3, scenario="random")
    b = CrowdVectorEnv(1, scenario="random")
    obs_a, _ = a.reset(seed=7)
    obs_b, _ = b.reset(seed=9)
    assert np.array_equal(obs_a[2], obs_b[0])
    obs_c, _ = a.reset(seed=[9, None, None])
    assert np.array_equal(obs_c[0], obs_b[0])


def test_bad_calls_raise():
    venv = CrowdVectorEnv(2, scenario="crossing")
    with pytest.raises(RuntimeError, match="before reset"):
        venv.step(np.zeros((2, 2, 3)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 3)))
    bad = np.zeros((2, 2, 3))
    bad[1, 0, 2] = np.inf
    with pytest.raises(ValueError, match="walker 0 in world 1"):
        venv.step(bad)
    with pytest.raises(ValueError, match="render"):
        CrowdVectorEnv(2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="num_envs"):
        CrowdVectorEnv(0)
    with pytest.raises(ValueError, match="ends_with"):
        CrowdVectorEnv(2, scenario="crossing", ends_with=2)
    with pytest.raises(ValueError, match="action_repeat"):
        CrowdVectorEnv(2, action_repeat=0)


class _Forward:
    def __init__(self):
        self.infos = []

    def reset(self, seed=None):
        self.seed = seed

    def act(self, observation, info):
        assert observation.shape == (26,)
        self.infos.append(info)
        return np.array([1.0, 0.0, 0.0], np.float32)


def test_learner_vector_env_drives_the_crowd_and_resets_at_the_robots_end():
    crowd = []

    def factory():
        crowd.append(_Forward())
        return crowd[-1]

    env = CrowdLearnerVectorEnv(3, crowd_policies=factory, scenario="six_agents",
                                observation="extended", max_cycles=40)
    assert len(crowd) == 3 * 5
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, *env.single_observation_space.shape)
    assert env.observation_space.shape == obs.shape
    seen_reset = False
    for _ in range(45):
        obs, rewards, terms, truncs, infos = env.step(env.action_space.sample())
        assert rewards.shape == (3,) and terms.dtype == bool
        if infos:
            seen_reset = True
            assert infos["_final_obs"].all() and truncs.all()  # max_cycles in every world
            assert infos["final_obs"][0].shape == obs.shape[1:]
    assert seen_reset
    info = crowd[0].infos[-1]
    assert {"position", "goal", "neighbours", "target"} <= set(info)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="action_repeat"):
        CrowdLearnerVectorEnv(2, crowd_policies=factory, scenario="crossing", action_repeat=10)


def test_vector_perf_section_smoke():
    from benchmarks.perf import vector as perf_vector

    result = perf_vector.run_vector(worlds=2, repeats=1, min_time=0.01)
    assert result["walker_steps_per_s"]["batched"] > 0
    assert "| batched |" in perf_vector.format_report(result)
