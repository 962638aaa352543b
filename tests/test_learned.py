"""policies.learned: the .npz MLP format, its checks, and the policy it gives (numpy only)."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from policies.learned import (
    FORMAT,
    VERSION,
    extended_observation,
    load_learned_policy,
    read_mlp_npz,
    save_mlp_npz,
)
from policies.registry import make_policy
from policies.rollout import run_episode
from recursive_crowd_env import constants, parallel_env

LOW = constants.ACTION_LOW.astype(float).tolist()
HIGH = constants.ACTION_HIGH.astype(float).tolist()
ROOT = Path(__file__).resolve().parents[1]


def spec(dim=33, k=1, repeat=1, kind="extended"):
    return {"activation": "tanh",
            "observation": {"kind": kind, "dim": dim, "n_neighbours": k,
                            "partner_frame": "trunk", "clip": 10.0, "epsilon": 1e-8},
            "action": {"network_low": [-1.0] * 3, "network_high": [1.0] * 3, "low": LOW,
                       "high": HIGH, "repeat": repeat},
            "training": {"note": "test"}}


def random_mlp(rng, sizes=(33, 16, 16, 3)):
    weights = [rng.normal(size=(o, i)) / np.sqrt(i) for i, o in zip(sizes[:-1], sizes[1:],
                                                                     strict=True)]
    biases = [rng.normal(size=o) * 0.1 for o in sizes[1:]]
    return weights, biases


@pytest.fixture
def model(tmp_path):
    rng = np.random.default_rng(0)
    weights, biases = random_mlp(rng)
    mean, var = rng.normal(size=33), rng.uniform(0.5, 2.0, size=33)
    path = save_mlp_npz(tmp_path / "policy.npz", weights, biases, spec(repeat=3),
                        obs_mean=mean, obs_var=var)
    return path, weights, biases, mean, var


def test_actions_are_the_documented_formula(model):
    path, weights, biases, mean, var = model
    policy = load_learned_policy(path)
    assert policy.name == "learned:policy.npz"
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(50, 33)) * 3
    h = np.clip((obs - mean) / np.sqrt(var + 1e-8), -10, 10)
    h = np.tanh(h @ weights[0].T + biases[0])
    h = np.tanh(h @ weights[1].T + biases[1])
    out = np.clip(h @ weights[2].T + biases[2], -1, 1)
    expected = np.array(LOW) + (out + 1) / 2 * (np.array(HIGH) - np.array(LOW))
    # float32 storage of the weights is the only difference
    np.testing.assert_allclose(policy.mlp.action(obs), expected, atol=1e-4)
    action = policy.act(obs[0], {})
    assert action.dtype == np.float32 and action.shape == (3,)


def test_action_held_for_repeat_calls_and_reset(model):
    policy = load_learned_policy(model[0])
    rng = np.random.default_rng(2)
    observations = rng.normal(size=(7, 33))
    policy.reset(0)
    acts = [policy.act(o, {}) for o in observations]
    for k in range(7):
        np.testing.assert_array_equal(acts[k], policy.mlp.action(observations[3 * (k // 3)]))
    policy.reset(1)
    np.testing.assert_array_equal(policy.act(observations[5], {}),
                                  policy.mlp.action(observations[5]))


@pytest.mark.parametrize("scenario, k", [("head_on", 1), ("crossing", 4), ("six_agents", 4),
                                         ("circle", 2)])
def test_extended_observation_rebuilt_from_info_matches_env(scenario, k):
    env = parallel_env(scenario=scenario, observation="extended", n_neighbours=k,
                       max_cycles=300)
    obs, infos = env.reset(seed=3)
    policies = {a: make_policy("orca") for a in env.possible_agents}
    for p in policies.values():
        p.reset(0)
    checked = 0
    while env.agents:
        for a in env.agents:
            rebuilt = extended_observation(obs[a][:26], infos[a], k)
            np.testing.assert_allclose(rebuilt, obs[a], atol=1e-5)
            checked += 1
        obs, _, _, _, infos = env.step({a: policies[a].act(obs[a], infos[a])
                                        for a in env.agents})
    assert checked >= 300


def test_paper_observation_policy_and_wrong_shapes(tmp_path):
    rng = np.random.default_rng(3)
    weights, biases = random_mlp(rng, (26, 8, 3))
    path = save_mlp_npz(tmp_path / "paper.npz", weights, biases,
                        spec(dim=26, k=0, kind="paper"))
    policy = load_learned_policy(path)
    assert policy.act(np.zeros(26, np.float32), {}).shape == (3,)
    with pytest.raises(ValueError, match="26-dim 'paper'"):
        policy.act(np.zeros(33, np.float32), {})


def test_learned_spec_drives_a_benchmark_episode(model):
    path = model[0]
    env = parallel_env(scenario="head_on", max_cycles=200)
    policies = {"walker_0": make_policy(f"learned:{path}"), "walker_1": make_policy("straight")}
    assert policies["walker_0"].name == "learned:policy.npz"
    record = run_episode(env, policies, seed=0)
    assert record.steps == 200
    assert np.isfinite(record.actions[:, 0]).all()
    assert record.policy_names["walker_0"] == "learned:policy.npz"


def _rewrite(path, out, mutate):
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    mutate(arrays)
    with open(out, "wb") as fh:
        np.savez(fh, **arrays)
    return out


def _spec_edit(**changes):
    def mutate(arrays):
        s = json.loads(str(arrays["spec"]))
        s.update(changes)
        arrays["spec"] = np.array(json.dumps(s))
    return mutate


@pytest.mark.parametrize("case, match", [
    ("missing", "no such file"),
    ("garbage", "not a readable .npz"),
    ("truncated", "not a readable .npz"),
    ("pickled", "not a readable .npz"),
    ("no_spec", "no 'spec'"),
    ("spec_not_json", "not JSON"),
    ("wrong_format", "format is"),
    ("wrong_version", "format version 99"),
    ("bad_shape", "inconsistent contents"),
    ("bad_activation", "activation"),
    ("nan_weight", "finite"),
    ("sb3_zip", "pickled objects"),
])
def test_bad_files_raise_value_error_naming_the_file(model, tmp_path, case, match):
    good = model[0]
    bad = tmp_path / f"{case}.npz"
    if case == "garbage":
        bad.write_bytes(b"\x00not a model" * 50)
    elif case == "truncated":
        data = good.read_bytes()
        bad.write_bytes(data[:len(data) // 2])
    elif case == "pickled":
        np.savez(bad, spec=np.array([{"format": FORMAT}], dtype=object))
    elif case == "no_spec":
        _rewrite(good, bad, lambda a: a.pop("spec"))
    elif case == "spec_not_json":
        _rewrite(good, bad, lambda a: a.update(spec=np.array("{not json")))
    elif case == "wrong_format":
        _rewrite(good, bad, _spec_edit(format="something-else"))
    elif case == "wrong_version":
        _rewrite(good, bad, _spec_edit(version=99))
    elif case == "bad_shape":
        _rewrite(good, bad, lambda a: a.update(W1=a["W1"][:, :-1]))
    elif case == "bad_activation":
        _rewrite(good, bad, _spec_edit(activation="gelu"))
    elif case == "nan_weight":
        def poison(a):
            a["b0"] = a["b0"].copy()
            a["b0"][0] = np.nan
        _rewrite(good, bad, poison)
    elif case == "sb3_zip":
        bad = tmp_path / "model.zip"
        with zipfile.ZipFile(bad, "w") as zf:
            zf.writestr("data", "{}")
    elif case == "missing":
        bad = tmp_path / "nothing.npz"
    with pytest.raises(ValueError, match=match) as err:
        load_learned_policy(bad)
    assert str(bad) in str(err.value)
    with pytest.raises(ValueError):
        make_policy(f"learned:{bad}")


def test_saved_spec_is_complete(model):
    _, s = read_mlp_npz(model[0])
    assert s["format"] == FORMAT and s["version"] == VERSION
    assert s["layers"] == [33, 16, 16, 3]
    assert s["training"] == {"note": "test"}


def test_loading_and_acting_need_no_torch(model):
    code = ("import sys, numpy as np\n"
            "from policies.learned import load_learned_policy\n"
            f"p = load_learned_policy({str(model[0])!r})\n"
            "p.act(np.zeros(33, np.float32), {})\n"
            "bad = [m for m in ('torch', 'stable_baselines3', 'ray') if m in sys.modules]\n"
            "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)


def test_shipped_ppo_loads_and_drives_walkers_without_torch():
    """``ppo`` is the packaged crowd policy: it loads by name and drives every walker of an
    episode with torch, Stable-Baselines3 and Ray unimportable."""
    code = ("import sys\n"
            "for m in ('torch', 'stable_baselines3', 'ray'):\n"
            "    sys.modules[m] = None  # any import of them raises ImportError\n"
            "import numpy as np\n"
            "from policies.registry import make_policy, parse_spec\n"
            "from policies.rollout import run_episode\n"
            "from recursive_crowd_env import parallel_env\n"
            "env = parallel_env(scenario='six_agents', max_cycles=200)\n"
            "entries = parse_spec('ppo', len(env.possible_agents))\n"
            "policies = {a: make_policy(e) for a, e in zip(env.possible_agents, entries)}\n"
            "assert {p.name for p in policies.values()} == {'ppo'}\n"
            "record = run_episode(env, policies, seed=5)\n"
            "assert record.error is None and record.steps > 0\n"
            "acted = record.actions[record.active[:-1]]\n"
            "assert np.isfinite(acted).all() and np.abs(acted).sum() > 0\n"
            "training = policies['walker_0'].spec['training']\n"
            "assert training['script'] == 'benchmarks.train.ppo_crowd', training\n"
            "assert not training['smoke'], 'the shipped policy is a smoke run'\n")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)
