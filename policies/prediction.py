"""Predicting a walker "as level 0": it keeps walking as it walks (docs/method.md, section 5).

Two predictors share one interface, ``predict(window, horizon) -> (positions (H, 2),
headings (H,))`` for the frames after the window's last one:

- :class:`ConstantVelocityPredictor`: the walker keeps its current world velocity;
- :class:`HmmPredictor` (the paper's): self-only recognition of the walker's recent states among
  the primitives, Viterbi to the current node, synthesis of the following nodes, and the
  synthesised trunk velocities integrated into a path.
"""

from __future__ import annotations

import numpy as np

from recursive_crowd_env.constants import COLLISION_DISTANCE, DT

from .base import goal_velocity
from .history import Window

VELOCITY_DIMS = np.arange(0, 3)


def integrate_plan(position, heading, commands, dt=DT):
    """Positions (..., H, 2) and headings (..., H) of a walker following trunk ``commands``
    (..., H, 3); leading axes are alternative plans from the same pose.

    Commands are taken as reached at once (no acceleration bound): a prediction, not a
    simulation, and a vectorised one.
    """
    commands = np.asarray(commands, dtype=float)
    headings = heading + np.cumsum(commands[..., 2], axis=-1) * dt
    c, s = np.cos(headings), np.sin(headings)
    world = np.stack([c * commands[..., 0] - s * commands[..., 1],
                      s * commands[..., 0] + c * commands[..., 1]], axis=-1)
    return np.asarray(position, float) + np.cumsum(world, axis=-2) * dt, headings


def straight_line(position, velocity, horizon, dt=DT):
    """Positions (H, 2) at constant world ``velocity`` for the next ``horizon`` frames."""
    k = np.arange(1, horizon + 1)[:, None] * dt
    return np.asarray(position, float) + k * np.asarray(velocity, float)


def straight_lines(positions, velocities, horizon, dt=DT):
    """:func:`straight_line` of each walker of ``positions``, ``velocities`` (N, 2):
    (N, H, 2), the same numbers."""
    k = np.arange(1, horizon + 1)[:, None] * dt
    return np.asarray(positions, float)[:, None, :] + k * np.asarray(velocities, float)[:, None, :]


def first_collision_times(own_path, other_paths, distance=COLLISION_DISTANCE, dt=DT):
    """(N,) time (s) of the first frame at which ``own_path`` (H, 2) comes closer than
    ``distance`` to each of ``other_paths`` (N, H, 2), or ``inf``."""
    d = own_path - other_paths
    close = np.hypot(d[..., 0], d[..., 1]) < distance
    first = np.argmax(close, axis=-1)
    return np.where(close.any(axis=-1), (first + 1) * dt, np.inf)


class ConstantVelocityPredictor:
    """The walker keeps its current velocity and heading."""

    name = "constant_velocity"

    def predict(self, window: Window, horizon: int):
        positions = straight_line(window.positions[-1], window.velocities[-1], horizon)
        return positions, np.full(horizon, window.headings[-1])


class HmmPredictor:
    """The paper's level-0 prediction through self-only recognition and synthesis.

    Args:
        library: a :class:`policies.primitives.PrimitiveLibrary`.
        dims: the self dims scored (default: the trunk velocity, dims 0-2; the gait-phase
            joints say nothing of where the walker goes and punish any phase mismatch).
        mode: synthesis mode, ``"expected"`` (deterministic) or ``"sample"``.
        scoring: what computes ``forward_loglik`` and ``viterbi`` (None: the project's
            kernels); the performance benchmark passes an hmmlearn-based one to compare.
    """

    name = "hmm"

    def __init__(self, library, dims=VELOCITY_DIMS, mode="expected", rng=None, scoring=None):
        self.library = library
        self.scoring = scoring
        self.dims = np.asarray(dims)
        self.mode = mode
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def predict(self, window: Window, horizon: int):
        from .primitives import kernels

        scoring = self.scoring if self.scoring is not None else kernels
        n = len(window)
        x = np.zeros((n, self.library.means.shape[2]))
        x[:, 0:3] = window.trunk_velocities
        x[:, 3:23] = window.joints
        mask = np.zeros(x.shape, dtype=bool)
        mask[:, self.dims] = True
        scores = scoring.forward_loglik(self.library, x, mask=mask, start="uniform")
        best = int(np.argmax(scores))
        _, states = scoring.viterbi(self.library, best, x, mask=mask, start="uniform")
        _, outputs = kernels.synthesize(self.library, best, int(states[-1]), horizon, rng=self.rng,
                                mode=self.mode)
        commands = outputs[:, 0:3]
        return integrate_plan(window.positions[-1], window.headings[-1], commands)


def make_predictor(name: str, library=None, **kwargs):
    if name == "constant_velocity":
        return ConstantVelocityPredictor()
    if name == "hmm":
        if library is None:
            raise ValueError("the 'hmm' level-0 predictor needs a primitive library")
        return HmmPredictor(library, **kwargs)
    raise ValueError(f"unknown level-0 predictor {name!r}; use 'constant_velocity' or 'hmm'")


def delayed_plan_clears(plan: np.ndarray, partner_path: np.ndarray, info, delay: int,
                        clearance: float) -> bool:
    """Whether a walker (pose from ``info``) that walks straight at its goal for ``delay``
    frames and then follows ``plan`` (H, 3) stays ``clearance`` m (centre to centre) or more
    from ``partner_path`` (H, 2) over the horizon: whether a response can still wait."""
    walk = np.repeat(goal_velocity(info)[None].astype(float), delay, axis=0)
    commands = np.concatenate([walk, plan[:max(0, len(plan) - delay)]])
    own, _ = integrate_plan(np.asarray(info["position"], float), float(info["heading"]),
                            commands)
    n = min(len(own), len(partner_path))
    gap = own[:n] - partner_path[:n]
    return bool(np.sqrt((gap * gap).sum(axis=1)).min() >= clearance)
