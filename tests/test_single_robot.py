"""SingleRobotEnv: Gymnasium API, crowd policies, the registered id, and agreement with the
parallel env."""

import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import recursive_crowd_env
from policies import crowd_from_spec
from policies.gym_registration import make_single_robot_env
from recursive_crowd_env import SingleRobotEnv, parallel_env
from recursive_crowd_env.single_robot import ENV_ID, crowd_agents

ROOT = Path(__file__).resolve().parents[1]


class Still:
    """A crowd policy from outside the project: asks for nothing, so the walker stops."""

    name = "still"

    def reset(self, seed=None):
        pass

    def act(self, observation, info):
        assert observation.shape == (26,)  # the crowd sees the paper's dims, as in the benchmark
        return np.zeros(3, dtype=np.float32)


def to_goal(info):
    """Walk at the goal (policies.base.goal_velocity without importing policies)."""
    delta = np.asarray(info["goal"]) - np.asarray(info["position"])
    bearing = np.arctan2(delta[1], delta[0]) - info["heading"]
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    return np.array([info["preferred_speed"] * max(np.cos(bearing), 0.0), 0.0, 2 * bearing],
                    dtype=np.float32)


@pytest.mark.parametrize("observation, dim", [("paper", 26), ("extended", 48)])
def test_check_env_with_default_crowd(observation, dim):
    env = SingleRobotEnv(crowd_policies=crowd_from_spec("estimating"), scenario="head_on",
                         observation=observation)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
        warnings.filterwarnings("ignore", message=".*alternative render modes.*")
        check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (dim,)
    assert env.crowd == ["walker_1"]
    assert type(env.crowd_policies["walker_1"]).__name__ == "LevelEstimatingPolicy"


def test_check_env_through_registered_id():
    import policies.gym_registration  # noqa: F401 - registers the id

    env = gymnasium.make(ENV_ID, scenario="crossing", crowd_policies=Still,
                         observation="extended", n_neighbours=1)
    assert env.observation_space.shape == (33,)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_exported_and_imports_no_policy_code():
    """The environment runs (parallel, AEC, single robot with a crowd of plain objects) without
    importing the project's policies or benchmarks."""
    assert "SingleRobotEnv" in recursive_crowd_env.__all__
    assert "CrowdPolicy" in recursive_crowd_env.__all__
    code = ("import sys, numpy as np, recursive_crowd_env as rce\n"
            "from recursive_crowd_env import recursive_crowd_v0\n"
            "class Still:\n"
            "    def reset(self, seed=None): pass\n"
            "    def act(self, o, i): return np.zeros(3, np.float32)\n"
            "par = recursive_crowd_v0.parallel_env(scenario='crossing', observation='extended')\n"
            "obs, infos = par.reset(seed=0)\n"
            "for _ in range(5):\n"
            "    obs, *_ = par.step({a: np.ones(3, np.float32) for a in par.agents})\n"
            "aec = recursive_crowd_v0.env(scenario='head_on')\n"
            "aec.reset(seed=0)\n"
            "for agent in list(aec.agents) * 3:\n"
            "    aec.step(np.zeros(3, np.float32))\n"
            "env = rce.SingleRobotEnv(scenario='six_agents', crowd_policies=Still)\n"
            "env.reset(seed=0); env.step(np.zeros(3, np.float32))\n"
            "env = rce.SingleRobotEnv(scenario='head_on', crowd_policies={'walker_1': Still()})\n"
            "env.reset(seed=0); env.step(np.zeros(3, np.float32))\n"
            "assert isinstance(env.crowd_policies['walker_1'], rce.CrowdPolicy)\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('policies', 'benchmarks')]\n"
            "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)


def test_registered_id_works_in_a_fresh_process_with_the_estimating_crowd():
    code = ("import gymnasium, numpy as np\n"
            f"env = gymnasium.make('policies.gym_registration:{ENV_ID}', scenario='head_on')\n"
            "env.reset(seed=0); env.step(np.zeros(3, np.float32))\n"
            "crowd = env.unwrapped.crowd_policies\n"
            "assert type(crowd['walker_1']).__name__ == 'LevelEstimatingPolicy', crowd\n")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)


def test_no_default_crowd_and_no_spec_strings_in_the_environment():
    with pytest.raises(ValueError, match=r'crowd_from_spec\("estimating"\).*SingleRobot-v0'):
        SingleRobotEnv(scenario="head_on")
    with pytest.raises(ValueError, match=r"policies.crowd_from_spec\(spec\)"):
        SingleRobotEnv(scenario="head_on", crowd_policies="orca")
    with pytest.raises(ValueError, match="crowd_from_spec"):
        SingleRobotEnv(scenario="head_on", crowd_policies={"walker_1": "orca"})


def test_matches_the_parallel_env_step_for_step():
    seed = 5
    env = SingleRobotEnv(scenario="head_on", crowd_policies=crowd_from_spec("straight"),
                         observation="extended")
    obs, info = env.reset(seed=seed)
    # The inner env's seed is the first draw of the Gymnasium generator seeded with `seed`.
    inner_seed = int(np.random.default_rng(seed).integers(0, 2**31 - 1, size=2)[0])
    ref = parallel_env(scenario="head_on", observation="extended")
    ref_obs, ref_infos = ref.reset(seed=inner_seed)
    np.testing.assert_array_equal(obs, ref_obs["walker_0"])
    from policies.baselines import StraightPolicy

    crowd = StraightPolicy()
    total, steps = 0.0, 0
    while True:
        action = to_goal(info)
        obs, reward, terminated, truncated, info = env.step(action)
        ref_actions = {"walker_0": action}
        if "walker_1" in ref.agents:
            ref_actions["walker_1"] = crowd.act(ref_obs["walker_1"], ref_infos["walker_1"])
        ref_obs, ref_rew, ref_term, ref_trunc, ref_infos = ref.step(ref_actions)
        steps += 1
        total += reward
        assert reward == ref_rew["walker_0"]
        np.testing.assert_array_equal(obs, ref_obs["walker_0"])
        assert (terminated, truncated) == (ref_term["walker_0"], ref_trunc["walker_0"])
        if terminated or truncated:
            break
    assert terminated and info["goal_reached"] and info["is_success"]
    assert "walker_0" not in ref.agents
    with pytest.raises(RuntimeError, match="reset"):
        env.step(action)


