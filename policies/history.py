"""What a policy remembers of the walkers it has seen: their recent kinematics, step by step.

A reference policy reasons about a partner from the partner's own point of view, which needs
the partner's recent motion as well as its own. Both come from the environment's public
``info`` (the agent's own entries and its ``neighbours``), one frame per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recursive_crowd_env.constants import N_JOINTS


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
        self.start = np.zeros(2)
        self.goal = np.zeros(2)
        self.preferred_speed = 1.0

    def push(self, step: int, entry: dict) -> None:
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
        self.start = entry["start"]
        self.goal = entry["goal"]
        self.preferred_speed = float(entry["preferred_speed"])
        self.count = k + 1
        self.last_step = int(step)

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
