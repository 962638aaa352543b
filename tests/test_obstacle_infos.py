"""The obstacle infos of every step (sensed points and edges, contacts) are, to the bit, what a
straightforward computation gives: every live walker measured against every edge of every
obstacle, walker by walker, with the contact rule of docs/obstacles.md. The environment measures
only the edges near each walker; this is the check that it loses nothing by it."""

from __future__ import annotations

import numpy as np
import pytest

from recursive_crowd_env import parallel_env
from recursive_crowd_env.constants import WALKER_RADIUS
from recursive_crowd_env.obstacles import CONTACT_RELEASE_MARGIN, ObstacleMap

MIXED = {  # walls, a box, a triangle and a wall ending inside the box's circle
    "starts": [[-3.0, 0.0], [3.0, 0.2], [0.0, -3.0], [0.3, 3.0], [-3.0, -3.0]],
    "goals": [[3.0, 0.0], [-3.0, 0.0], [0.0, 3.0], [0.0, -3.0], [3.0, 3.0]],
    "obstacles": [[[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]],
                  [[-2.0, 1.0], [-1.0, 1.0]], [[1.2, -1.5], [2.0, -1.0], [1.1, -0.6]],
                  [[0.0, 0.9], [0.0, 2.0]]],
    "speeds": [1.3] * 5, "half_size": 4.5}
BOXES = {**MIXED, "obstacles": [  # polygons alone, all with as many edges
    [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]],
    [[1.5, 1.0], [2.5, 1.0], [2.5, 1.6], [1.5, 1.6]]]}


def reference_sensed(walls: ObstacleMap, position: np.ndarray, radius: float):
    """One walker against every edge: the facing edges within ``radius``, nearest first."""
    start, end = walls.edges[:, 1], walls.edges[:, 2]
    vector = end - start
    rel = (position[0] + 1j * position[1]) - (start[:, 0] + 1j * start[:, 1])
    along = rel * np.conj(vector[:, 0] + 1j * vector[:, 1])  # real: along the edge, imag: side
    inv_length_sq = 1.0 / np.maximum(np.einsum("ij,ij->i", vector, vector), 1e-12)
    t = np.minimum(np.maximum(along.real * inv_length_sq, 0.0), 1.0)
    gap = np.abs(rel - t * (vector[:, 0] + 1j * vector[:, 1])) - walls.inflation
    side = along.imag
    keep = np.flatnonzero((side <= 0.0) & (gap < radius))
    keep = keep[np.argsort(gap[keep], kind="stable")]
    return start[keep] + t[keep][:, None] * vector[keep], walls.edges[keep], gap, side


def reference_clearance(walls: ObstacleMap, gap: np.ndarray, side: np.ndarray) -> list[float]:
    """One walker's clearance from each obstacle: its least gap, 0 inside a polygon."""
    out = []
    for k, poly in enumerate(walls.polygons):
        mine = walls.owner == k
        inside = len(poly) >= 3 and bool(np.all(side[mine] > 0.0))
        out.append(0.0 if inside else max(float(gap[mine].min()), 0.0))
    return out


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def goal_seeking(infos, rng):
    """Turn towards the goal at full speed, with a random sway that pushes walkers into walls."""
    actions = {}
    for agent, info in infos.items():
        to_goal = info["goal"] - info["position"]
        error = (np.arctan2(to_goal[1], to_goal[0]) - info["heading"] + np.pi) % (2 * np.pi) \
            - np.pi
        actions[agent] = np.array([1.6, rng.uniform(-0.5, 0.5), 3.0 * error + 2.0 * rng.normal()])
    return actions


@pytest.mark.parametrize("scenario, kwargs, sensing_radius, seed", [
    ("corridor", {"n_agents": 10}, 2.5, 0),
    ("doorway", {"n_agents": 12}, 2.5, 1),
    ("bottleneck", {"n_agents": 12}, 1.0, 2),
    ("intersection", {"n_agents": 8, "width": 1.2}, 4.0, 3),
    ("custom", MIXED, 2.5, 4),
    ("custom", MIXED, 0.3, 5),
    ("custom", BOXES, 2.5, 6),
])
def test_obstacle_infos_equal_a_walker_by_walker_computation(scenario, kwargs, sensing_radius,
                                                             seed):
    env = parallel_env(scenario=scenario, scenario_kwargs=kwargs, max_cycles=500,
                       sensing_radius=sensing_radius)
    _, infos = env.reset(seed=seed)
    walls = ObstacleMap(env.obstacles)
    rng = np.random.default_rng(seed)
    in_contact: set[tuple[str, int]] = set()
    counts = dict.fromkeys(env.possible_agents, 0)
    seen = {"sensed": 0, "began": 0, "left": 0}
    for step in range(501):
        for agent, info in infos.items():
            points, edges, gap, side = reference_sensed(walls, info["position"], sensing_radius)
            assert same_bits(info["obstacle_points"], points), (step, agent)
            assert same_bits(info["obstacle_edges"], edges), (step, agent)
            seen["sensed"] += len(points)
            if step == 0:  # contacts are tracked from the first step on
                assert not (info["obstacle_contact"] or info["touching_obstacle"])
                assert info["obstacle_contacts"] == 0
                continue
            began = False
            for k, clear in enumerate(reference_clearance(walls, gap, side)):
                was = (agent, k) in in_contact
                touching = clear < WALKER_RADIUS
                began |= touching and not was
                if (was or touching) and clear <= WALKER_RADIUS + CONTACT_RELEASE_MARGIN:
                    in_contact.add((agent, k))
                else:
                    in_contact.discard((agent, k))
            counts[agent] += began
            seen["began"] += began
            assert info["obstacle_contact"] is began, (step, agent)
            assert info["obstacle_contacts"] == counts[agent], (step, agent)
            assert info["touching_obstacle"] is any(a == agent for a, _ in in_contact)
        if not env.agents:
            break
        before = set(env.agents)
        _, _, _, _, infos = env.step(goal_seeking(infos, rng))
        seen["left"] += len(before - set(env.agents))
        in_contact = {(a, k) for a, k in in_contact if a in env.agents or a in infos}
    # the episodes exercise what is checked: sensing, contacts and walkers leaving
    assert seen["sensed"] > 0
    if sensing_radius > 0.5:
        assert seen["began"] > 0 and seen["left"] > 0, seen


def test_the_points_near_a_map_equal_those_of_every_edge():
    rng = np.random.default_rng(7)
    walls = ObstacleMap(MIXED["obstacles"])
    points = rng.uniform(-4.0, 4.0, (400, 2))
    for radius in (0.1, 0.8, 3.0):
        for p in points:
            got = walls.nearest_points(p, radius)
            want = reference_sensed(walls, p, radius)[:2]
            assert same_bits(got[0], want[0]) and same_bits(got[1], want[1]), (p, radius)