def test_action_repeat_sums_rewards_and_stops_at_the_end():
    fine = SingleRobotEnv(scenario="crossing", crowd_policies=Still)
    coarse = SingleRobotEnv(scenario="crossing", crowd_policies=Still, action_repeat=7)
    _, fine_info = fine.reset(seed=1)
    _, info = coarse.reset(seed=1)
    decisions = 0
    while True:
        action = to_goal(info)
        obs, reward, terminated, truncated, info = coarse.step(action)
        decisions += 1
        expected = 0.0
        for _ in range(7):
            fine_obs, r, fine_term, fine_trunc, fine_info = fine.step(action)
            expected += r
            if fine_term or fine_trunc:
                break
        assert reward == pytest.approx(expected, abs=1e-12)
        np.testing.assert_array_equal(obs, fine_obs)
        if terminated or truncated:
            break
    assert terminated and fine_term
    assert info["step"] == fine_info["step"] <= 7 * decisions


def test_crowd_given_as_mapping_of_policies_and_factories():
    env = SingleRobotEnv(scenario="six_agents", crowd_policies={
        "walker_1": crowd_from_spec("orca"), "walker_2": Still, "walker_3": Still(),
        "walker_4": crowd_from_spec("straight"),
        "walker_5": lambda: Still()}, robot=0)
    env.reset(seed=0)
    names = {a: type(p).__name__ for a, p in env.crowd_policies.items()}
    assert names == {"walker_1": "OrcaPolicy", "walker_2": "Still", "walker_3": "Still",
                     "walker_4": "StraightPolicy", "walker_5": "Still"}
    env.step(np.zeros(3, np.float32))
    spec = "straight,orca,straight,orca,straight"
    agents = crowd_agents(robot="walker_2", scenario="six_agents")
    assert agents == ["walker_0", "walker_1", "walker_3", "walker_4", "walker_5"]
    spec_env = SingleRobotEnv(scenario="six_agents", robot="walker_2",
                              crowd_policies=crowd_from_spec(spec, agents))
    through_id = make_single_robot_env(scenario="six_agents", robot="walker_2",
                                       crowd_policies=spec)
    for e in (spec_env, through_id):
        e.reset(seed=0)
        assert e.crowd == agents
        assert type(e.crowd_policies["walker_1"]).__name__ == "OrcaPolicy"
        assert type(e.crowd_policies["walker_3"]).__name__ == "StraightPolicy"


def test_crowd_from_spec_needs_the_agents_for_one_entry_each():
    factory = crowd_from_spec("orca")
    assert type(factory()).__name__ == "OrcaPolicy" and factory() is not factory()
    with pytest.raises(ValueError, match="agents"):
        crowd_from_spec("orca,straight")
    with pytest.raises(ValueError, match="3 entries for 2"):
        crowd_from_spec("orca,straight,orca", ["walker_1", "walker_2"])


@pytest.mark.parametrize("kwargs, match", [
    ({"robot": 2}, "agent index"),
    ({"robot": "walker_9"}, "not one of"),
    ({"action_repeat": 0}, "action_repeat"),
    ({"crowd_policies": {"walker_0": Still}}, "cover exactly"),
    ({"crowd_policies": 3}, "crowd_policies must be"),
    ({"crowd_policies": Still()}, "crowd_policies must be"),
    ({"crowd_policies": {"walker_1": 3}}, "neither a policy"),
    ({"observation": "full"}, "observation"),
    ({"no_such_kwarg": 1}, "unknown keyword"),
])
def test_bad_arguments(kwargs, match):
    kwargs = {"crowd_policies": Still, **kwargs}
    with pytest.raises(ValueError, match=match):
        SingleRobotEnv(scenario="head_on", **kwargs)


def test_bad_spec_fails_at_once_and_step_before_reset():
    with pytest.raises(ValueError, match="no_such_policy"):
        crowd_from_spec("no_such_policy")
    env = SingleRobotEnv(scenario="head_on", crowd_policies=Still)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(3, np.float32))
    broken = SingleRobotEnv(scenario="head_on", crowd_policies=lambda: object())
    with pytest.raises(ValueError, match="no reset"):
        broken.reset(seed=0)


def test_seeded_resets_repeat_crowd_randomness():
    env = SingleRobotEnv(scenario="random", scenario_kwargs={"n_agents": 3},
                         crowd_policies=crowd_from_spec("estimating"))
    first = [env.reset(seed=11)[0]]
    for _ in range(20):
        first.append(env.step(np.array([1.0, 0.0, 0.0], np.float32))[0])
    again = [env.reset(seed=11)[0]]
    for _ in range(20):
        again.append(env.step(np.array([1.0, 0.0, 0.0], np.float32))[0])
    np.testing.assert_array_equal(np.array(first), np.array(again))


def test_render_rgb_array():
    env = SingleRobotEnv(scenario="head_on", crowd_policies=Still, render_mode="rgb_array",
                         render_size=64)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 64, 3)
    env.close()
