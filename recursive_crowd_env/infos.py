"""The ``infos`` the environment hands out: what every hand-written policy reads.

Arrays are float64 numpy arrays, fresh on every call: no entry shares memory with the
environment or with another entry, so a policy may keep or change them.
"""

from __future__ import annotations

from typing import NotRequired, TypedDict

import numpy as np

from .perception import Perception
from .state_vector import wrap_angle


class WalkerKinematics(TypedDict):
    """What anyone can see of a walker: its pose, its motion and its body."""

    position: np.ndarray
    """(2,) world position, m."""
    heading: float
    """World heading, rad in (-pi, pi]."""
    velocity: np.ndarray
    """(2,) world velocity, m/s."""
    yaw_rate: float
    """rad/s, counter-clockwise positive."""
    trunk_velocity: np.ndarray
    """(3,) (forward m/s, lateral m/s, yaw rate rad/s) in its own trunk frame."""
    joints: np.ndarray
    """(20,) joint angles of :data:`gait.JOINT_NAMES`, rad."""


class NeighbourInfo(WalkerKinematics):
    """A walker within the sensing radius, as ``info["neighbours"][name]`` describes it: what
    the observing walker could perceive of it. Its start, goal and preferred speed are its own
    intentions and are not here (``state()`` holds the goals, for centralised critics)."""

    state_vector: np.ndarray
    """(26,) its paper state vector with the observing walker as its partner (trunk frame)."""


class WalkerInfo(WalkerKinematics):
    """``infos[agent]``: the walker itself, its target and the walkers it senses."""

    start: np.ndarray
    """(2,) start, m."""
    goal: np.ndarray
    """(2,) goal, m."""
    preferred_speed: float
    """Preferred walking speed, m/s."""
    distance_to_goal: float
    """Distance from its centre to its goal, m."""
    goal_reached: bool
    """Whether it has come within ``goal_radius`` of its goal."""
    collisions: int
    """Contacts it has been in so far this episode."""
    new_collisions: list[str]
    """Walkers it came into contact with on this step."""
    target: str | None
    """The walker it attends to, None when no walker is within the sensing radius."""
    has_target: bool
    """``target is not None``; when False the observation's partner dims are NO_PARTNER."""
    target_collision_time: float
    """Predicted time to contact with the target at constant velocities, s (inf: none within
    the target horizon)."""
    step: int
    """Steps taken since ``reset``."""
    time: float
    """Simulated time since ``reset``, s."""
    neighbours: dict[str, NeighbourInfo]
    """Every other walker within the sensing radius, by name, in index order."""
    # With obstacles only (docs/obstacles.md): worlds without keep the infos they had.
    obstacle_points: NotRequired[np.ndarray]
    """(M, 2) nearest point of each obstacle edge within the sensing radius facing the walker,
    nearest first, m."""
    obstacle_edges: NotRequired[np.ndarray]
    """(M, 4, 2) those edges as ``[previous vertex, start, end, next vertex]`` of their
    counter-clockwise polygon, m."""
    obstacle_contact: NotRequired[bool]
    """A contact with an obstacle began on this step."""
    obstacle_contacts: NotRequired[int]
    """Contacts with obstacles begun so far this episode."""
    touching_obstacle: NotRequired[bool]
    """In contact with an obstacle now."""


_ZIP_MIN_ROWS = 8
"""From this many rows on, :func:`_row_slices` zips over column ranges (its break-even point)."""


def _row_slices(block: np.ndarray):
    """Per row of an info block, its ``(position, velocity, trunk velocity, joints, start,
    goal)`` slices, views into ``block``.

    Zipping over the column ranges makes the views in C, cheaper per row than slicing every row
    in Python but dearer to set up; both give the same views."""
    if block.shape[0] < _ZIP_MIN_ROWS:
        return [(r[0:2], r[2:4], r[4:7], r[7:27], r[27:29], r[29:31]) for r in block]
    return zip(block[:, 0:2], block[:, 2:4], block[:, 4:7], block[:, 7:27], block[:, 27:29],
               block[:, 29:31], strict=True)


