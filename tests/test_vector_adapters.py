"""The batched environment's Stable-Baselines3 adapter: one entry per walker slot."""

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from recursive_crowd_env.vector_sb3 import CrowdMixSB3VecEnv, CrowdSB3VecEnv  # noqa: E402


def test_sb3_vec_env_behaves_as_a_vec_env():
    """What a VecEnv checker looks at: spaces, dtypes and shapes, dones with their terminal
    observations, seeded resets."""
    venv = CrowdSB3VecEnv(3, scenario="head_on", observation="extended", max_cycles=80)
    assert venv.num_envs == 6
    venv.seed(4)
    obs = venv.reset()
    assert obs.shape == (6, *venv.observation_space.shape) and obs.dtype == np.float32
    assert len(venv.reset_infos) == 6
    assert all(venv.observation_space.contains(o) for o in obs)
    venv.seed(4)
    assert np.array_equal(venv.reset(), obs)
    forward = np.tile(np.array([1.2, 0.0, 0.0], np.float32), (6, 1))
    episodes = 0
    for _ in range(170):
        obs, rewards, dones, infos = venv.step(forward)
        assert obs.shape == (6, obs.shape[1]) and rewards.shape == (6,) and dones.dtype == bool
        assert len(infos) == 6
        for k in np.flatnonzero(dones):
            terminal = infos[k]["terminal_observation"]
            assert terminal.shape == obs.shape[1:]
            assert venv.observation_space.contains(terminal)
            assert isinstance(infos[k]["TimeLimit.truncated"], bool)
            if "episode" in infos[k]:
                episodes += 1
                assert infos[k]["episode"]["l"] >= 1
                assert isinstance(infos[k]["collisions"], int) and infos[k]["collisions"] >= 0
    assert episodes >= 6  # every slot finished at least one episode (80 steps each)
    assert venv.get_attr("n_agents") == [2] * 6 and venv.env_is_wrapped(object) == [False] * 6
    venv.close()


def test_a_finished_walker_waits_in_a_blank_slot():
    venv = CrowdSB3VecEnv(1, scenario="head_on", max_cycles=1500)
    venv.reset()
    actions = np.zeros((2, 3), np.float32)
    actions[0] = [1.0, 0.0, 0.0]  # walker 0 walks to its goal, walker 1 stands
    for _ in range(2000):
        obs, rewards, dones, infos = venv.step(actions)
        if dones[0]:
            break
    assert dones[0] and not dones[1] and infos[0]["is_success"]
    assert np.array_equal(obs[0], venv.blank) and venv.observation_space.contains(venv.blank)
    assert not np.array_equal(infos[0]["terminal_observation"], venv.blank)
    obs, rewards, dones, infos = venv.step(actions)
    assert not dones[0] and rewards[0] == 0.0 and np.array_equal(obs[0], venv.blank)
    assert infos[0] == {"alive": False}
    while not dones[0]:  # until walker 1 truncates and the world resets
        obs, rewards, dones, infos = venv.step(actions)
    assert dones[1] and infos[1]["TimeLimit.truncated"] and "episode" in infos[1]
    assert np.array_equal(infos[0]["terminal_observation"], venv.blank)
    assert "episode" not in infos[0] and not infos[0]["TimeLimit.truncated"]
    assert not np.array_equal(obs[0], venv.blank)  # the new episode's first observation


def test_ppo_learns_on_the_sb3_adapter():
    venv = CrowdSB3VecEnv(2, scenario="crossing", observation="extended", max_cycles=100)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, device="cpu",
                seed=0, verbose=0)
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256


def mixed(max_cycles=80):
    return CrowdMixSB3VecEnv([
        CrowdSB3VecEnv(2, scenario="head_on", observation="extended", max_cycles=max_cycles),
        CrowdSB3VecEnv(1, scenario="random", scenario_kwargs={"n_agents": 5},
                       observation="extended", max_cycles=max_cycles)])


def test_mix_of_groups_is_one_vec_env():
    """Entries follow the groups in order; a seed gives every world its own layout and the
    same seed the same layouts; actions go to their own group's walkers."""
    venv = mixed()
    assert venv.num_envs == 9 and venv.group_names == ["head_on:2", "random:5"]
    assert venv.starts.tolist() == [0, 4, 9]
    assert venv.get_attr("n_agents") == [2] * 4 + [5] * 5
    venv.seed(7)
    obs = venv.reset()
    assert obs.shape == (9, *venv.observation_space.shape) and len(venv.reset_infos) == 9
    assert venv.groups[1].batch._rngs[0] is not venv.groups[0].batch._rngs[0]
    venv.seed(7)
    assert np.array_equal(venv.reset(), obs)
    alone = CrowdSB3VecEnv(1, scenario="random", scenario_kwargs={"n_agents": 5},
                           observation="extended", max_cycles=80)
    alone.seed(7 + 4)  # the second group's seed: the mix's seed plus its first entry
    assert np.array_equal(alone.reset(), obs[4:])
    actions = np.zeros((9, 3), np.float32)
    actions[4:, 0] = 1.0  # only the crowd walks
    for _ in range(5):
        step = venv.step(actions)
        alone_step = alone.step(actions[4:])
    assert np.array_equal(step[0][4:], alone_step[0])
    assert np.array_equal(step[1][4:], alone_step[1])
    with pytest.raises(ValueError, match="same observation"):
        CrowdMixSB3VecEnv([CrowdSB3VecEnv(1, scenario="head_on"),
                           CrowdSB3VecEnv(1, scenario="head_on", observation="extended")])
    with pytest.raises(ValueError, match=r"expected \(9, 3\)"):
        venv.step_async(np.zeros((4, 3)))


def test_ppo_learns_on_the_mix():
    venv = mixed(max_cycles=20)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=72, n_epochs=1, device="cpu",
                seed=0, verbose=0)
    model.learn(total_timesteps=300)
    assert model.num_timesteps >= 300 and len(model.ep_info_buffer) > 0
