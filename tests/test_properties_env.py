"""Property-based tests of the environment: random scenarios, their parameters (defaults and
values anywhere within their declared bounds, often at a bound), agent counts, seeds and action
sequences (at, beyond and far beyond the bounds, zero), walkers spawned touching.

Promises checked at every step of every generated episode:

- construction and reset raise nothing but the documented ``ValueError``; stepping with any
  finite (3,) action raises nothing;
- every observation is finite and inside the observation space, every reward and ``state()``
  finite;
- no walker leaves the world (its centre stays inside the walls at +-half_size, by at least a
  walker radius give or take 1 cm);
- no walker tunnels through another: live centres stay more than 0.4 m apart;
- collisions are counted consistently: a new collision is reported only for a pair whose centres
  are now < 0.5 m apart, both walkers report it, each walker's ``collisions`` count grows by the
  number of its new collisions, and a pair that was released (> 0.52 m) and is now < 0.5 m is
  always reported.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from recursive_crowd_env import parallel_env
from recursive_crowd_env.constants import (
    ACTION_HIGH,
    ACTION_LOW,
    COLLISION_DISTANCE,
    WALKER_RADIUS,
)
from recursive_crowd_env.physics import CONTACT_RELEASE_MARGIN
from recursive_crowd_env.scenarios import SCENARIOS, make_scenario
from recursive_crowd_env.scenarios.base import Number, Range
from recursive_crowd_env.scenarios.random import _min_size

SETTINGS = settings(max_examples=120, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

EDGE_VALUES = sorted({0.0, -0.0, *map(float, ACTION_LOW), *map(float, ACTION_HIGH),
                      *(float(v) * 1.0001 for v in ACTION_LOW),
                      *(float(v) * 1.0001 for v in ACTION_HIGH),
                      1e3, -1e3, 1e30, -1e30, 3.4e38, -3.4e38, 1.7e308, -1.7e308, 5e-324})
action_value = st.one_of(st.sampled_from(EDGE_VALUES),
                         st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False))


@st.composite
def custom_kwargs(draw):
    """A ``custom`` layout: 1-6 walkers inside the walls, some spawned touching another."""
    n = draw(st.integers(1, 6))
    half = draw(st.floats(2.0, 6.0))
    inner = half - WALKER_RADIUS - 0.1
    coord = st.floats(-inner, inner)
    starts: list[tuple[float, float]] = []
    for _ in range(40):
        if len(starts) == n:
            break
        if starts and draw(st.booleans()):  # touching a walker already placed
            base = starts[draw(st.integers(0, len(starts) - 1))]
            angle = draw(st.floats(-math.pi, math.pi))
            gap = COLLISION_DISTANCE + draw(st.floats(1e-6, 0.02))
            p = (base[0] + gap * math.cos(angle), base[1] + gap * math.sin(angle))
        else:
            p = (draw(coord), draw(coord))
        if max(abs(p[0]), abs(p[1])) > inner:
            continue
        if all(math.hypot(p[0] - q[0], p[1] - q[1]) >= COLLISION_DISTANCE for q in starts):
            starts.append(p)
    n = len(starts)
    goals = [(draw(coord), draw(coord)) for _ in range(n)]
    kw = {"starts": [list(p) for p in starts], "goals": [list(g) for g in goals],
          "speeds": [draw(st.floats(0.1, 2.0)) for _ in range(n)], "half_size": half}
    if draw(st.booleans()):
        kw["headings"] = [draw(st.floats(-10.0, 10.0)) for _ in range(n)]
    if draw(st.booleans()):
        # zero and the fastest speed the scenario allows (custom refuses outside [0, 2] m/s)
        kw["initial_speeds"] = [draw(st.sampled_from([0.0, 2.0]) | st.floats(0.0, 2.0))
                                for _ in range(n)]
    return kw


def _value_inside(draw, check, values):
    """A value inside a :class:`Number` or :class:`Range` check's bounds, often at a bound."""
    lo, hi = check.limits(values)
    if isinstance(check, Number) and check.integer:
        return draw(st.integers(math.ceil(lo), math.floor(hi)))
    inside = st.sampled_from([lo, hi]) | st.floats(lo, hi)
    if isinstance(check, Range):
        return tuple(sorted((draw(inside), draw(inside))))
    if check.open_low:
        inside = st.sampled_from([hi]) | st.floats(lo, hi, exclude_min=True)
    return draw(inside)


