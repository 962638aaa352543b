"""The reference agents keep off the obstacles they sense: walking to a goal behind a wall
they go round it, a plan into a wall slides along it, and without obstacles nothing of their
commands changes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policies.base import goal_velocity
from policies.obstacle_constraints import ObstacleConstraint, obstacle_constraint
from policies.obstacle_steering import ObstacleSteering
from policies.registry import make_policy
from policies.rollout import run_episode
from recursive_crowd_env import parallel_env

# The wall x = 1, y in [-1, 1], as its edge facing the origin: from (1, 1) to (1, -1).
WALL = np.array([[[1.0, -1.0], [1.0, 1.0], [1.0, -1.0], [1.0, 1.0]]])


def walled_world(max_cycles=1000):
    """walker_0 walks from (-2, 0.1) to a goal behind the wall x = 0, |y| <= 1.5; walker_1
    walks on far beyond the sensing radius, so walker_0 has no partner."""
    return parallel_env(scenario="custom", max_cycles=max_cycles, scenario_kwargs={
        "starts": [[-2.0, 0.1], [0.0, 6.0]], "goals": [[2.5, 0.0], [0.0, 7.5]],
        "speeds": [1.0, 0.5], "obstacles": [[[0.0, -1.5], [0.0, 1.5]]]})


@pytest.mark.parametrize("spec", ["level:1", "estimating", "level:1?attention=all"])
def test_a_reference_walker_goes_round_a_wall_between_it_and_its_goal(spec):
    env = walled_world()
    record = run_episode(env, {a: make_policy(spec) for a in env.possible_agents}, seed=0)
    assert not [c for c in record.obstacle_contacts if c[1] == "walker_0"]
    assert record.goal_steps["walker_0"] is not None  # round the wall's end and on to the goal
    # the walker that walks straight at the same goal runs into the wall and stays there
    straight = run_episode(env, {a: make_policy("straight") for a in env.possible_agents},
                           seed=0)
    assert [c for c in straight.obstacle_contacts if c[1] == "walker_0"]
    assert straight.goal_steps["walker_0"] is None


def info_at(position, heading, goal, speed=1.0):
    return {"position": np.asarray(position, float), "heading": float(heading),
            "goal": np.asarray(goal, float), "preferred_speed": speed}


def test_a_command_into_a_wall_is_cut_to_what_the_walker_can_brake_from():
    steering, wall = ObstacleSteering(), ObstacleConstraint(WALL, margin=0.0)
    near = info_at([0.55, 0.0], 0.0, [3.0, 0.0])
    forward = np.array([1.0, 0.0, 0.0], dtype=np.float32)
    cut = steering.limit(forward, near, wall)
    allowed = math.sqrt(2.0 * steering.decel * (0.45 - steering.reach))
    assert cut[0] == pytest.approx(allowed, abs=1e-6) and cut[1] == pytest.approx(0.0)
    # along the wall nothing is cut; a walker pushed inside the reach steps back out
    along = np.array([0.0, 0.5, 0.0], dtype=np.float32)
    np.testing.assert_array_equal(steering.limit(along, near, wall), along)
    pushed = steering.limit(forward, info_at([0.7, 0.0], 0.0, [3.0, 0.0]), wall)
    assert pushed[0] < 0.0


def test_the_goal_command_follows_the_free_side_of_a_wall_in_the_way():
    steering, wall = ObstacleSteering(), ObstacleConstraint(WALL, margin=0.0)
    info = info_at([0.0, 0.3], 0.0, [3.0, 0.0])
    command = steering.goal_command(info, wall)
    # towards the nearer end of the wall (left, +y): a lateral step left and a turn left
    assert command[1] > 0.1 and command[2] > 0.1
    assert steering.side == 1
    # the side is kept once chosen, even where the other end is a little nearer
    again = steering.goal_command(info_at([0.0, -0.1], 0.0, [3.0, 0.0]), wall)
    assert again[1] > 0.1 and steering.side == 1


def test_without_obstacles_in_the_way_the_commands_are_the_plain_ones():
    assert obstacle_constraint({}) is None
    assert obstacle_constraint({"obstacle_edges": np.zeros((0, 4, 2))}) is None
    steering, wall = ObstacleSteering(), ObstacleConstraint(WALL, margin=0.0)
    info = info_at([0.0, 0.0], 0.3, [0.0, -3.0])  # walking away from the wall
    np.testing.assert_array_equal(steering.command(info, wall), goal_velocity(info))
    env = parallel_env(scenario="head_on", max_cycles=60)
    policies = {a: make_policy("level:1") for a in env.possible_agents}
    observations, infos = env.reset(seed=0)
    for policy in policies.values():
        policy.reset(0)
    plain = 0
    for _ in range(60):
        actions = {}
        for a in env.agents:
            actions[a] = policies[a].act(observations[a], infos[a])
            assert policies[a].obstacles is None
            if policies[a].plan is None:
                np.testing.assert_array_equal(actions[a], goal_velocity(infos[a]))
                plain += 1
        observations, _, _, _, infos = env.step(actions)
    assert plain > 0
