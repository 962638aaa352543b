"""Real tracks as smooth motion: gap-free pieces, smoothing splines, headings.

The annotations are clicked by hand: an interpolating spline turns their centimetre jitter
into spurious yaw rates on straight walks, so each gap-free piece of a track is fitted by a
cubic smoothing spline of x(t) and y(t) (``scipy.interpolate.UnivariateSpline``, residual
budget ``smoothing`` m per sample) and evaluated at the environment's 100 Hz. A person's
heading is the direction of the smoothed velocity (held while slower than 0.2 m/s), so the
lateral speed of the state vector is about zero; yaw rate is the derivative of the unwrapped
heading.

Initial heading and speed (:meth:`SmoothedPiece.lead_in_velocity`): of the mean smoothed
velocity over a window just before the cut (over the cut's first window when the track starts
later): people start to avoid each other 2-3 s before they meet, and a line taken from inside
the cut would already lean with the avoidance and hide it.
"""

from __future__ import annotations

import warnings

import numpy as np

from .loaders import Track

__all__ = ["SmoothedPiece", "gap_free_pieces", "heading_from_velocity"]

_HOLD_SPEED = 0.2
_GAP_FACTOR = 1.5


def gap_free_pieces(track: Track):
    """Contiguous pieces (slices) of a track, split where a step exceeds 1.5 native steps."""
    if len(track) < 2:
        return [slice(0, len(track))]
    d = np.diff(track.frames)
    step = np.min(d)
    cuts = np.flatnonzero(d > _GAP_FACTOR * step) + 1
    bounds = [0, *cuts.tolist(), len(track)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


class SmoothedPiece:
    """Smoothing splines of one contiguous track piece, evaluated on demand."""

    def __init__(self, times: np.ndarray, positions: np.ndarray, smoothing: float):
        from scipy.interpolate import CubicSpline, UnivariateSpline

        self.t_first, self.t_last = float(times[0]), float(times[-1])
        n = times.shape[0]
        if n >= 4 and smoothing > 0:
            with warnings.catch_warnings():
                # FITPACK warns when the residual budget cannot be met exactly; the fit is
                # still the smoothest it found, which is what is wanted here.
                warnings.simplefilter("ignore")
                self.splines = [UnivariateSpline(times, positions[:, c], k=3,
                                                 s=n * smoothing ** 2) for c in (0, 1)]
            self.derivs = [s.derivative() for s in self.splines]
        else:
            self.splines = [CubicSpline(times, positions[:, c]) for c in (0, 1)]
            self.derivs = [s.derivative() for s in self.splines]

    def position(self, t):
        return np.stack([s(t) for s in self.splines], axis=-1)

    def velocity(self, t):
        return np.stack([d(t) for d in self.derivs], axis=-1)

    def lead_in_velocity(self, t0: float, window: float, dt: float) -> np.ndarray:
        """Mean velocity (2,) m/s over the ``window`` s before ``t0``, or after it when the
        piece starts less than half a window before ``t0``."""
        lo = max(self.t_first, t0 - window)
        if t0 - lo < 0.5 * window:
            lo, hi = t0, min(self.t_last, t0 + window)
        else:
            hi = t0
        return self.velocity(np.arange(lo, hi + 0.5 * dt, dt)).mean(axis=0)


def heading_from_velocity(velocity: np.ndarray, fallback: float) -> np.ndarray:
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    raw = np.arctan2(velocity[:, 1], velocity[:, 0])
    valid = speed >= _HOLD_SPEED
    if not valid.any():
        return np.full(velocity.shape[0], fallback)
    idx = np.where(valid, np.arange(valid.size), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = np.flatnonzero(valid)[0]
    return np.unwrap(raw[idx])