@st.composite
def scenario_params(draw, name, count=None):
    """Parameters of scenario ``name``: each its default or drawn within its declared bounds
    (``count``: the range of ``n_agents``, kept small for speed)."""
    values = {}
    for key, param in SCENARIOS[name].params.items():
        values[key] = param.default
        if key == "n_agents":
            values[key] = draw(st.integers(*count))
        elif key == "size":  # random's: None (its default) or a side the walkers fit in
            if draw(st.booleans()):
                values[key] = draw(st.floats(_min_size(values), 40.0, exclude_min=True))
        elif isinstance(param.check, Number | Range) and (
                param.check(param.default, values) is not None or draw(st.booleans())):
            # (a bound that depends on an earlier parameter may exclude the default)
            values[key] = _value_inside(draw, param.check, values)
    return values


@st.composite
def episodes(draw):
    name = draw(st.sampled_from(["head_on", "crossing", "paper_case1", "six_agents", "circle",
                                 "random", "custom", "custom"]))
    if name == "custom":
        scenario_kwargs = draw(custom_kwargs())
    else:
        counts = {"circle": (2, 12), "random": (1, 9)}
        scenario_kwargs = draw(scenario_params(name, counts.get(name)))
    env_kwargs = {
        "scenario": name, "scenario_kwargs": scenario_kwargs,
        "max_cycles": draw(st.integers(1, 150)),
        "observation": draw(st.sampled_from(["paper", "extended"])),
        "partner_frame": draw(st.sampled_from(["trunk", "reference"])),
        "n_neighbours": draw(st.integers(0, 5)),
        "terminate_on_collision": draw(st.booleans()),
    }
    n = make_scenario(name, scenario_kwargs).n_agents()
    segments = draw(st.lists(
        st.tuples(st.integers(1, 40),
                  st.lists(st.tuples(action_value, action_value, action_value),
                           min_size=n, max_size=n)),
        min_size=1, max_size=5))
    seed = draw(st.integers(0, 2**32 - 1))
    return env_kwargs, seed, segments


def _check_step(env, obs, infos, prev, half_size):
    space = env.observation_space(env.possible_agents[0])
    for a, o in obs.items():
        assert o.shape == space.shape and o.dtype == np.float32, a
        assert np.isfinite(o).all(), (a, o)
        assert space.contains(o), (a, o[(o < space.low) | (o > space.high)])
    names = list(infos)
    pos = {a: np.asarray(infos[a]["position"], float) for a in names}
    limit = half_size - WALKER_RADIUS + 0.01
    for a in names:
        assert np.isfinite(pos[a]).all()
        assert np.all(np.abs(pos[a]) <= limit), (a, pos[a], half_size)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            d = float(np.hypot(*(pos[a] - pos[b])))
            assert d > 0.4, f"{a} and {b} centres {d:.3f} m apart: tunnelling"
            reported = b in infos[a]["new_collisions"]
            assert reported == (a in infos[b]["new_collisions"]), (a, b)
            if reported:
                assert d < COLLISION_DISTANCE + 1e-9, f"{a}-{b} reported at {d} m"
            before = prev["dist"].get((a, b))
            if (before is not None and before > COLLISION_DISTANCE + CONTACT_RELEASE_MARGIN
                    + 1e-9 and d < COLLISION_DISTANCE - 1e-9):
                assert reported, f"{a}-{b} went from {before} to {d} m unreported"
    for a in names:
        grew = infos[a]["collisions"] - prev["count"].get(a, 0)
        assert grew == len(infos[a]["new_collisions"]), (a, grew, infos[a]["new_collisions"])
        assert set(infos[a]["new_collisions"]) <= set(names)
    prev["count"] = {a: infos[a]["collisions"] for a in names}
    prev["dist"] = {(a, b): float(np.hypot(*(pos[a] - pos[b])))
                    for i, a in enumerate(names) for b in names[i + 1:]}


