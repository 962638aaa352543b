"""Scenario parameters are bounded: a value that could put a walker outside the world, make an
observation non-finite or overflow a draw is refused at construction with a ``ValueError``
naming the scenario, the parameter, the value and the valid range."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from recursive_crowd_env import parallel_env
from recursive_crowd_env.constants import WALKER_RADIUS
from recursive_crowd_env.scenarios import SCENARIOS, make_scenario

INF = math.inf

REFUSED = [
    ("circle", {"angle_jitter": INF}, "angle_jitter"),
    ("circle", {"angle_jitter": 1.0}, "angle_jitter"),
    ("circle", {"radius": INF}, "radius"),
    ("circle", {"n_agents": 10, "radius": 0.6}, "radius"),
    ("head_on", {"distance": INF}, "distance"),
    ("head_on", {"distance": 1e9}, "distance"),
    ("head_on", {"goal_overshoot": math.nan}, "goal_overshoot"),
    ("head_on", {"lateral_offset_range": (0, INF)}, "lateral_offset_range"),
    ("head_on", {"start_offset_range": (-100, -100)}, "start_offset_range"),
    ("head_on", {"start_offset_range": (0.2, 0.1)}, "start_offset_range"),
    ("six_agents", {"jitter": INF}, "jitter"),
    ("six_agents", {"jitter": -0.1}, "jitter"),
    ("random", {"size": INF}, "size"),
    ("random", {"n_agents": 400, "size": 10.0}, "size"),
    ("random", {"min_travel": 1e9}, "min_travel"),
    ("random", {"n_agents": 10**9}, "n_agents"),
    ("custom", {"half_size": 1}, "half_size"),
    ("custom", {"half_size": INF}, "half_size"),
    ("custom", {"starts": [[-1e9, 0.0], [3.0, 0.0]]}, "starts"),
    ("crossing", {"timing_jitter": 1e9}, "timing_jitter"),
    ("crossing", {"distance": INF}, "distance"),
    ("paper_case1", {"lateral_jitter": 1e9}, "lateral_jitter"),
    ("paper_case1", {"head_on_distance": 2.0}, "head_on_distance"),
    ("paper_case1", {"crossing_at": 1e6}, "crossing_at"),
]


@pytest.mark.parametrize("name, kwargs, key", REFUSED)
def test_out_of_bounds_parameter_is_refused_naming_it(name, kwargs, key):
    value = kwargs[key]
    with pytest.raises(ValueError) as caught:
        parallel_env(scenario=name, scenario_kwargs=kwargs)
    message = str(caught.value)
    assert f"scenario {name!r}" in message
    assert f"parameter {key!r}={value!r}" in message
    assert re.search(r"must be .*[\[(]-?[\d.e+-]+, -?[\d.e+-]+\]", message), message  # the range


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_every_parameter_declares_its_bounds_and_its_default_is_inside(name):
    scenario = make_scenario(name, None)
    for key, param in SCENARIOS[name].params.items():
        assert param.check is not None, f"{name}.{key} has no check"
        assert param.check(scenario.values[key], scenario.values) is None, (name, key)


@pytest.mark.parametrize("name, kwargs", [
    ("head_on", {"distance": 200.0, "goal_overshoot": 20.0, "lateral_offset_range": (5, 5)}),
    ("head_on", {"distance": 1.0, "start_offset_range": (-0.5, -0.5),
                 "lateral_offset_range": (-5, -5)}),
    ("crossing", {"distance": 100.0, "timing_jitter": 50.0, "goal_overshoot": 50.0}),
    ("paper_case1", {"crossing_at": 10.0, "head_on_distance": 200.0, "lateral_jitter": 5.0,
                     "speed_range": (0.1, 2.0)}),
    ("six_agents", {"jitter": 0.5}),
    ("circle", {"n_agents": 2, "radius": 0.55, "angle_jitter": 1.0}),
    ("random", {"n_agents": 3, "size": 2.5, "min_separation": 0.5, "min_travel": 1.25}),
])
def test_extreme_valid_parameters_keep_walkers_and_goals_inside_the_world(name, kwargs):
    for seed in range(20):
        try:
            env = parallel_env(scenario=name, scenario_kwargs=kwargs)
        except ValueError:
            pytest.fail(f"{name} {kwargs} refused")
        env.reset(seed=seed)
        layout = env.layout
        inner = layout.half_size - WALKER_RADIUS
        assert np.all(np.abs(layout.starts) <= inner), (seed, layout.starts, layout.half_size)
        assert np.all(np.abs(layout.goals) <= inner), (seed, layout.goals, layout.half_size)
        gaps = np.hypot(*(layout.starts[:, None] - layout.starts[None]).transpose(2, 0, 1))
        assert np.all(gaps[np.triu_indices(len(gaps), 1)] >= 0.5), (seed, layout.starts)


def _check_random_layout(layout, sep, min_travel, size):
    n = layout.n_agents
    assert np.all(np.abs(layout.starts) <= size / 2) and np.all(np.abs(layout.goals) <= size / 2)
    for points in (layout.starts, layout.goals):
        gaps = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1))
        assert np.all(gaps[np.triu_indices(n, 1)] >= sep)
    assert np.all(np.hypot(*(layout.goals - layout.starts).T) >= min_travel)


@pytest.mark.parametrize("n", [100, 200])
def test_random_places_many_walkers_for_every_seed(n):
    scenario = make_scenario("random", {"n_agents": n})
    size = 2.5 * math.sqrt(n) + 4.0
    for seed in range(40):
        layout = scenario.layout(np.random.default_rng(seed))
        _check_random_layout(layout, 1.0, 3.0, size)


def test_random_at_the_edge_of_its_bounds_never_fails():
    # The smallest square the walkers may be asked to fit in, goals as far as allowed.
    from recursive_crowd_env.scenarios.random import _min_size
    for n, sep in [(1, 0.5), (2, 5.0), (30, 1.0), (150, 0.5)]:
        size = _min_size({"n_agents": n, "min_separation": sep}) * (1 + 1e-9)
        kw = {"n_agents": n, "min_separation": sep, "size": size, "min_travel": size / 2}
        scenario = make_scenario("random", kw)
        for seed in range(30):
            _check_random_layout(scenario.layout(np.random.default_rng(seed)), sep, size / 2,
                                 size)
