"""Static obstacles: no walker is ever inside one whatever it is told to do, contacts with them
are counted apart from collisions between walkers, bad obstacles and scenario parameters are
refused naming the problem, and what the walkers perceive of them is where they are."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from recursive_crowd_env import parallel_env
from recursive_crowd_env.constants import WALKER_RADIUS
from recursive_crowd_env.obstacles import ObstacleMap
from recursive_crowd_env.vector import CrowdVectorEnv
from tests.test_properties_env import action_value, scenario_params

WALLED = ["corridor", "doorway", "bottleneck", "intersection"]
BOX = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]


@st.composite
def walled_episodes(draw):
    name = draw(st.sampled_from(WALLED))
    kwargs = draw(scenario_params(name, (4 if name == "intersection" else 2, 8)))
    segments = draw(st.lists(
        st.tuples(st.integers(1, 60), st.lists(st.tuples(action_value, action_value,
                                                           action_value), min_size=8,
                                                 max_size=8)), min_size=1, max_size=4))
    return name, kwargs, draw(st.integers(0, 2**32 - 1)), segments


@settings(max_examples=20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(walled_episodes())
def test_no_walker_is_ever_inside_an_obstacle_under_extreme_actions(case):
    name, kwargs, seed, segments = case
    env = parallel_env(scenario=name, scenario_kwargs=kwargs, max_cycles=150)
    env.reset(seed=seed)
    walls = ObstacleMap(env.obstacles)
    for repeat, actions in segments:
        for _ in range(repeat):
            if not env.agents:
                return
            _, _, _, _, infos = env.step({a: np.array(actions[i % 8], dtype=float)
                                          for i, a in enumerate(env.agents)})
            pos = np.array([infos[a]["position"] for a in infos])
            if not len(pos):
                return
            assert not walls.inside(pos).any(), pos
            # pymunk resolves contacts iteratively: a disc pressed against a wall by others
            # overlaps it by a few centimetres, never more
            assert walls.clearance(pos).min() > WALKER_RADIUS - 0.05, walls.clearance(pos).min()


def test_a_walker_driven_into_a_wall_at_full_speed_stays_out_and_counts_one_contact():
    kw = {"starts": [[-2.0, 0.0]], "goals": [[2.0, 0.0]], "speeds": [2.0],
          "obstacles": [BOX], "half_size": 4.0}
    env = parallel_env(scenario="custom", scenario_kwargs=kw, max_cycles=400)
    env.reset(seed=0)
    box = ObstacleMap([BOX])
    began = touching = 0
    for _ in range(150):
        _, _, _, _, infos = env.step({"walker_0": np.array([3.4e38, 0.0, 0.0])})
        info = infos["walker_0"]
        began += info["obstacle_contact"]
        touching += info["touching_obstacle"]
        # one step at full speed into the face: 2 cm, of which pymunk undoes all but 1.5 cm
        assert box.clearance(info["position"]).min() > WALKER_RADIUS - 0.015
    # pressed against the face from first touch on: one contact, not one per step
    assert began == info["obstacle_contacts"] == 1 and touching > 50
    assert info["collisions"] == 0 and not info["new_collisions"]


def test_obstacle_contacts_are_counted_apart_from_walker_collisions():
    # Two walkers meet head on beside a wall: they collide with each other, not with it, then
    # one is pushed into the wall.
    kw = {"starts": [[-2.0, 0.0], [2.0, 0.0]], "goals": [[2.0, 0.0], [-2.0, 0.0]],
          "obstacles": [[[-3.0, 0.6], [3.0, 0.6]]], "half_size": 4.0}
    env = parallel_env(scenario="custom", scenario_kwargs=kw, max_cycles=300)
    env.reset(seed=0)
    steps = {"walker": [], "obstacle": []}
    for t in range(300):
        if not env.agents:
            break
        _, _, _, _, infos = env.step({"walker_0": np.array([1.0, 0.5, 0.0]),
                                      "walker_1": np.array([1.0, 0.0, 0.0])})
        for info in infos.values():
            if info["new_collisions"]:
                steps["walker"].append(t)
            if info["obstacle_contact"]:
                steps["obstacle"].append(t)
    assert steps["walker"] and steps["obstacle"]
    total = {a: (i["collisions"], i["obstacle_contacts"]) for a, i in infos.items()}
    assert total["walker_0"][1] >= 1 and total["walker_1"][1] == 0, total


def test_worlds_without_obstacles_report_no_obstacle_keys():
    _, infos = parallel_env(scenario="head_on").reset(seed=0)
    assert not any(k.startswith("obstacle") for k in infos["walker_0"])


@pytest.mark.parametrize("polygon, problem", [
    ([[0.0, 0.0]], "2 to 64"),
    ([[0.0, 0.0], [0.0, 0.0]], "repeat"),
    ([[0, 0], [2, 0], [1, 0.2], [2, 1], [0, 1]], "convex"),
    ([[0, 0], [1, 0], [2, 0]], "convex"),
    ([[0, 0], [1, math.nan], [1, 1]], "finite"),
    ("a box", "vertices"),
    ([[0, 0], [1e6, 0], [0, 1]], "inside the world"),
])
def test_a_bad_obstacle_is_refused_naming_it(polygon, problem):
    with pytest.raises(ValueError, match=problem) as caught:
        parallel_env(scenario="custom", scenario_kwargs={"obstacles": [BOX, polygon]})
    assert "parameter 'obstacles'" in str(caught.value) and "obstacle 1" in str(caught.value)


def test_a_start_inside_an_obstacle_is_refused():
    kw = {"starts": [[0.0, 0.0], [3.0, 0.0]], "obstacles": [BOX]}
    with pytest.raises(ValueError, match=r"starts \[0\] lie within"):
        parallel_env(scenario="custom", scenario_kwargs=kw).reset(seed=0)


@pytest.mark.parametrize("name, kwargs, key", [
    ("corridor", {"width": 0.5}, "width"),
    ("corridor", {"length": math.inf}, "length"),
    ("corridor", {"n_agents": 500}, "n_agents"),
    ("doorway", {"door_width": 0.3}, "door_width"),
    ("doorway", {"distance": math.nan}, "distance"),
    ("bottleneck", {"exit_width": 7.0}, "exit_width"),
    ("bottleneck", {"n_agents": 10_000}, "n_agents"),
    ("intersection", {"arm_length": 1.0}, "arm_length"),
    ("intersection", {"n_agents": 3}, "n_agents"),
])
def test_walled_scenario_parameters_are_bounded(name, kwargs, key):
    with pytest.raises(ValueError, match=rf"scenario {name!r}: parameter {key!r}=.* must be"):
        parallel_env(scenario=name, scenario_kwargs=kwargs)


@pytest.mark.parametrize("name", WALLED)
def test_walled_scenarios_start_every_walker_clear_of_walls_and_walkers(name):
    for seed in range(10):
        env = parallel_env(scenario=name)
        env.reset(seed=seed)
        layout = env.layout
        walls = ObstacleMap(layout.obstacles)
        for points in (layout.starts, layout.goals):
            assert walls.clearance(points).min() >= WALKER_RADIUS
        gaps = np.hypot(*(layout.starts[:, None] - layout.starts[None]).transpose(2, 0, 1))
        assert gaps[np.triu_indices(len(gaps), 1)].min() >= 0.6
        assert layout.doors


def test_nearest_obstacle_points_lie_on_the_obstacles_within_the_sensing_radius():
    kw = {"starts": [[-2.0, 0.0]], "goals": [[2.0, 1.5]], "speeds": [1.0], "obstacles": [BOX]}
    env = parallel_env(scenario="custom", scenario_kwargs=kw, sensing_radius=1.2)
    _, infos = env.reset(seed=0)
    assert len(infos["walker_0"]["obstacle_points"]) == 0  # 1.5 m to the box's left face
    env = parallel_env(scenario="custom", scenario_kwargs=kw)
    _, infos = env.reset(seed=0)
    points = infos["walker_0"]["obstacle_points"]
    np.testing.assert_allclose(points[0], [-0.5, 0.0])  # the facing edge, nearest first
    assert infos["walker_0"]["obstacle_edges"].shape == (len(points), 4, 2)


def test_range_scan_measures_the_distance_to_the_first_wall():
    kw = {"starts": [[-2.0, 0.0]], "goals": [[-2.0, 2.0]], "headings": [0.0], "speeds": [1.0],
          "obstacles": [BOX], "half_size": 4.0}
    env = parallel_env(scenario="custom", scenario_kwargs=kw, observation="extended",
                       n_neighbours=0, n_rays=4, max_range=3.0)
    obs, _ = env.reset(seed=0)
    scan = obs["walker_0"][-4:]
    # ahead the box at 1.5 m, left and right nothing within 3 m, behind the world's wall at 2 m
    np.testing.assert_allclose(scan, [1.5, 3.0, 2.0 - 0.05, 3.0], atol=1e-5)
    assert env.observation_space("walker_0").shape == (26 + 2 + 4,)


def test_the_range_scan_needs_the_extended_observation():
    with pytest.raises(ValueError, match="n_rays"):
        parallel_env(scenario="corridor", n_rays=8)


def test_the_batched_environment_refuses_obstacles_naming_why():
    with pytest.raises(ValueError, match="no obstacles"):
        CrowdVectorEnv(num_envs=2, scenario="corridor")
    with pytest.raises(ValueError, match="kinematics"):
        CrowdVectorEnv(num_envs=2, scenario="head_on", kinematics="unicycle")


def test_a_unicycle_ignores_the_lateral_action():
    env = parallel_env(scenario="head_on", kinematics="unicycle")
    env.reset(seed=0)
    for _ in range(100):
        _, _, _, _, infos = env.step({a: np.array([1.0, 0.5, 0.0]) for a in env.agents})
    assert abs(infos["walker_0"]["trunk_velocity"][1]) < 1e-9
    holonomic = parallel_env(scenario="head_on")
    holonomic.reset(seed=0)
    for _ in range(100):
        _, _, _, _, infos = holonomic.step({a: np.array([1.0, 0.5, 0.0])
                                            for a in holonomic.agents})
    assert infos["walker_0"]["trunk_velocity"][1] > 0.4
