"""Static obstacles as constraints on the reference agents' plans.

The reasoner (docs/method.md, section 5) checks a candidate plan against the partner's
predicted path by the smallest predicted gap between the two centres, which it compares with
its ``clearance`` and with the contact distance. A plan that takes the walker into an obstacle
is made as unacceptable as one into the partner: its gap becomes at most the walker's
distance from the nearest obstacle plus a walker radius, the centre distance that would put a
partner's disc where the obstacle's surface is. Without obstacles nothing changes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from recursive_crowd_env.constants import WALKER_RADIUS

from .prediction import integrate_plan


class ObstacleConstraint:
    """The obstacles a walker senses (``info["obstacle_edges"]``, rows ``[prev, start, end,
    next]``, m) as a bound on the gap of its plans.

    ``margin`` (m) is added to the walker's distance from a wall segment's centre line
    (negative: its half thickness taken off); a polygon's edges are its surface. A wall
    segment's edge is the one whose neighbours are its own two vertices.
    """

    def __init__(self, edges: np.ndarray, margin: float = -0.05):
        edges = np.asarray(edges, dtype=float).reshape(-1, 4, 2)
        self.start = edges[:, 1]
        self.vector = edges[:, 2] - edges[:, 1]
        self.length_sq = np.maximum(np.einsum("ij,ij->i", self.vector, self.vector), 1e-12)
        segment = np.all(edges[:, 0] == edges[:, 2], axis=-1) & \
            np.all(edges[:, 3] == edges[:, 1], axis=-1)
        self.margin = np.where(segment, float(margin), 0.0)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) from each of ``points`` (..., 2) to the nearest sensed edge."""
        rel = points[..., None, :] - self.start
        t = np.clip(np.einsum("...ek,ek->...e", rel, self.vector) / self.length_sq, 0.0, 1.0)
        d = rel - t[..., None] * self.vector
        return (np.sqrt(np.einsum("...ek,...ek->...e", d, d)) + self.margin).min(axis=-1)

    def away(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per sensed edge, the unit vector (E, 2) from its nearest point to ``position`` (2,)
        and the distance (E,) m, with the margin, as :meth:`distance` measures it."""
        rel = position - self.start
        t = np.clip(np.einsum("ek,ek->e", rel, self.vector) / self.length_sq, 0.0, 1.0)
        d = rel - t[:, None] * self.vector
        norm = np.sqrt(np.einsum("ek,ek->e", d, d))
        return d / np.maximum(norm, 1e-12)[:, None], norm + self.margin

    def bound_paths(self, paths: np.ndarray, gaps: np.ndarray) -> np.ndarray:
        """``gaps`` (K,) of the predicted positions ``paths`` (K, H, 2) lowered to what the
        obstacles leave, as :meth:`bound` does for plans."""
        return np.minimum(gaps, self.distance(paths[..., ::10, :]).min(axis=-1) + WALKER_RADIUS)

    def bound(self, window, plans: np.ndarray, gaps):
        """``gaps`` (a float, or (K,) for a stack of plans (K, H, 3)) of the plans followed
        from the walker's last pose in ``window``, lowered to what the obstacles leave."""
        own, _ = integrate_plan(window.positions[-1], window.headings[-1], plans)
        # Every tenth frame: a walker moves at most 2 cm a frame, well within the margins.
        worst = self.distance(own[..., ::10, :]).min(axis=-1) + WALKER_RADIUS
        return np.minimum(gaps, worst) if np.ndim(gaps) else float(min(gaps, worst))


def obstacle_constraint(info: Mapping[str, Any]) -> ObstacleConstraint | None:
    """The constraint of the obstacles in ``info``, None when it senses none."""
    edges = info.get("obstacle_edges")
    if edges is None or not len(edges):
        return None
    return ObstacleConstraint(edges)
