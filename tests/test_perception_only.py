"""A walker's infos hold only what it could perceive of its neighbours, and every policy acts
on that alone (the reference policies infer a neighbour's goal direction and speed)."""

from typing import get_type_hints

import numpy as np
import pytest

from policies.history import Track
from policies.learned import save_mlp_npz
from policies.registry import make_policy
from policies.rollout import run_episode
from recursive_crowd_env import NeighbourInfo, constants, parallel_env

PERCEIVABLE = {"position", "heading", "velocity", "yaw_rate", "trunk_velocity", "joints",
               "state_vector"}


class PerceptionChecked:
    """Passes everything to ``policy`` after checking each neighbour entry of its info holds
    exactly the perceivable keys."""

    def __init__(self, policy):
        self.policy = policy
        self.name = policy.name
        self.neighbour_entries = 0

    def reset(self, seed=None):
        self.policy.reset(seed)

    @property
    def explanation(self):
        return getattr(self.policy, "explanation", None)

    def act(self, observation, info):
        assert {"goal", "preferred_speed", "start"} <= set(info)
        for entry in info["neighbours"].values():
            assert set(entry) == PERCEIVABLE
            self.neighbour_entries += 1
        return self.policy.act(observation, info)


def test_neighbour_info_type_lists_only_perceivable_keys():
    assert set(get_type_hints(NeighbourInfo)) == PERCEIVABLE


def _learned(tmp_path):
    rng = np.random.default_rng(0)
    sizes = (26, 8, 3)
    weights = [rng.normal(size=(o, i)) / np.sqrt(i) for i, o in zip(sizes[:-1], sizes[1:],
                                                                     strict=True)]
    biases = [np.zeros(o) for o in sizes[1:]]
    spec = {"activation": "tanh",
            "observation": {"kind": "paper", "dim": 26, "n_neighbours": 0,
                            "partner_frame": "trunk", "clip": 10.0, "epsilon": 1e-8},
            "action": {"network_low": [-1.0] * 3, "network_high": [1.0] * 3,
                       "low": constants.ACTION_LOW.astype(float).tolist(),
                       "high": constants.ACTION_HIGH.astype(float).tolist(), "repeat": 1},
            "training": {"note": "test"}}
    return f"learned:{save_mlp_npz(tmp_path / 'p.npz', weights, biases, spec)}"


@pytest.mark.parametrize("entry", ["straight", "social_force", "orca", "level:0", "level:1",
                                   "level:2", "estimating", "estimating:bayes", "learned"])
def test_every_policy_acts_on_perceivable_neighbour_entries(entry, tmp_path):
    if entry == "learned":
        entry = _learned(tmp_path)
    env = parallel_env(scenario="crossing", max_cycles=400)
    policies = {a: PerceptionChecked(make_policy(entry)) for a in env.possible_agents}
    record = run_episode(env, policies, seed=0)
    assert record.error is None
    assert sum(p.neighbour_entries for p in policies.values()) > 100


def _entry(position, heading, speed):
    velocity = speed * np.array([np.cos(heading), np.sin(heading)])
    return {"position": np.asarray(position, float), "heading": heading, "velocity": velocity,
            "trunk_velocity": np.array([speed, 0.0, 0.0]), "joints": np.zeros(20)}


def test_track_infers_goal_direction_and_speed_from_straight_walking():
    track = Track(100)
    for step in range(150):
        track.push(step, _entry([0.1 * step, 0.0], 0.0, 0.9))
    assert track.inferred
    assert track.preferred_speed == pytest.approx(0.9)
    np.testing.assert_allclose(np.sign(track.goal - track.positions[track.count - 1]), [1, 0])
    # Turning aside: the intention seen before the turn is kept.
    for step in range(150, 200):
        track.push(step, _entry([15.0, 0.0], 0.02 * (step - 149), 0.9))
    goal_after_turn = track.goal.copy()
    assert goal_after_turn[1] == 0.0 and goal_after_turn[0] > 100
    # Walking straight but slowed down: the direction updates, the preferred speed does not.
    for step in range(200, 320):
        track.push(step, _entry([15.0, 0.0], 1.0, 0.6))
    assert track.preferred_speed == pytest.approx(0.9)
    direction = track.goal - track.positions[track.count - 1]
    assert np.arctan2(direction[1], direction[0]) == pytest.approx(1.0)


def test_own_track_reads_the_goal_it_is_given():
    track = Track(100)
    entry = {**_entry([0.0, 0.0], 0.0, 0.5), "goal": np.array([3.0, 4.0]),
             "preferred_speed": 1.1}
    track.push(0, entry)
    assert not track.inferred
    np.testing.assert_array_equal(track.goal, [3.0, 4.0])
    assert track.preferred_speed == 1.1
