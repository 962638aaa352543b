"""Social force and ORCA as predictors of a real person among the others.

Each window's person is simulated from its last observed position and velocity (the last
observed step) by the project's social-force (:func:`policies.baselines.social_force.
social_force`) and ORCA (:func:`policies.baselines.orca.orca_velocity`) functions, called
directly rather than through the environment. The person wants to keep its observed velocity
(the desired / preferred velocity is the last observed step's). The others are everyone
tracked at the last two observed steps within :data:`NEIGHBOUR_RANGE`, moving at their own
constant velocity (last observed step) and not reacting. Social force integrates its
acceleration with the policy's speed cap (``MAX_SPEED_FACTOR`` times the desired speed); ORCA
uses the policy's defaults with the desired speed as its maximum. Both step :data:`SUBSTEP`
seconds and are sampled at the window's steps.
"""

from __future__ import annotations

import numpy as np

SUBSTEP = 0.1
"""s: integration step of the simulated person."""
NEIGHBOUR_RANGE = 10.0
"""m: others farther than this at the end of the observation are left out (both models' pull
at that range is nil)."""
CROWD_METHODS = ("social_force", "orca")


def _near(position, neighbours):
    """The ``(positions (K, 2), velocities per step (K, 2))`` of the others within range."""
    if not len(neighbours):
        return np.zeros((0, 2)), np.zeros((0, 2))
    last, step = neighbours[:, 1], neighbours[:, 1] - neighbours[:, 0]
    keep = np.hypot(*(last - position).T) < NEIGHBOUR_RANGE
    return last[keep], step[keep]


def simulate(method: str, observed: np.ndarray, neighbours: np.ndarray, dt: float,
             n_pred: int) -> np.ndarray:
    """(n_pred, 2) predicted positions of the person ``observed`` (N, 2) among ``neighbours``
    (K, 2, 2: positions at the last two observed steps), ``dt`` s per step."""
    from policies.baselines.orca import orca_velocity
    from policies.baselines.social_force import MAX_SPEED_FACTOR, social_force

    position = observed[-1].astype(float).copy()
    desired = (observed[-1] - observed[-2]) / dt
    velocity = desired.copy()
    speed = float(np.hypot(*desired))
    others, other_steps = _near(position, neighbours)
    other_velocity = other_steps / dt
    n_sub = max(1, int(round(dt / SUBSTEP)))
    h = dt / n_sub
    out = np.empty((n_pred, 2))
    t = 0.0
    for k in range(n_pred):
        for _ in range(n_sub):
            nb = others + t * other_velocity
            if method == "social_force":
                velocity = velocity + h * social_force(position, velocity, desired, nb,
                                                       other_velocity)
                norm = float(np.hypot(*velocity))
                cap = MAX_SPEED_FACTOR * speed
                if norm > cap:
                    velocity = velocity * (cap / norm) if norm > 0 else velocity
            elif method == "orca":
                velocity = orca_velocity(position, velocity, desired, nb, other_velocity,
                                         time_step=h, max_speed=speed)
            else:
                raise ValueError(f"unknown crowd method {method!r}; one of {CROWD_METHODS}")
            position = position + h * velocity
            t += h
        out[k] = position
    return out


def crowd_predictions(windows, n_obs: int, n_pred: int) -> dict[str, np.ndarray]:
    """``{method: (W, n_pred, 2)}`` for :data:`CROWD_METHODS` on a
    :class:`~benchmarks.realdata_windows.Windows`."""
    out = {}
    for method in CROWD_METHODS:
        out[method] = np.array([
            simulate(method, windows.positions[w, :n_obs], windows.neighbours[w], windows.dt,
                     n_pred) for w in range(len(windows))]).reshape(-1, n_pred, 2)
    return out
