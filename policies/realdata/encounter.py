"""One passing encounter of two real people, resampled, and the two points of view on it.

A :class:`Pair` holds both people over the cut (:func:`~policies.realdata.pairs.extract_pairs`
makes them), each with a reference line: start = the person's position at the cut's first
frame; the goal, by the extraction's ``goal`` mode: "initial_heading" (default) a point 10 m
along the initial heading, the line an environment walker heading to a far goal would have,
against which a swerve shows as a lateral offset; "cut_end" the person's last position in the
cut (a swerve that does not return then tilts the line and partly hides itself); "track_end"
the last position of the whole track (the nearest thing to where the person was going).

The 26-dim vectors of a view are :func:`recursive_crowd_env.kinematics.state_sequence`, joints
from the gait model, seen from each person in turn.

For the prediction benchmark, every :class:`Pair` keeps the raw (native-rate, 2.5 Hz) tracks of
both people and :meth:`Pair.raw_window` cuts the usual 8-observed / 12-predicted steps of one of
them around the closest approach, with the other's positions at the same frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from recursive_crowd_env.kinematics import state_sequence
from recursive_crowd_env.state_vector import PARTNER_FRAMES, wrap_relative_heading

from .loaders import Track

__all__ = ["INTERACTION_DISTANCE", "Pair", "RawWindow"]

INTERACTION_DISTANCE = 3.5
"""``conditions["interaction_start"]``: when the two first come this close, m (as the synthetic
demonstrations, whose recogniser window starts with the partner about 3-3.5 m away)."""


@dataclass(frozen=True)
class RawWindow:
    """Native-rate steps of one person (row 0) and the other (row 1) at the same frames.

    ``frames`` (n,) video frames, ``times`` (n,) s (the loader's ``dt``; a benchmark wanting
    the conventional 0.4 s per step counts steps instead), ``positions`` (2, n, 2) m with NaN
    where the other is not tracked, ``n_obs`` steps observed first, ``ids`` (self, other),
    ``closest_index`` the window index nearest the closest approach.
    """

    frames: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    n_obs: int
    ids: tuple[int, int]
    closest_index: int


@dataclass
class Pair:
    """One encounter, both people resampled to ``dt`` over the cut.

    Index 0 of every two-row array is person ``ids[0]``, index 1 ``ids[1]``. ``times`` (T,) s
    from the cut's start; ``positions`` (2, T, 2) m; ``headings`` (2, T) rad (unwrapped);
    ``velocities`` (2, T, 2) m/s; ``yaw_rates`` (2, T) rad/s; ``starts``/``goals`` (2, 2) m of
    the reference lines; ``labels`` (2,), ``lateral`` (2,) m and ``speed_drop`` (2,) of the
    labelling heuristic. ``raw_*``: the native-rate samples of both over their whole common time
    (``raw_positions`` (2, K, 2) m), ``raw_closest`` the raw index nearest the closest approach;
    ``raw_tracks`` the two people's whole gap-free native-rate pieces that hold the cut.
    """

    scene: str
    source: str
    ids: tuple[int, int]
    dt: float
    t0: float
    cut_frames: tuple[int, int]
    closest_frame: int
    closest_time: float
    closest_distance: float
    crossing_angle_deg: float
    times: np.ndarray
    positions: np.ndarray
    headings: np.ndarray
    velocities: np.ndarray
    yaw_rates: np.ndarray
    starts: np.ndarray
    goals: np.ndarray
    labels: tuple[str, str]
    lateral: np.ndarray
    speed_drop: np.ndarray
    raw_frames: np.ndarray
    raw_times: np.ndarray
    raw_positions: np.ndarray
    raw_closest: int
    raw_tracks: tuple[Track, Track] = field(default=(), repr=False)
    goal_mode: str = "initial_heading"
    initial_velocities: np.ndarray | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def state_sequences(self, frame: str = "reference") -> np.ndarray:
        """(2, T, 26) state vectors, row k with person ``ids[k]`` as self."""
        if frame not in PARTNER_FRAMES:
            raise ValueError(f"unknown partner frame {frame!r}; expected one of {PARTNER_FRAMES}")
        if frame not in self._cache:
            out = []
            for k in (0, 1):
                o = 1 - k
                out.append(state_sequence(
                    self.positions[k], self.headings[k], self.velocities[k], self.yaw_rates[k],
                    self.positions[o], self.headings[o], dt=self.dt, frame=frame,
                    start=self.starts[k], goal=self.goals[k]))
            self._cache[frame] = np.stack(out)
        return self._cache[frame]

    def conditions(self, k: int, frame: str = "reference") -> dict:
        """JSON-ready metadata of the view with person ``ids[k]`` as self."""
        return {
            "source": "realdata",
            "scene": self.scene,
            "file": self.source,
            "self_id": int(self.ids[k]),
            "other_id": int(self.ids[1 - k]),
            "first_frame": int(self.cut_frames[0]),
            "last_frame": int(self.cut_frames[1]),
            "closest_frame": int(self.closest_frame),
            "crossing_angle_deg": round(float(self.crossing_angle_deg), 2),
            "lateral_deviation_m": round(float(self.lateral[k]), 4),
            "speed_drop": round(float(self.speed_drop[k]), 4),
            "self_speed": round(float(np.hypot(*self.initial_velocities[k])), 4),
            "other_speed": round(float(np.hypot(*self.initial_velocities[1 - k])), 4),
            "relative_heading": round(float(self._relative_heading(k)), 4),
            "encounter": self._encounter(k),
            "passing_side": self._passing_side(k),
            "closest_approach": round(float(self.closest_distance), 4),
            "closest_approach_time": round(float(self.closest_time - self.t0), 4),
            "interaction_start": round(float(self._interaction_start()), 4),
            "frame": frame,
            "goal": self.goal_mode,
        }

    def _line_heading(self, k: int) -> float:
        d = self.goals[k] - self.starts[k]
        return float(np.arctan2(d[1], d[0]))

    def _relative_heading(self, k: int) -> float:
        """The other's reference-line heading relative to one's own, (-pi/2, 3pi/2] rad."""
        return float(wrap_relative_heading(self._line_heading(1 - k) - self._line_heading(k)))

    def _encounter(self, k: int) -> str:
        """"head_on" (within 20 deg), "oblique_<side>" (20-50 deg off head-on), else
        "crossing_<side>", side = where the other starts, seen from one's own line."""
        off = abs(np.degrees(self._relative_heading(k)) - 180.0)
        if off <= 20.0:
            return "head_on"
        h = self._line_heading(k)
        side = (self.positions[1 - k, 0] - self.positions[k, 0]) @ np.array(
            [-np.sin(h), np.cos(h)])
        return f"{'oblique' if off <= 50.0 else 'crossing'}_{'left' if side > 0 else 'right'}"

    def _passing_side(self, k: int) -> str:
        """Side of one's trunk frame on which the other is at the closest approach."""
        i = int(round((self.closest_time - self.t0) / self.dt))
        h = self.headings[k, i]
        rel = self.positions[1 - k, i] - self.positions[k, i]
        return "left" if rel @ np.array([-np.sin(h), np.cos(h)]) > 0 else "right"

    def _interaction_start(self) -> float:
        """First time (s from the cut's start) the two are within ``INTERACTION_DISTANCE``."""
        d = np.hypot(*(self.positions[0] - self.positions[1]).T)
        below = np.flatnonzero(d <= INTERACTION_DISTANCE)
        return float(self.times[below[0]]) if below.size else 0.0

    def view_labels(self, k: int) -> dict[str, str]:
        """``{"self": ..., "other": ...}`` of the view with person ``ids[k]`` as self."""
        return {"self": self.labels[k], "other": self.labels[1 - k]}

    def views(self, frame: str = "reference") -> list[tuple[np.ndarray, dict, dict]]:
        """Both points of view as ``(sequence (T, 26), labels, conditions)``, labels as the
        synthetic demonstrations have them (``{"self": ..., "other": ...}``)."""
        seqs = self.state_sequences(frame)
        return [(seqs[k], self.view_labels(k), self.conditions(k, frame)) for k in (0, 1)]

    def sequences(self, frame: str = "reference"):
        """Both views as :class:`policies.primitives.recording.Demonstration`, the type
        of the synthetic demonstrations, person ``ids[0]`` first."""
        from policies.primitives.recording import Demonstration

        return [Demonstration(seq, labels, cond) for seq, labels, cond in self.views(frame)]

    def raw_window(self, n_obs: int = 8, n_pred: int = 12, person: int = 0,
                   closest_at: int | None = None) -> RawWindow | None:
        """``n_obs + n_pred`` consecutive native-rate steps of person ``ids[person]``, with the
        other's positions at the same frames, placed so that the closest approach falls at
        window index ``closest_at`` (default ``n_obs + n_pred // 2``, inside the prediction)
        where the person's track allows; None when that track is shorter than the window."""
        n = n_obs + n_pred
        me, other = self.raw_tracks[person], self.raw_tracks[1 - person]
        k = len(me)
        if k < n:
            return None
        if closest_at is None:
            closest_at = n_obs + n_pred // 2
        i_close = int(np.argmin(np.abs(me.frames - self.closest_frame)))
        s = int(np.clip(i_close - closest_at, 0, k - n))
        frames = me.frames[s:s + n]
        positions = np.full((2, n, 2), np.nan)
        positions[0] = me.positions[s:s + n]
        _, i_me, i_other = np.intersect1d(frames, other.frames, assume_unique=True,
                                          return_indices=True)
        positions[1, i_me] = other.positions[i_other]
        return RawWindow(frames.copy(), me.times[s:s + n].copy(), positions, n_obs,
                         (self.ids[person], self.ids[1 - person]), i_close - s)
