"""A two-person passing as recorded, and the state-vector sequences seen from each walker.

A :class:`Recording` holds both walkers' trajectories; :meth:`Recording.state_sequence` turns
one walker's into its 26-dim state vectors with
:func:`recursive_crowd_env.kinematics.state_sequence`, the code of the environment's
observations, with the partner attended throughout unless a sensing radius is given. Every
recording gives two :class:`Demonstration`, one from each walker's point of view, labelled
``{"self": ..., "other": ...}``. :mod:`.demonstrations` generates the recordings.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from recursive_crowd_env.constants import PARTNER_DIMS
from recursive_crowd_env.kinematics import state_sequence
from recursive_crowd_env.state_vector import NO_PARTNER, PARTNER_FRAMES

__all__ = ["Demonstration", "Recording", "demonstrations_of"]


@dataclass(frozen=True)
class Demonstration:
    """One walker's point of view on a recording.

    ``sequence`` (T, 26): state vectors of the self attending to the other; ``labels``:
    ``{"self": label, "other": label}``; ``conditions``: JSON-able dict (m, s, rad, m/s).
    """

    sequence: np.ndarray
    labels: dict[str, str]
    conditions: dict[str, Any]


@dataclass(frozen=True)
class Recording:
    """Two walkers passing each other, ``n_frames`` frames at ``dt`` s.

    Arrays have a leading walker axis of 2: ``positions`` (2, T, 2) m, ``headings`` (2, T) rad
    (unwrapped, as pymunk keeps them), ``velocities`` (2, T, 2) m/s world, ``yaw_rates`` (2, T)
    rad/s, ``commands`` (2, T-1, 3) the trunk commands that produce them from frame 0,
    ``starts``/``goals`` (2, 2) m, ``speeds`` (2,) the walking (and initial) speeds m/s.
    ``labels`` (2,) what each walker does; ``conditions`` one JSON-able dict per walker, from
    its own point of view.
    """

    index: int
    seed: int
    dt: float
    positions: np.ndarray
    headings: np.ndarray
    velocities: np.ndarray
    yaw_rates: np.ndarray
    commands: np.ndarray
    starts: np.ndarray
    goals: np.ndarray
    speeds: np.ndarray
    labels: tuple[str, str]
    conditions: tuple[dict[str, Any], dict[str, Any]] = field(repr=False)
    # The gait model steps frame by frame, the slow part of a view: computed once per view.
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[1])

    def distances(self) -> np.ndarray:
        """(T,) centre distance between the two walkers, m."""
        return np.hypot(*(self.positions[0] - self.positions[1]).T)

    def state_sequence(self, walker: int, frame: str = "reference",
                       sensing_radius: float | None = None) -> np.ndarray:
        """(T, 26) state vectors of ``walker`` (0 or 1) attending to the other.

        With ``sensing_radius`` (m) the partner is attended only while closer than that, as in
        the environment: elsewhere the neck looks ahead and ``p`` is ``NO_PARTNER``, so the
        vectors equal the environment's observations. By default (the paper's motion capture,
        and the primitives' training data) the partner is attended throughout.
        """
        if frame not in PARTNER_FRAMES:
            raise ValueError(f"unknown partner frame {frame!r}; expected one of {PARTNER_FRAMES}")
        if walker not in (0, 1):
            raise ValueError(f"walker must be 0 or 1, got {walker!r}")
        key = (walker, frame, None if sensing_radius is None else float(sensing_radius))
        if key not in self._cache:
            self._cache[key] = self._state_sequence(walker, frame, sensing_radius)
        return self._cache[key].copy()

    def _state_sequence(self, walker, frame, sensing_radius):
        i, j = walker, 1 - walker
        attended = None if sensing_radius is None else self.distances() < sensing_radius
        seq = state_sequence(
            self.positions[i], self.headings[i], self.velocities[i], self.yaw_rates[i],
            self.positions[j], self.headings[j], dt=self.dt, frame=frame,
            start=self.starts[i], goal=self.goals[i], attended=attended, phase0=0.0)
        if attended is not None:
            seq[~attended, PARTNER_DIMS] = NO_PARTNER
        return seq

    def sequences(self, frame: str = "reference",
                  sensing_radius: float | None = None) -> list[Demonstration]:
        """The two demonstrations, walker 0's point of view first (see :meth:`state_sequence`)."""
        out = []
        for i in (0, 1):
            cond = dict(self.conditions[i], frame=frame)
            out.append(Demonstration(self.state_sequence(i, frame, sensing_radius),
                                     {"self": self.labels[i], "other": self.labels[1 - i]},
                                     cond))
        return out

    def scenario_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the environment's ``custom`` scenario that set up frame 0."""
        return {
            "starts": self.starts.tolist(),
            "goals": self.goals.tolist(),
            "speeds": self.speeds.tolist(),
            "headings": self.headings[:, 0].tolist(),
            "initial_speeds": self.speeds.tolist(),
        }

def demonstrations_of(recordings: list[Recording], frame: str = "reference") -> list[Demonstration]:
    """All demonstrations of ``recordings``, two per recording, in order."""
    return [d for r in recordings for d in r.sequences(frame)]
