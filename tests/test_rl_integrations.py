"""The RL extras (torch, Stable-Baselines3, SuperSuit, Ray RLlib) with the project's envs.

Skipped where ``pip install -e '.[rl]'`` has not been run; CI installs the extra.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
ss = pytest.importorskip("supersuit")

from benchmarks.train import common, export  # noqa: E402
from policies.learned import load_learned_policy  # noqa: E402
from policies.registry import make_policy  # noqa: E402
from policies.rollout import run_episode  # noqa: E402
from recursive_crowd_env import parallel_env  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def to_goal(info):
    if not info or "position" not in info:
        return np.zeros(3, np.float32)  # a black-death slot: the action is ignored
    delta = np.asarray(info["goal"]) - np.asarray(info["position"])
    bearing = np.arctan2(delta[1], delta[0]) - info["heading"]
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    return np.array([1.2 * max(np.cos(bearing), 0.0), 0.0, 2 * bearing], dtype=np.float32)


def test_black_death_vector_env_keeps_finished_walkers_as_zero_slots():
    par = common.make_parallel_env("crossing", action_repeat=10, max_cycles=2000)
    venv = common.sb3_vec_env(par, n_copies=1, seed=0)
    obs = venv.reset()
    infos = venv.reset_infos
    assert obs.shape == (2, 33) and venv.num_envs == 2
    finished: dict[int, int] = {}
    for step in range(400):
        obs, rewards, dones, infos = venv.step(np.stack([to_goal(i) for i in infos]))
        if dones.all():
            break
        assert not dones.any()  # slots end together
        for slot, info in enumerate(infos):
            if slot in finished:
                assert info == {} and rewards[slot] == 0.0 and not obs[slot].any()
            elif info.get("goal_reached"):
                finished[slot] = step
    # Both reached their goals at different steps; the first waited as a zero slot, and the
    # episode ended one (all-zero) step after the second.
    assert dones.all() and len(finished) == 2
    assert len(set(finished.values())) == 2 and step == max(finished.values()) + 1
    venv.close()


def test_sb3_ppo_with_parameter_sharing_steps():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    par = common.make_parallel_env("head_on", action_repeat=10, max_cycles=300)
    venv = VecMonitor(common.sb3_vec_env(par, n_copies=2, seed=1))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=1,
                device="cpu", policy_kwargs={"net_arch": [16]})
    model.learn(total_timesteps=320)
    assert model.num_timesteps >= 320  # 4 slots x 32 steps per rollout
    assert len(model.ep_info_buffer) > 0  # episodes ended and were recorded
    venv.close()


def test_rllib_parallel_pettingzoo_env_steps_to_the_end():
    pytest.importorskip("ray.rllib")
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    env = ParallelPettingZooEnv(common.make_parallel_env("crossing", action_repeat=10))
    obs, infos = env.reset(seed=2)
    assert set(obs) == {"walker_0", "walker_1"}
    seen_alone = False
    for _ in range(400):
        obs, rewards, terminateds, truncateds, infos = env.step(
            {a: to_goal(infos[a]) for a in obs})
        assert set(rewards) == set(obs) == set(infos)
        if terminateds["__all__"] or truncateds["__all__"]:
            break
        seen_alone |= len(obs) == 1  # one walker finished; the other goes on alone
    assert terminateds["__all__"] and seen_alone
    env.close()


def test_sb3_export_gives_the_torch_policy_actions(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: common.make_single_env("head_on",
                                                                    crowd="straight")]))
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]})
    rng = np.random.default_rng(0)
    venv.obs_rms.update(rng.normal(2.0, 3.0, size=(500, 33)))  # non-trivial normalisation
    with torch.no_grad():  # non-zero, asymmetric output biases so clipping is exercised
        model.policy.action_net.bias.copy_(torch.tensor([0.3, -0.5, 2.0]))
    path = export.export_sb3(model, venv, tmp_path / "p.npz", n_neighbours=1, action_repeat=1,
                             training={})
    policy = load_learned_policy(path)
    obs = rng.normal(2.0, 4.0, size=(256, 33)).astype(np.float32)
    net, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    space = venv.venv.envs[0].unwrapped.action_space
    expected = space.low + (net + 1.0) / 2.0 * (space.high - space.low)
    np.testing.assert_allclose(policy.mlp.action(obs), expected, atol=2e-5)
    assert (np.abs(net) == 1.0).any()  # some actions were clipped
    venv.close()


@pytest.mark.parametrize("share", [False, True])
def test_rllib_export_gives_the_torch_module_actions(tmp_path, share):
    pytest.importorskip("ray.rllib")
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import (
        DefaultPPOTorchRLModule,
    )
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.rllib.utils.spaces.space_utils import unsquash_action

    from benchmarks.train.rllib_mappo import export_rllib

    par = common.make_parallel_env("head_on", action_repeat=10)
    obs_space, act_space = par.observation_space("walker_0"), par.action_space("walker_0")
    module = RLModuleSpec(module_class=DefaultPPOTorchRLModule, observation_space=obs_space,
                          action_space=act_space,
                          model_config={"fcnet_hiddens": [32, 32], "fcnet_activation": "tanh",
                                        "vf_share_layers": share}).build()
    assert hasattr(module.encoder, "actor_encoder") != share
    path = export_rllib(module, tmp_path / "r.npz", n_neighbours=1, action_repeat=10,
                        training={})
    policy = load_learned_policy(path)
    rng = np.random.default_rng(1)
    obs = rng.normal(0.0, 3.0, size=(128, 33)).astype(np.float32)
    with torch.no_grad():
        logits = module.forward_inference({"obs": torch.from_numpy(obs)})["action_dist_inputs"]
    dist = module.get_inference_action_dist_cls().from_logits(logits).to_deterministic()
    expected = np.stack([unsquash_action(a, act_space) for a in dist.sample().numpy()])
    np.testing.assert_allclose(policy.mlp.action(obs), expected, atol=2e-5)
    assert policy.repeat == 10


SCRIPTS = ["sb3_single", "sb3_shared", "ppo_crowd",
           pytest.param("rllib_mappo", marks=pytest.mark.skipif(
               not __import__("importlib").util.find_spec("ray"), reason="ray not installed"))]


@pytest.mark.parametrize("script", SCRIPTS)
def test_smoke_run_saves_a_policy_the_benchmark_loads(script, tmp_path):
    out = tmp_path / script
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    started = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", f"benchmarks.train.{script}", "--smoke",
                             "--seed", "3", "--out", str(out)], cwd=ROOT, env=env,
                            capture_output=True, text=True, timeout=240)
    elapsed = time.perf_counter() - started
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    if script == "ppo_crowd":  # the batched trainer's smoke run is a quick check, by promise
        assert elapsed < 60, f"--smoke took {elapsed:.0f} s"
    assert (out / "curve.png").stat().st_size > 0
    train = json.loads((out / "train.json").read_text())
    assert train["smoke"] and train["seed"] == 3 and train["timesteps"] > 0
    policy = make_policy(f"learned:{out / 'policy.npz'}")
    assert policy.name == "learned:policy.npz"
    assert isinstance(load_learned_policy(out / "policy.npz").repeat, int)
    env_ = parallel_env(scenario="crossing", max_cycles=150)
    record = run_episode(env_, {"walker_0": policy, "walker_1": make_policy("estimating")},
                         seed=4)
    assert record.steps == 150 and record.error is None
    assert np.isfinite(record.actions[:, 0]).all()