def walker_infos(*, names: list[str], agents: list[str], physics, trunk: np.ndarray,
                 joints: np.ndarray, starts: np.ndarray, goals: np.ndarray,
                 preferred_speeds: np.ndarray, distance_to_goal: np.ndarray,
                 goal_reached: np.ndarray, collisions: np.ndarray,
                 new_collisions: dict[int, list[int]], perception: Perception, step: int,
                 time: float, perceived=None) -> dict[str, WalkerInfo]:
    """The :class:`WalkerInfo` of every live walker ``agents`` (``names``: all possible ones,
    by index; the arrays hold one row per possible walker). ``perceived`` (a
    :class:`~recursive_crowd_env.noise.Perceived`, or None for exact perception) gives the
    neighbours' positions, headings, velocities and state vectors' partner dims."""
    ph = physics
    live = ph.live
    if not live.size:
        return {}
    n = len(names)
    every = live.size == n
    wrapped = wrap_angle(ph.headings)
    # One fresh block per call: every array handed out is a slice of it (or of a gather from
    # it), so no entry aliases the environment's state or another entry. Columns: position 0:2,
    # velocity 2:4, trunk velocity 4:7, joints 7:27, start 27:29, goal 29:31.
    block = np.concatenate([ph.positions, ph.velocities, trunk, joints, starts, goals], axis=1)
    src, dst = perception.src, perception.dst
    columns = [x.tolist() for x in (
        wrapped, ph.yaw_rates, preferred_speeds, distance_to_goal, goal_reached, collisions,
        perception.targets, perception.target_times)]
    heading, yaw_rate = columns[:2]
    neighbours: list[dict[str, NeighbourInfo]] = [{} for _ in range(live.size)]
    if src.size:
        # The state vector of the neighbour with the walker as its partner.
        rows = block.take(dst, axis=0)
        if perceived is not None:
            rows[:, 0:2], rows[:, 2:4] = perceived.positions, perceived.velocities
        seen = perception.seen if perceived is None else perceived.seen
        vectors = np.concatenate([rows[:, 4:27], seen], axis=1)
        at = (src if every else np.searchsorted(live, src)).tolist()
        headings = [heading[k] for k in dst.tolist()] if perceived is None \
            else perceived.headings.tolist()
        for row, k, (p, v, tv, q, _, _), x, h in zip(at, dst.tolist(), _row_slices(rows),
                                                     vectors, headings, strict=True):
            neighbours[row][names[k]] = {
                "position": p, "heading": h, "velocity": v,
                "yaw_rate": yaw_rate[k], "trunk_velocity": tv, "joints": q,
                "state_vector": x}
    if not every:
        order = live.tolist()
        columns = [[c[k] for k in order] for c in columns]
        block = block.take(live, axis=0)
    infos: dict[str, WalkerInfo] = {}
    for (a, k, (p, v, tv, q, s, g), h, w, speed, dist_goal, reached, hits, tgt, t_hit,
         nb) in zip(agents, live.tolist(), _row_slices(block), *columns, neighbours,
                    strict=True):
        infos[a] = {
            "position": p,
            "heading": h,
            "velocity": v,
            "yaw_rate": w,
            "trunk_velocity": tv,
            "joints": q,
            "start": s,
            "goal": g,
            "preferred_speed": speed,
            "distance_to_goal": dist_goal,
            "goal_reached": reached,
            "collisions": hits,
            "new_collisions": [names[c] for c in new_collisions[k]]
            if k in new_collisions else [],
            "target": names[tgt] if tgt >= 0 else None,
            "has_target": tgt >= 0,
            "target_collision_time": t_hit,
            "step": step,
            "time": time,
            "neighbours": nb,
        }
    return infos
