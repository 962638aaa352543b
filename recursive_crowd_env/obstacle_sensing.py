"""What a walker perceives of the static world: a range scan for the extended observation and
the nearest obstacle points for its ``info``."""

from __future__ import annotations

import math

import numpy as np
import pymunk

from .obstacles import OBSTACLE_CATEGORY

_SCAN_FILTER = pymunk.ShapeFilter(mask=OBSTACLE_CATEGORY)


def ray_angles(n_rays: int) -> np.ndarray:
    """Bearings of the rays in the trunk frame, rad: ray 0 straight ahead, then evenly
    counter-clockwise round the full circle."""
    return 2.0 * np.pi * np.arange(int(n_rays)) / max(int(n_rays), 1)


def range_scan(space: pymunk.Space, positions: np.ndarray, headings: np.ndarray,
               n_rays: int, max_range: float) -> np.ndarray:
    """(N, n_rays) distance from each centre along each ray to the first wall or obstacle
    (pymunk segment queries against the static shapes alone: walkers do not block a ray), m;
    ``max_range`` when the ray hits nothing within it."""
    out = np.full((len(positions), int(n_rays)), float(max_range))
    bearings = ray_angles(n_rays)
    query = space.segment_query_first
    for row, ((x, y), heading) in enumerate(zip(positions.tolist(), headings.tolist(),
                                                strict=True)):
        for k, bearing in enumerate(bearings.tolist()):
            a = heading + bearing
            end = (x + max_range * math.cos(a), y + max_range * math.sin(a))
            hit = query((x, y), end, 0.0, _SCAN_FILTER)
            if hit is not None:
                out[row, k] = hit.alpha * max_range
    return out


def add_obstacle_infos(infos: dict, agents: list[str], physics, sensing_radius: float,
                       contacts: np.ndarray) -> None:
    """Add to the ``infos`` of the live ``agents`` (in index order) what they sense of the
    obstacles and their contacts with them (the keys listed in docs/obstacles.md)."""
    ph = physics
    obstacles = ph.obstacles
    live = ph.live
    proximity = obstacles.last  # measured by this step's contact update
    if proximity is None or proximity.n != live.size or proximity.reach < sensing_radius:
        proximity = obstacles.proximity(ph.positions[live], sensing_radius)
    sensed, edges, bounds = obstacles.sensed(proximity, sensing_radius)
    began = {walker for walker, _ in ph.new_obstacle_contacts}
    touching = {walker for walker, _ in obstacles.contacts}
    counts = contacts.tolist()
    bounds = bounds.tolist()
    for agent, k, a, b in zip(agents, live.tolist(), bounds[:-1], bounds[1:], strict=True):
        info = infos[agent]
        info["obstacle_points"] = sensed[a:b]
        info["obstacle_edges"] = edges[a:b]
        info["obstacle_contact"] = k in began
        info["obstacle_contacts"] = counts[k]
        info["touching_obstacle"] = k in touching
