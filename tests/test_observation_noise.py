"""observation_noise: what a walker perceives of the others is blurred; the world is not."""

import numpy as np
import pytest

import recursive_crowd_env
from recursive_crowd_env.state_vector import partner_reference

NOISE = (0.02, 0.02)


def _env(**kwargs):
    return recursive_crowd_env.parallel_env(scenario="head_on", sensing_radius=10.0, **kwargs)


def _walk(env, seed, steps=30):
    """Observations, infos and states of ``steps`` steps walking straight on."""
    obs, infos = env.reset(seed=seed)
    out = [(obs, infos, env.state())]
    for _ in range(steps):
        obs, _, _, _, infos = env.step({a: np.array([0.9, 0.0, 0.0]) for a in env.agents})
        out.append((obs, infos, env.state()))
    return out


def test_noise_changes_perceived_poses_but_not_the_world():
    exact, noisy = _walk(_env(), 5), _walk(_env(observation_noise=NOISE), 5)
    errors = []
    for (o0, i0, s0), (o1, i1, s1) in zip(exact, noisy, strict=True):
        assert np.array_equal(s0, s1)  # state() and so the physics are untouched
        for a in ("walker_0", "walker_1"):
            assert np.array_equal(i0[a]["position"], i1[a]["position"])  # own states exact
            assert np.array_equal(o0[a][:23], o1[a][:23])
            b = "walker_1" if a == "walker_0" else "walker_0"
            seen0, seen1 = i0[a]["neighbours"][b], i1[a]["neighbours"][b]
            errors.append(seen1["position"] - seen0["position"])
            assert not np.array_equal(o0[a][23:], o1[a][23:])
            assert not np.array_equal(seen0["state_vector"][23:], seen1["state_vector"][23:])
            # the velocity turns with the perceived heading and keeps its length
            assert np.linalg.norm(seen1["velocity"]) == pytest.approx(
                np.linalg.norm(seen0["velocity"]))
    errors = np.array(errors)
    assert 0.01 < errors.std() < 0.03  # of the order of the 2 cm asked for


def test_same_seed_same_noise_other_seed_other_noise():
    a = _walk(_env(observation_noise=NOISE), 11, steps=5)
    b = _walk(_env(observation_noise=NOISE), 11, steps=5)
    c = _walk(_env(observation_noise=NOISE), 12, steps=5)
    for (oa, ia, _), (ob, ib, _) in zip(a, b, strict=True):
        assert np.array_equal(oa["walker_0"], ob["walker_0"])
        assert np.array_equal(ia["walker_0"]["neighbours"]["walker_1"]["position"],
                              ib["walker_0"]["neighbours"]["walker_1"]["position"])
    assert not np.array_equal(a[1][0]["walker_0"], c[1][0]["walker_0"])


def test_observation_and_infos_describe_the_same_perceived_partner():
    env = _env(observation_noise=NOISE, partner_frame="reference")
    obs, infos = env.reset(seed=2)
    info = infos["walker_0"]
    seen = info["neighbours"][info["target"]]
    expected = partner_reference(info["start"], info["goal"], info["position"],
                                 seen["position"], seen["heading"])
    np.testing.assert_allclose(obs["walker_0"][23:], expected, atol=1e-5)


def test_zero_noise_is_exact_perception():
    exact, zero = _walk(_env(), 4, steps=3), _walk(_env(observation_noise=0.0), 4, steps=3)
    for (o0, i0, _), (o1, i1, _) in zip(exact, zero, strict=True):
        assert np.array_equal(o0["walker_1"], o1["walker_1"])
        assert np.array_equal(i0["walker_1"]["neighbours"]["walker_0"]["state_vector"],
                              i1["walker_1"]["neighbours"]["walker_0"]["state_vector"])


@pytest.mark.parametrize("bad", [-0.01, (0.02,), (0.02, float("nan")), "2cm", True])
def test_bad_noise_is_refused(bad):
    with pytest.raises(ValueError, match="observation_noise"):
        _env(observation_noise=bad)


def test_batched_environment_refuses_noise():
    from recursive_crowd_env.vector import CrowdVectorEnv

    with pytest.raises(ValueError, match="observation_noise"):
        CrowdVectorEnv(2, scenario="head_on", observation_noise=0.02)
