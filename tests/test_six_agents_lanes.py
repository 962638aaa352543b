"""six_agents' lane_spacing: the distance between A's and B's lanes."""

import numpy as np
import pytest

import recursive_crowd_env


def layout(**kwargs):
    env = recursive_crowd_env.parallel_env(
        scenario="six_agents", scenario_kwargs={"jitter": 0.0, **kwargs})
    env.reset(seed=0)
    return env._starts.copy(), env._goals.copy()


def test_default_lanes_are_three_metres_apart():
    starts, goals = layout()
    # A, B east; F west on B's lane
    assert starts[1, 1] - starts[0, 1] == pytest.approx(3.0)
    assert starts[5, 1] == pytest.approx(3.0) and goals[5, 1] == pytest.approx(3.0)


def test_lane_spacing_moves_b_and_f_only():
    default_starts, _ = layout()
    starts, goals = layout(lane_spacing=1.5)
    assert starts[1, 1] == pytest.approx(1.5) and goals[1, 1] == pytest.approx(1.5)
    assert starts[5, 1] == pytest.approx(1.5)
    np.testing.assert_array_equal(starts[[0, 2, 3, 4]], default_starts[[0, 2, 3, 4]])


def test_lanes_closer_than_a_metre_are_rejected():
    with pytest.raises(ValueError, match="lane_spacing"):
        recursive_crowd_env.parallel_env(scenario="six_agents",
                                         scenario_kwargs={"lane_spacing": 0.5})