def run_checked(env_kwargs, seed, segments):
    try:
        env = parallel_env(**env_kwargs)
        obs, infos = env.reset(seed=seed)
    except ValueError:
        return None  # documented: e.g. a scenario that cannot place its walkers
    half = env.layout.half_size
    prev = {"count": {}, "dist": {}}
    _check_step(env, obs, infos, prev, half)
    steps = 0
    for repeat, actions in segments:
        for _ in range(repeat):
            if not env.agents:
                return steps
            act = {a: np.array(actions[env.possible_agents.index(a)], dtype=np.float64)
                   for a in env.agents}
            obs, rewards, terms, truncs, infos = env.step(act)
            steps += 1
            assert all(math.isfinite(r) for r in rewards.values()), rewards
            assert set(obs) == set(rewards) == set(terms) == set(truncs) == set(infos)
            assert np.isfinite(env.state()).all()
            _check_step(env, obs, infos, prev, half)
    env.close()
    return steps


@SETTINGS
@given(episodes())
def test_random_episodes_keep_every_promise(case):
    run_checked(*case)


@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(n_pairs=st.integers(1, 3), speed=st.sampled_from([0.0, 1.0, 2.0]) | st.floats(0, 2),
       push=st.sampled_from([2.0, 1e6]), seed=st.integers(0, 100))
def test_walkers_spawned_touching_and_driven_into_each_other(n_pairs, speed, push, seed):
    """Pairs spawned exactly in contact, facing each other, at full speed into each other."""
    starts, goals, headings = [], [], []
    for k in range(n_pairs):
        y = 2.0 * k
        starts += [[-0.25, y], [0.25 + 1e-9, y]]
        goals += [[4.0, y], [-4.0, y]]
        headings += [0.0, math.pi]
    kw = {"starts": starts, "goals": goals, "headings": headings,
          "speeds": [1.0] * len(starts), "initial_speeds": [speed] * len(starts)}
    segments = [(120, [(push, 0.0, 0.0)] * len(starts))]
    assert run_checked({"scenario": "custom", "scenario_kwargs": kw, "max_cycles": 120},
                       seed, segments) == 120


def test_walker_driven_into_the_wall_at_full_speed_stays_inside():
    kw = {"starts": [[0.0, 0.0]], "goals": [[-1.5, 1.5]], "headings": [0.0],
          "speeds": [1.0], "initial_speeds": [2.0], "half_size": 2.0}
    segments = [(300, [(3.4e38, 1e30, 0.0)])]
    assert run_checked({"scenario": "custom", "scenario_kwargs": kw, "max_cycles": 300}, 0,
                       segments) == 300


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise_value_error(bad):
    env = parallel_env(scenario="head_on")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step({a: np.array([bad, 0.0, 0.0]) for a in env.agents})


def test_extreme_initial_speed_is_refused():
    # Found by the property tests: a walker spawned at 1000 m/s left the walled world.
    kw = {"starts": [[0.0, 0.0]], "goals": [[3.0, 0.0]], "speeds": [1.0],
          "initial_speeds": [1000.0], "half_size": 5.0}
    with pytest.raises(ValueError, match="initial_speeds"):
        parallel_env(scenario="custom", scenario_kwargs=kw)
    kw = {"starts": [[0.0, 0.0]], "goals": [[3.0, 0.0]], "speeds": [2.0],
          "initial_speeds": [2.0], "half_size": 5.0}
    run_checked({"scenario": "custom", "scenario_kwargs": kw, "max_cycles": 300}, 0,
                [(300, [(0.0, 0.0, 0.0)])])


@pytest.mark.parametrize("initial", [0.0, 1.0])
def test_coincident_starts_are_pushed_apart(initial):
    """``custom`` accepts overlapping starts (it does not check them); physics separates the
    discs within half a second, reporting one collision, with every observation finite."""
    kw = {"starts": [[0.0, 0.0], [0.0, 0.0]], "goals": [[3.0, 0.0], [-3.0, 0.0]],
          "initial_speeds": [initial, initial]}
    env = parallel_env(scenario="custom", scenario_kwargs=kw, max_cycles=100)
    env.reset(seed=0)
    for _ in range(50):
        obs, _, _, _, infos = env.step({a: np.zeros(3) for a in env.agents})
        assert all(np.isfinite(o).all() for o in obs.values())
    d = np.hypot(*(np.subtract(infos["walker_0"]["position"], infos["walker_1"]["position"])))
    assert d > 0.4, f"still {d:.3f} m apart after 0.5 s"
    assert infos["walker_0"]["collisions"] == infos["walker_1"]["collisions"] == 1
