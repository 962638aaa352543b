"""ORCA's deadlock escape: its options are checked, a stuck walker sidesteps for the time it is
told to and no longer, a two-walker standoff in a narrow door resolves (reproducibly for a seed)
where plain ORCA holds it to the time limit, and walkers that are never stuck walk as plain
ORCA."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policies.baselines.orca import OrcaPolicy
from policies.baselines.orca_deadlock import DeadlockEscape
from policies.registry import make_policy
from policies.rollout import run_episode
from recursive_crowd_env import parallel_env


@pytest.mark.parametrize("option, value", [
    ("stuck_speed", 0.0), ("stuck_time", -1.0), ("escape_time", math.nan),
    ("escape_angle", 0.0), ("escape_angle", 270.0), ("escape_side", "up"),
    ("deadlock_escape", "yes"),
])
def test_bad_escape_options_are_refused_by_name(option, value):
    with pytest.raises(ValueError, match=option):
        OrcaPolicy(**{option: value})
    with pytest.raises(ValueError, match=option):
        make_policy(f"orca?{option}={value}")


def test_a_stuck_walker_sidesteps_for_escape_time_then_heads_for_its_goal():
    escape = DeadlockEscape(stuck_speed=0.1, stuck_time=0.5, escape_time=0.3, escape_angle=90,
                            escape_side="right", time_step=0.1)
    rng = np.random.default_rng(0)
    preferred, stopped = np.array([1.0, 0.0]), np.zeros(2)
    answers = [escape.preferred(preferred, stopped, 3.0, rng) for _ in range(10)]
    assert all(a is preferred for a in answers[:5])  # stopped for stuck_time: not yet
    for a in answers[5:8]:  # then 0.3 s to the walker's right
        np.testing.assert_allclose(a, [0.0, -1.0], atol=1e-12)
    assert all(a is preferred for a in answers[8:])
    escape.reset()
    moving = np.array([0.5, 0.0])
    assert all(escape.preferred(preferred, moving, 3.0, rng) is preferred for _ in range(20))
    assert all(escape.preferred(preferred, stopped, 0.3, rng) is preferred for _ in range(20))


def test_keeping_right_gives_way_to_a_drawn_side_when_it_brought_the_walker_no_nearer():
    escape = DeadlockEscape(stuck_time=0.1, escape_time=0.1, escape_angle=90, time_step=0.1)
    preferred, stopped = np.array([1.0, 0.0]), np.zeros(2)

    def sidesteps(rng, distances):
        answers = []
        for distance in distances:
            for _ in range(10):  # a 0.1 s sidestep after 0.1 s stopped
                answer = escape.preferred(preferred, stopped, distance, rng)
                if answer is not preferred:
                    answers.append(float(answer[1]))
                    break
        return answers

    class Counting:
        draws = 0

        def random(self):
            self.draws += 1
            return 0.1  # below one half: the left

    rng = Counting()
    # Stuck at 3 m: right. At 2 m, 1 m nearer: right again. At 1.8 m: drawn (left).
    assert sidesteps(rng, [3.0, 2.0, 1.8]) == pytest.approx([-1.0, -1.0, 1.0])
    assert rng.draws == 1


def _door_world(door_width: float):
    """Two walkers head-on through a door in a wall along x = 0, the second 5 cm off axis."""
    t, half = 0.1, 4.0
    walls = [[[-t, door_width / 2], [t, door_width / 2], [t, half], [-t, half]],
             [[-t, -half], [t, -half], [t, -door_width / 2], [-t, -door_width / 2]]]
    return parallel_env(scenario="custom", max_cycles=2000, scenario_kwargs={
        "starts": [[-1.5, 0.0], [1.5, 0.05]], "goals": [[3.0, 0.0], [-3.0, 0.05]],
        "speeds": [1.0, 1.0], "obstacles": walls, "half_size": half + 0.5,
        "doors": [[[0.0, -door_width / 2], [0.0, door_width / 2]]]})


def _episode(door_width: float, spec: str, seed: int):
    env = _door_world(door_width)
    return run_episode(env, {a: make_policy(spec) for a in env.possible_agents}, seed=seed)


def test_a_standoff_in_a_narrow_door_resolves_with_the_escape_and_not_without():
    held = _episode(1.0, "orca?deadlock_escape=false", 0)
    assert all(step is None for step in held.goal_steps.values())  # 20 s in the door
    for seed, spec in ((0, "orca"), (1, "orca"), (0, "orca?escape_side=random")):
        record = _episode(1.0, spec, seed)
        assert all(step is not None for step in record.goal_steps.values())
        assert not record.collisions and not record.obstacle_contacts
        again = _episode(1.0, spec, seed)
        np.testing.assert_array_equal(again.positions, record.positions)


def test_walkers_that_are_never_stuck_walk_as_plain_orca():
    plain = _episode(1.6, "orca?deadlock_escape=false", 0)
    escaping = _episode(1.6, "orca", 0)
    assert all(step is not None for step in plain.goal_steps.values())
    np.testing.assert_array_equal(escaping.positions, plain.positions)
    np.testing.assert_array_equal(escaping.actions, plain.actions)
