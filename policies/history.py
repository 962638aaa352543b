"""What a policy remembers of the walkers it has seen: their recent kinematics, step by step.

A reference policy reasons about a partner from the partner's own point of view, which needs
the partner's recent motion as well as its own. Both come from the environment's public
``info`` (the agent's own entries and its ``neighbours``), one frame per step.

A neighbour's entry holds only what a walker could perceive, not the neighbour's goal or
preferred speed; a :class:`Track` infers both from the motion it has seen (see
:meth:`Track.push`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recursive_crowd_env.constants import N_JOINTS

SELF = "__self__"
"""The name under which a policy's memory keeps the walker it drives."""

STRAIGHT_FRAMES = 100
"""Frames (1 s) over which a walker must have walked straight for its heading and speed to
count as its intention."""

STRAIGHT_HEADING = 0.01
"""rad: the largest spread of headings over those frames that still counts as straight."""

STRAIGHT_SPEED = 0.01
"""m/s: the largest spread of speeds over those frames that still counts as straight."""

INFERRED_GOAL_DISTANCE = 1000.0
"""m: how far along its inferred direction a neighbour's unknown goal is placed. Far enough
that the direction to it is the same from anywhere near the walker."""


@dataclass
class Window:
    """The last frames of one walker, oldest first (arrays share no memory with the track)."""

    steps: np.ndarray          # (T,) environment steps
    positions: np.ndarray      # (T, 2) m, world
    headings: np.ndarray       # (T,) rad
    velocities: np.ndarray     # (T, 2) m/s, world
    trunk_velocities: np.ndarray  # (T, 3) forward, lateral m/s, yaw rate rad/s
    joints: np.ndarray         # (T, 20) rad

    def __len__(self) -> int:
        return int(self.steps.shape[0])


class Track:
    """A ring of the last ``capacity`` frames of one walker."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self._size = 2 * capacity
        self.steps = np.full(self._size, -1, dtype=np.int64)
        self.positions = np.zeros((self._size, 2))
        self.headings = np.zeros(self._size)
        self.velocities = np.zeros((self._size, 2))
        self.trunk = np.zeros((self._size, 3))
        self.joints = np.zeros((self._size, N_JOINTS))
        self.count = 0
        self.last_step = -1  # a Python int: WorldMemory checks every track at every step
        self._goal = np.zeros(2)
        self._preferred_speed = 1.0
        self.inferred = False        # whether goal and preferred speed are inferred
        self._inferred_step = -1     # the step they were last inferred at

    def push(self, step: int, entry: dict) -> None:
        """Append one frame of ``entry`` (an ``info`` or one of its neighbours' entries).

        An entry with a ``goal`` and ``preferred_speed`` (the walker's own) sets them; for one
        without (a neighbour), :attr:`goal` and :attr:`preferred_speed` are inferred from the
        frames seen (:meth:`_infer_intention`).
        """
        if self.count == self._size:
            # Keep the newest ``capacity`` frames at the front: one copy every ``capacity``
            # pushes instead of a roll at every push.
            keep = self.capacity
            for arr in (self.steps, self.positions, self.headings, self.velocities, self.trunk,
                        self.joints):
                arr[:keep] = arr[self._size - keep:]
            self.count = keep
        k = self.count
        self.steps[k] = step
        self.positions[k] = entry["position"]
        self.headings[k] = entry["heading"]
        self.velocities[k] = entry["velocity"]
        self.trunk[k] = entry["trunk_velocity"]
        self.joints[k] = entry["joints"]
        self.count = k + 1
        self.last_step = int(step)
        if "goal" in entry:
            self._goal = entry["goal"]
            self._preferred_speed = float(entry["preferred_speed"])
        elif not self.inferred:
            # At first sight, the walker is taken to walk as it means to.
            self.inferred = True
            self._preferred_speed = 0.0
            self._infer_intention()

    @property
    def goal(self) -> np.ndarray:
        """(2,) the walker's goal, or for a neighbour a point far ahead along the direction
        it was last seen to walk straight in (:data:`INFERRED_GOAL_DISTANCE`)."""
        if self.inferred and self._inferred_step != self.last_step:
            self._infer_intention()
        return self._goal

    @property
    def preferred_speed(self) -> float:
        """The walker's preferred speed, m/s, or for a neighbour the highest speed it has been
        seen to walk straight at."""
        if self.inferred and self._inferred_step != self.last_step:
            self._infer_intention()
        return self._preferred_speed

    def _infer_intention(self) -> None:
        """Infer a neighbour's goal direction and preferred speed from its latest frames.

        Whenever it has walked straight over the last second (or since first sight; headings
        within :data:`STRAIGHT_HEADING` and speeds within :data:`STRAIGHT_SPEED` of each
        other), its heading is the direction to its goal and its speed a speed it likes; the
        preferred speed is the highest such speed. A walker slowed down to let another pass
        walks straight too, but slower than it likes to; one turned aside does not walk
        straight until its maneuver is over, and keeps the intention inferred before it.
        """
        k = self.count - 1
        self._inferred_step = self.last_step
        lo = max(0, k + 1 - STRAIGHT_FRAMES)
        headings = self.headings[lo:k + 1]
        turn = (headings - headings[-1] + np.pi) % (2 * np.pi) - np.pi
        v = self.velocities[lo:k + 1]
        speeds = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
        if k > lo and (np.abs(turn).max() > STRAIGHT_HEADING
                       or speeds.max() - speeds.min() > STRAIGHT_SPEED):
            return
        heading = float(headings[-1])
        self._goal = self.positions[k] + INFERRED_GOAL_DISTANCE * np.array(
            [np.cos(heading), np.sin(heading)])
        self._preferred_speed = max(self._preferred_speed, float(speeds.mean()))

    def window(self, n: int) -> Window:
        lo = max(0, self.count - n)
        sl = slice(lo, self.count)
        return Window(self.steps[sl].copy(), self.positions[sl].copy(),
                      self.headings[sl].copy(), self.velocities[sl].copy(),
                      self.trunk[sl].copy(), self.joints[sl].copy())

    def latest(self) -> dict:
        k = self.count - 1
        return {"position": self.positions[k].copy(), "heading": float(self.headings[k]),
                "velocity": self.velocities[k].copy(), "trunk_velocity": self.trunk[k].copy()}


class WorldMemory:
    """Tracks of the agent itself and of every walker it has seen in the last ``capacity``
    steps; tracks of walkers unseen for longer are dropped."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self.tracks: dict[str, Track] = {}
        self.step = -1

    def update(self, me: str, info: dict) -> None:
        self.step = int(info["step"])
        self._push(me, info)
        for name, entry in info.get("neighbours", {}).items():
            self._push(name, entry)
        oldest = self.step - self.capacity
        stale = [n for n, t in self.tracks.items() if t.last_step < oldest]
        for name in stale:
            del self.tracks[name]

    def _push(self, name: str, entry: dict) -> None:
        track = self.tracks.get(name)
        if track is None:
            track = self.tracks[name] = Track(self.capacity)
        track.push(self.step, entry)

    def visible(self, name: str) -> bool:
        track = self.tracks.get(name)
        return track is not None and track.last_step == self.step
