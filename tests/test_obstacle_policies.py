"""The policies with static obstacles: ORCA crosses the corridor and the doorway without a
contact, social force and the reference agents' plan check keep away from walls, and the
benchmark measures obstacle contacts and door throughput from the records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.metrics import door_throughput, episode_metrics
from policies.baselines.orca import orca_velocity
from policies.baselines.social_force import border_repulsion
from policies.history import Window
from policies.obstacle_constraints import ObstacleConstraint
from policies.registry import make_policy
from policies.rollout import EpisodeRecord, run_episode
from recursive_crowd_env import parallel_env

# The wall x = 1, y in [-1, 1], as its edge facing the origin: from (1, 1) to (1, -1).
WALL = np.array([[[1.0, -1.0], [1.0, 1.0], [1.0, -1.0], [1.0, 1.0]]])


@pytest.mark.parametrize("scenario, seed", [("corridor", 0), ("doorway", 1)])
def test_orca_crosses_without_collision_or_obstacle_contact(scenario, seed):
    env = parallel_env(scenario=scenario)
    record = run_episode(env, {a: make_policy("orca") for a in env.possible_agents}, seed=seed)
    metrics = episode_metrics(record)
    assert metrics["collision"] == 0.0 and metrics["obstacle_collision"] == 0.0
    assert metrics["success"] == 1.0
    assert metrics["throughput"] > 0.5


def test_orca_stops_short_of_a_wall_it_is_told_to_walk_into():
    position, velocity = np.zeros(2), np.array([1.0, 0.0])
    for _ in range(300):
        velocity = orca_velocity(position, velocity, np.array([1.0, 0.0]), np.zeros((0, 2)),
                                 np.zeros((0, 2)), obstacle_edges=WALL, max_speed=1.0)
        position = position + 0.01 * velocity
    assert 1.0 - position[0] >= 0.25 + 0.1 - 1e-3  # the radius and the obstacle margin
    free = orca_velocity(np.zeros(2), np.zeros(2), np.array([1.0, 0.0]), np.zeros((0, 2)),
                         np.zeros((0, 2)), max_speed=1.0)
    np.testing.assert_allclose(free, [1.0, 0.0])


def test_orca_slides_along_a_wall_met_at_an_angle():
    velocity = orca_velocity(np.array([0.6, 0.0]), np.array([0.7, 0.7]), np.array([0.7, 0.7]),
                             np.zeros((0, 2)), np.zeros((0, 2)), obstacle_edges=WALL,
                             max_speed=1.0)
    assert velocity[0] < 0.2 and velocity[1] > 0.6


def test_social_force_walls_push_away_and_fade_with_distance():
    near = border_repulsion(np.array([0.7, 0.0]), np.array([[1.0, 0.0]]))
    far = border_repulsion(np.array([-0.5, 0.0]), np.array([[1.0, 0.0]]))
    assert near[0] < 0 and abs(near[1]) < 1e-12
    assert abs(near[0]) > 100 * abs(far[0])
    np.testing.assert_allclose(abs(near[0]), 10.0 / 0.2 * math.exp(-0.3 / 0.2))


def test_a_plan_into_a_wall_is_not_clear():
    window = Window(steps=np.zeros(1), positions=np.zeros((1, 2)), headings=np.zeros(1),
                    velocities=np.array([[1.0, 0.0]]), trunk_velocities=np.zeros((1, 3)),
                    joints=np.zeros((1, 20)))
    constraint = ObstacleConstraint(WALL, margin=0.0)
    forward = np.tile([1.0, 0.0, 0.0], (150, 1))
    aside = np.tile([0.0, 0.5, 0.0], (150, 1))
    gaps = constraint.bound(window, np.stack([forward, aside]), np.array([5.0, 5.0]))
    assert gaps[0] < 0.5 and gaps[1] > 1.0


def test_door_throughput_counts_first_crossings_per_second():
    t = np.arange(0, 301) * 0.01
    # three walkers crossing x = 0 at t = 1, 1.5 and 2 s, one turning back and crossing again
    x = np.stack([t - 1.0, t - 1.5, t - 2.0, np.where(t < 1.2, t - 1.1, 1.3 - t)], axis=1)
    positions = np.stack([x, np.zeros_like(x)], axis=-1)
    active = np.ones(x.shape, dtype=bool)
    rate = door_throughput(positions, active, [((0.0, -1.0), (0.0, 1.0))], 0.01)
    assert rate == pytest.approx(3 / 1.0, rel=0.05)  # four walkers, first crossings 1.0-2.0 s
    assert math.isnan(door_throughput(positions, active, [], 0.01))


def test_records_without_obstacles_keep_their_keys_and_with_them_round_trip():
    env = parallel_env(scenario="head_on", max_cycles=20)
    record = run_episode(env, {a: make_policy("straight") for a in env.possible_agents}, seed=0)
    assert not {"obstacles", "doors", "obstacle_contacts"} & set(record.to_dict())
    env = parallel_env(scenario="doorway", max_cycles=20)
    record = run_episode(env, {a: make_policy("straight") for a in env.possible_agents}, seed=0)
    again = EpisodeRecord.from_json(record.to_json())
    assert again.obstacles == record.obstacles and len(again.obstacles) == 2
    assert again.doors == record.doors


def test_a_policy_trained_with_the_range_scan_loads_and_acts_on_the_scan(tmp_path):
    from benchmarks.train.export import export_npz
    from policies.learned import load_learned_policy

    k, rays = 1, 8
    env = parallel_env(scenario="corridor", observation="extended", n_neighbours=k,
                       n_rays=rays)
    dim = env.observation_space("walker_0").shape[0]
    assert dim == 26 + 2 + 5 * k + rays
    rng = np.random.default_rng(0)
    weights = [rng.normal(size=(16, dim)), rng.normal(size=(3, 16))]
    biases = [np.zeros(16), np.zeros(3)]
    path = export_npz(tmp_path / "policy.npz", weights, biases, "tanh", n_neighbours=k,
                      action_repeat=1, network_low=-np.ones(3), network_high=np.ones(3),
                      training={}, n_rays=rays, max_range=5.0)
    policy = load_learned_policy(path)
    observations, infos = env.reset(seed=0)
    action = policy.act(observations["walker_0"], infos["walker_0"])
    assert action.shape == (3,) and np.all(np.isfinite(action))
    with pytest.raises(ValueError, match="n_rays=8"):
        policy.act(observations["walker_0"][:26], infos["walker_0"])
