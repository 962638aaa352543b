"""A sequential test of whether a walker still walks as level 0 (docs/method.md, section 7).

From first sight of a walker, its level-0 prediction is the straight line through the mean of
its first ``reference_frames`` perceived positions at the mean of their perceived velocities.
Every later frame's deviation from that line is standardised by what the perception noise and a
small model error alone would give; a CUSUM of the squared standardised deviations raises an
alarm (the walker responds: level >= 1) as soon as the evidence is in, and its last zero is the
estimated onset of the response. Without an alarm, level 0 is accepted once a response started
``response_delay`` after first sight at :data:`RESPONSE_ACCELERATION` would have raised one,
a time set by the noise level rather than a fixed window.
"""

from __future__ import annotations

import math

import numpy as np

from recursive_crowd_env.constants import DT

MODEL_ERROR = 0.0005
"""m: per-axis deviation from the straight line that a level-0 walker may show without noise
(the body settling to its commanded speed, goal-seeking turns): the floor of the test's
scale."""

RESPONSE_ACCELERATION = 1.0
"""m/s^2: the gentlest sideways acceleration of a response the test must see; with
:data:`RESPONSE_DELAY` it sets how long the test watches before accepting level 0."""

RESPONSE_DELAY = 0.2
"""s after first sight by which a responding walker has started its response (a reaction time
and a decision period)."""

DRIFT = 4.0
"""CUSUM allowance per frame, in squared standard deviations (a level-0 walker gives 2 on
average: two axes)."""

LIMIT = 20.0
"""CUSUM alarm level, in squared standard deviations: one frame of 24 (P = 6e-6 for a level-0
walker) or a run of smaller excesses."""


class DeviationTest:
    """CUSUM, frame by frame, of one walker's deviation from its level-0 prediction since
    first sight.

    Args:
        position_noise: standard deviation of a perceived position, m, per axis.
        heading_noise: standard deviation of a perceived heading (and so of the direction of
            a perceived velocity), rad.
        reference_frames: frames after first sight that fix the level-0 line.
        response_delay: s after first sight by which a responding walker has started its
            response (:data:`RESPONSE_DELAY`).
    """

    def __init__(self, position_noise: float = 0.0, heading_noise: float = 0.0,
                 reference_frames: int = 10, response_delay: float = RESPONSE_DELAY):
        self.response_delay = float(response_delay)
        self.position_noise = float(position_noise)
        self.heading_noise = float(heading_noise)
        self.reference_frames = max(1, int(reference_frames))
        self.first_step: int | None = None
        self.reference: tuple[np.ndarray, np.ndarray, float] | None = None
        self.last_step = -1
        self.statistic = 0.0
        self.onset: int | None = None      # step of the CUSUM's last zero
        self.alarm_step: int | None = None
        self.accept_step: int | None = None

    def scale(self, elapsed, frames: int = 1):
        """Per-axis standard deviation (m) of the mean deviation of ``frames`` perceived
        positions ``elapsed`` s (scalar or array) after the reference, for a level-0 walker."""
        m = self.reference_frames
        speed = 0.0 if self.reference is None else float(np.hypot(*self.reference[1]))
        var = (self.position_noise ** 2 * (1.0 / max(frames, 1) + 1.0 / m)
               + (self.heading_noise * speed * np.asarray(elapsed, float)) ** 2 / m
               + MODEL_ERROR ** 2)
        return np.sqrt(var)

    def acceptance_time(self) -> float:
        """s after first sight at which level 0 is accepted without an alarm: when a response
        started :data:`RESPONSE_DELAY` after first sight would have shown."""
        sd = float(self.scale(self.response_delay))
        return self.response_delay + math.sqrt(
            2.0 * math.sqrt(DRIFT + LIMIT) * sd / RESPONSE_ACCELERATION)

    def predicted(self, steps: np.ndarray) -> np.ndarray:
        """(k, 2) the level-0 prediction at ``steps``."""
        p, v, t = self.reference
        return p + v * ((np.asarray(steps, float) - t) * DT)[:, None]

    def update(self, track) -> None:
        """Take in the frames of ``track`` (a :class:`policies.history.Track`) not seen yet."""
        k = track.count
        steps = track.steps[:k]
        new = steps > self.last_step
        if not new.any():
            return
        if self.first_step is None:
            self.first_step = int(steps[new][0])
        self.last_step = int(steps[-1])
        if self.reference is None:
            keep = steps >= self.first_step
            if int(keep.sum()) < self.reference_frames:
                return
            idx = np.flatnonzero(keep)[:self.reference_frames]
            self.reference = (track.positions[idx].mean(axis=0),
                              track.velocities[idx].mean(axis=0), float(steps[idx].mean()))
            new = steps > steps[idx[-1]]
            self.onset = int(steps[idx[-1]])
            if not new.any():
                return
        if self.alarm_step is not None:
            return
        idx = np.flatnonzero(new)
        gap = track.positions[idx] - self.predicted(steps[idx])
        z2 = (gap * gap).sum(axis=1) / self.scale((steps[idx] - self.reference[2]) * DT) ** 2
        for step, z in zip(steps[idx].tolist(), z2.tolist(), strict=True):
            self.statistic = max(0.0, self.statistic + z - DRIFT)
            if self.statistic == 0.0:
                self.onset = step
            elif self.statistic > LIMIT:
                self.alarm_step = step
                return
        if self.accept_step is None and \
                (self.last_step - self.first_step) * DT >= self.acceptance_time():
            self.accept_step = self.last_step

    @property
    def verdict(self) -> int | None:
        """1 after an alarm, 0 once level 0 is accepted, None while the evidence is out."""
        if self.alarm_step is not None:
            return 1
        return 0 if self.accept_step is not None else None

    def window(self) -> list[int]:
        """Steps ``[start, end]`` the verdict rests on: from the onset to the alarm, or from
        first sight to the latest frame."""
        if self.alarm_step is not None:
            return [int(self.onset), int(self.alarm_step)]
        return [int(self.first_step), int(self.last_step)]


def committed_path(path: np.ndarray, made: int, steps: np.ndarray,
                   commitment: float) -> np.ndarray:
    """(k, 2) the positions at ``steps`` of a walker that committed at step ``made`` to the
    response whose path (H, 2, from step ``made + 1`` on) is ``path``: past its end, and past
    the ``commitment`` (s) it keeps a response for, straight on at its final velocity."""
    offset = np.asarray(steps, int) - int(made) - 1
    last = min(len(path), max(1, int(round(commitment / DT)))) - 1
    velocity = (path[last] - path[last - 1]) if last >= 1 else np.zeros(2)
    inside = np.clip(offset, 0, last)
    return path[inside] + velocity * np.maximum(offset - last, 0)[:, None]
