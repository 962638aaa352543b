"""Property-based tests of the reference policies and of the HMM kernels they rest on.

- From reachable states (a random-action warm-up during which the policy already watches, then
  the policy in control) every reference policy returns a finite float32 action of shape (3,)
  that the environment accepts, and publishes a JSON-serialisable explanation (or None).
- ``forward_loglik``, ``viterbi_all`` and ``viterbi`` stay finite on windows far from every
  primitive, with random masks and lengths, on the shipped library and on a one-primitive
  library (``library.subset([0])``); ``viterbi_all``, ``viterbi``, ``forward_loglik`` and
  ``recognise`` also where the emissions overflow (|x| up to 1.8e308, even in a single frame:
  scores LOG_ZERO, valid state paths), on both kernel backends.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from policies.primitives import kernels as K
from policies.primitives import load_default_library
from policies.primitives.library import LOG_ZERO
from policies.registry import make_policy
from recursive_crowd_env import parallel_env

from .conftest import BACKENDS

REFERENCE = ["straight", "level:0", "level:1", "level:2", "level:3", "estimating",
             "estimating:bayes", "social_force", "orca"]

SCENES = [
    ("head_on", None),
    ("crossing", None),
    ("six_agents", None),
    ("random", {"n_agents": 4}),
    ("custom", {"starts": [[-0.25, 0.0], [0.26, 0.0], [0.0, 1.5]],
                "goals": [[4.0, 0.0], [-4.0, 0.0], [0.0, -4.0]],
                "headings": [0.0, math.pi, -math.pi / 2], "speeds": [1.0, 1.3, 0.8],
                "initial_speeds": [2.0, 0.0, 1.0]}),
]

warm_action = st.tuples(*(st.sampled_from([-3.0, -0.5, 0.0, 0.5, 2.0, 3.0])
                          | st.floats(-3, 3) for _ in range(3)))


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scene=st.sampled_from(SCENES), entries=st.lists(st.sampled_from(REFERENCE), min_size=1,
                                                         max_size=3),
       seed=st.integers(0, 2**31 - 1), warmup=st.integers(0, 80),
       warm_actions=st.lists(warm_action, min_size=1, max_size=4),
       control=st.integers(1, 150))
def test_reference_policies_act_finitely_from_reachable_states(scene, entries, seed, warmup,
                                                                warm_actions, control):
    name, kwargs = scene
    env = parallel_env(scenario=name, scenario_kwargs=kwargs, max_cycles=warmup + control)
    agents = env.possible_agents
    policies = {a: make_policy(entries[i % len(entries)]) for i, a in enumerate(agents)}
    obs, infos = env.reset(seed=seed)
    for i, a in enumerate(agents):
        policies[a].reset(seed + i)
    for t in range(warmup + control):
        if not env.agents:
            break
        actions = {}
        for k, a in enumerate(env.agents):
            act = policies[a].act(obs[a], infos[a])
            assert isinstance(act, np.ndarray), (a, type(act))
            assert act.shape == (3,) and act.dtype == np.float32, (a, act.shape, act.dtype)
            assert np.isfinite(act).all(), (policies[a].name, t, act)
            explanation = getattr(policies[a], "explanation", None)
            if explanation is not None:
                json.dumps(explanation, allow_nan=True)
            if t < warmup:
                actions[a] = np.array(warm_actions[(t // 10 + k) % len(warm_actions)])
            else:
                actions[a] = act
        obs, _, _, _, infos = env.step(actions)
    env.close()


@pytest.fixture(scope="module")
def libraries():
    lib = load_default_library()
    return {"default": lib, "one": lib.subset([0])}


magnitude = st.sampled_from([0.0, 1.0, 1e3, 1e6, 1e12, 1e50, 1e100, -1e100])


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(which=st.sampled_from(["default", "one"]), n_frames=st.integers(1, 60),
       offset=magnitude, scale=st.sampled_from([0.0, 1.0, 1e3]), seed=st.integers(0, 1000),
       masked=st.sampled_from([None, "dims", "frames"]),
       start=st.sampled_from(["uniform", "first"]))
def test_hmm_kernels_stay_finite_far_from_every_primitive(libraries, which, n_frames, offset,
                                                          scale, seed, masked, start):
    lib = libraries[which]
    rng = np.random.default_rng(seed)
    x = offset + scale * rng.normal(size=(n_frames, lib.n_dims))
    mask = None
    if masked == "dims":
        mask = rng.random(lib.n_dims) < 0.5
        mask[rng.integers(lib.n_dims)] = True
    elif masked == "frames":
        mask = rng.random((n_frames, lib.n_dims)) < 0.5
        mask[:, 0] = True
    f = K.forward_loglik(lib, x, mask=mask, start=start)
    v, last = K.viterbi_all(lib, x, mask=mask, start=start)
    assert f.shape == v.shape == (lib.n_primitives,)
    assert np.isfinite(f).all() and np.isfinite(v).all()
    assert ((last >= 0) & (last < lib.n_states)).all()
    m = int(rng.integers(lib.n_primitives))
    logprob, states = K.viterbi(lib, m, x, mask=mask, start=start)
    assert np.isfinite(logprob)
    assert states.shape == (n_frames,)
    assert ((states >= 0) & (states < lib.n_states)).all()
    assert np.all(np.diff(states) >= 0), "left-to-right: states never go back"


HUGE = [1e150, 1e160, 1e200, 1.7e308, -1.7e308]


def _valid_path(states, n_frames, n_states):
    assert states.shape == (n_frames,)
    assert ((states >= 0) & (states < n_states)).all(), states
    assert np.all(np.diff(states) >= 0), "left-to-right: states never go back"


@pytest.mark.parametrize("backend", BACKENDS, indirect=True)
@pytest.mark.parametrize("which", ["default", "one"])
def test_hmm_viterbi_finite_for_huge_finite_windows(libraries, which, backend):
    """Windows so far from every primitive that ``(x - mean)^2`` overflows (|x| > ~1.3e154:
    emissions -inf, or NaN near 1.8e308), or whose scores fall below LOG_ZERO (1e150): the
    Viterbi scores are LOG_ZERO, as forward_loglik's and recognise's are, and the state paths
    stay valid (they used to step to state -1 through the LOG_ZERO padding in front of state
    0)."""
    lib = libraries[which]
    rng = np.random.default_rng(7)
    windows = [np.full((n, lib.n_dims), value) for value in HUGE for n in (1, 2, 20)]
    # one absurd frame in the middle of a window drawn from a primitive
    states = np.sort(rng.integers(0, lib.n_states, 40))
    x = lib.means[0, states] + rng.normal(size=(40, lib.n_dims)) * np.sqrt(
        lib.variances[0, states])
    x[20] = 1e160
    windows.append(x)
    for x in windows:
        n = x.shape[0]
        for start in ("uniform", "first"):
            with np.errstate(all="ignore"):
                v, last = K.viterbi_all(lib, x, start=start)
                f = K.forward_loglik(lib, x, start=start)
                found = K.recognise(lib, x, start=start)
                paths = [K.viterbi(lib, m, x, start=start) for m in (0, lib.n_primitives - 1)]
            assert np.isfinite(v).all(), (x[0, 0], n, start, v)
            assert (v == LOG_ZERO).all(), (x[0, 0], n, start, v)
            assert (f == LOG_ZERO).all(), (x[0, 0], n, start, f)
            assert found.primitive == 0 and found.loglik == found.viterbi == LOG_ZERO
            _valid_path(found.states, n, lib.n_states)
            assert ((last >= 0) & (last < lib.n_states)).all()
            for logprob, path in paths:
                assert logprob == LOG_ZERO, (x[0, 0], n, start, logprob)
                _valid_path(path, n, lib.n_states)


@pytest.mark.parametrize("backend", BACKENDS, indirect=True)
def test_hmm_viterbi_unchanged_on_real_windows(libraries, backend):
    """The floor touches nothing on windows drawn from the primitives: the Viterbi scores are
    far above LOG_ZERO and equal the max over states of the raw max-plus recursion."""
    lib = libraries["default"]
    rng = np.random.default_rng(3)
    for m in (0, 57, lib.n_primitives - 1):
        states = np.sort(rng.integers(0, lib.n_states, 100))
        x = lib.means[m, states] + rng.normal(size=(100, lib.n_dims)) * np.sqrt(
            lib.variances[m, states])
        v, last = K.viterbi_all(lib, x)
        blocks = [K.emissions(lib, x)._aug]
        raw = K._viterbi_delta(blocks, lib.log_advance_rel, -np.log(lib.n_states)) - lib.log_stay
        np.testing.assert_array_equal(v, raw.max(axis=0))
        assert (v > -1e12).all()
        logprob, path = K.viterbi(lib, m, x)
        assert logprob == pytest.approx(v[m], rel=1e-12) and path[-1] == last[m]
        _valid_path(path, 100, lib.n_states)


_NUMBA = pytest.mark.skipif(not K._load_numba(), reason="numba is not installed")


@pytest.mark.parametrize("backend, which, n_frames, value", [
    ("numpy", "default", 1, 1e160),
    ("numpy", "default", 1, 1.7e308),
    pytest.param("numba", "default", 1, 1e160, marks=_NUMBA),
    pytest.param("numba", "default", 1, 1.7e308, marks=_NUMBA),
    ("numpy", "one", 20, 1e160),
    pytest.param("numba", "one", 20, 1e160, marks=_NUMBA),
    ("numpy", "default", 1, 1e150),
    ("numpy", "one", 1, -1.7e308),
], indirect=["backend"])
def test_hmm_forward_and_recognise_finite_for_huge_windows(libraries, backend, which,
                                                           n_frames, value):
    """forward_loglik of a single frame whose emissions overflow (|x| >~ 1.3e154) used to be
    NaN (no recursion step, so the LOG_ZERO padding never took over) and recognise then
    returned a NaN log-likelihood or failed (argmax of an empty candidate set near 1.8e308);
    on the numpy backend recognise's log-space forward (<= 16 candidates) was NaN on such
    windows of any length. Both are now floored at LOG_ZERO, like the Viterbi scores, and
    recognise stays the argmax of forward_loglik (the first primitive among the ties)."""
    lib = libraries[which]
    x = np.full((n_frames, lib.n_dims), value)
    with np.errstate(all="ignore"):
        f = K.forward_loglik(lib, x)
        found = K.recognise(lib, x)
        v, _ = K.viterbi_all(lib, x)
    assert np.isfinite(f).all() and np.isfinite(found.loglik)
    assert (f == LOG_ZERO).all(), f
    assert found.primitive == int(np.argmax(f)) == 0
    assert found.loglik == found.viterbi == LOG_ZERO
    np.testing.assert_array_equal(found.viterbi_scores, v)
    _valid_path(found.states, n_frames, lib.n_states)
