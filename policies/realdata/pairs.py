"""Two-person passing encounters cut from real pedestrian tracks, as 26-dim training sequences.

Data: ETH (S. Pellegrini, A. Ess, K. Schindler, L. van Gool, "You'll never walk alone: modeling
social behavior for multi-target tracking", ICCV 2009) and UCY (A. Lerner, Y. Chrysanthou,
D. Lischinski, "Crowds by Example", Computer Graphics Forum 26(3), 2007).

An encounter (:func:`extract_pairs`) is two people of one file who

1. are both tracked without a gap over a cut of ``duration`` s (default 4 s, the paper's
   interaction length) that holds their closest approach at least ``min_margin`` s from
   either end (so that they did approach, then part);
2. come within ``min_distance`` m of each other (centre to centre);
3. walk at ``min_speed`` m/s or more as they enter the cut (initial speed, below; standing
   people have no heading);
4. head towards or across each other: the angle between their initial headings (mean velocity
   direction over the ``heading_window`` s leading up to the cut, see below) is
   ``min_crossing_angle_deg`` or more;
5. are not walking together: over their common time, a pair whose headings stay within
   ``group_heading_deg`` of each other for ``group_fraction`` of it while their distance
   stays under ``group_distance`` m and varies by less than ``group_distance_range`` m is a
   group, not an encounter (groups are common in these scenes, see the data's README).

Each kept pair is resampled to the environment's 100 Hz (``dt`` = 0.01 s) by a cubic smoothing
spline of x(t) and y(t) (``scipy.interpolate.UnivariateSpline``, residual budget
``smoothing`` m per sample: the annotations are clicked by hand and an interpolating spline
turns their centimetre jitter into yaw rates of 0.3 rad/s on straight walks). A person's heading
is the direction of the smoothed velocity (held while slower than 0.2 m/s), so the lateral speed
of the state vector is about zero; yaw rate is the derivative of the unwrapped heading. The
26-dim vectors are :func:`recursive_crowd_env.kinematics.state_sequence`, joints from the gait
model, seen from each person in turn.

Initial heading and speed: of the mean smoothed velocity over the ``heading_window`` s just
before the cut (over the cut's first ``heading_window`` s when the track starts later): people
start to avoid each other 2-3 s before they meet, and a line taken from inside the cut would
already lean with the avoidance and hide it.

Reference line (frame "reference"): start = the person's position at the cut's first frame; the
goal, by ``goal``: "initial_heading" (default) a point 10 m along the initial heading, the line
an environment walker heading to a far goal would have, against which a swerve shows as a
lateral offset; "cut_end" the person's last position in the cut (a swerve that does not return
then tilts the line and partly hides itself); "track_end" the last position of the whole track
(the nearest thing to where the person was going).

Labels (heuristic, self relative to its initial line, from the cut's start to the closest
approach): ``lateral`` = the signed peak offset from the line (m, left positive), ``speed_drop``
= 1 - min speed / initial speed. ``swerve_left`` / ``swerve_right`` when
``|lateral| >= lateral_threshold``, ``slow`` when ``speed_drop >= slow_threshold``, the larger
relative excess deciding when both hold, else ``straight``. Curved walkways read as swerves.

For the prediction benchmark, every :class:`Pair` keeps the raw (native-rate, 2.5 Hz) tracks of
both people and :meth:`Pair.raw_window` cuts the usual 8-observed / 12-predicted steps of one of
them around the closest approach, with the other's positions at the same frames.

``python -m policies.realdata.pairs DIR`` prints how many pairs every scene under DIR gives.
"""

from __future__ import annotations

import sys
import warnings
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from recursive_crowd_env.constants import DT
from recursive_crowd_env.kinematics import state_sequence
from recursive_crowd_env.state_vector import PARTNER_FRAMES, wrap_angle, wrap_relative_heading

from .loaders import Track, TrackFile, load_tracks, resolve_scene, scene_files

LABELS = ("straight", "swerve_left", "swerve_right", "slow")
GOAL_MODES = ("initial_heading", "cut_end", "track_end")
REJECT_REASONS = ("too_far", "too_short", "together", "standing", "parallel")

INTERACTION_DISTANCE = 3.5
"""``conditions["interaction_start"]``: when the two first come this close, m (as the synthetic
demonstrations, whose recogniser window starts with the partner about 3-3.5 m away)."""

_HOLD_SPEED = 0.2
_GOAL_DISTANCE = 10.0
_GAP_FACTOR = 1.5


@dataclass(frozen=True)
class PairParams:
    """Thresholds of :func:`extract_pairs`, with units (see the module docstring)."""

    min_distance: float = 1.5
    min_crossing_angle_deg: float = 45.0
    duration: float = 4.0
    min_margin: float = 1.0
    min_speed: float = 0.4
    heading_window: float = 1.0
    group_heading_deg: float = 30.0
    group_fraction: float = 0.8
    group_distance: float = 2.5
    group_distance_range: float = 1.0
    smoothing: float = 0.04
    lateral_threshold: float = 0.25
    slow_threshold: float = 0.25
    goal: str = "initial_heading"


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


@dataclass
class PairStats:
    """How the candidate pairs of one file fared: ``candidates`` (pairs seen at the same time),
    ``rejected`` {reason: count} (reasons in :data:`REJECT_REASONS`), ``kept``."""

    candidates: int = 0
    rejected: Counter = field(default_factory=Counter)
    kept: int = 0
    labels: Counter = field(default_factory=Counter)


def _as_tracks(tracks) -> tuple[dict[int, Track], str, str]:
    if isinstance(tracks, TrackFile):
        return tracks.tracks, tracks.scene, tracks.name
    if not isinstance(tracks, Mapping):
        raise TypeError("tracks must be a TrackFile or a mapping {id: Track or (times, pos)}")
    out: dict[int, Track] = {}
    steps = []
    raw = {}
    for pid, tr in tracks.items():
        if isinstance(tr, Track):
            out[int(pid)] = tr
            continue
        times, pos = (np.asarray(a, dtype=float) for a in tr)
        if pos.ndim != 2 or pos.shape[1] != 2 or pos.shape[0] != times.shape[0]:
            raise ValueError(f"track {pid}: need times (T,) and positions (T, 2)")
        raw[int(pid)] = (times, pos)
        if times.shape[0] > 1:
            steps.append(np.min(np.diff(times)))
    if raw:
        step = min(steps) if steps else 1.0
        for pid, (times, pos) in raw.items():
            out[pid] = Track(pid, np.round(times / step).astype(np.int64), times, pos)
    return out, "", ""


def _segments(track: Track):
    """Contiguous pieces (slices) of a track, split where a step exceeds 1.5 native steps."""
    if len(track) < 2:
        return [slice(0, len(track))]
    d = np.diff(track.frames)
    step = np.min(d)
    cuts = np.flatnonzero(d > _GAP_FACTOR * step) + 1
    bounds = [0, *cuts.tolist(), len(track)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


class _Smooth:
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


def _heading_from_velocity(velocity: np.ndarray, fallback: float) -> np.ndarray:
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    raw = np.arctan2(velocity[:, 1], velocity[:, 0])
    valid = speed >= _HOLD_SPEED
    if not valid.any():
        return np.full(velocity.shape[0], fallback)
    idx = np.where(valid, np.arange(valid.size), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = np.flatnonzero(valid)[0]
    return np.unwrap(raw[idx])


def _label(positions, velocities, start, v0, i_closest, params: PairParams):
    direction = v0 / np.hypot(*v0)
    normal = np.array([-direction[1], direction[0]])
    lateral = (positions[: i_closest + 1] - start) @ normal
    peak = float(lateral[np.argmax(np.abs(lateral))])
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    v0 = float(np.hypot(*v0))
    drop = float(1.0 - np.min(speed[: i_closest + 1]) / max(v0, 1e-9))
    lat_excess = abs(peak) / params.lateral_threshold
    slow_excess = drop / params.slow_threshold
    if lat_excess >= 1.0 and lat_excess >= slow_excess:
        label = "swerve_left" if peak > 0 else "swerve_right"
    elif slow_excess >= 1.0:
        label = "slow"
    else:
        label = "straight"
    return label, peak, drop


def _is_group(d, ha, hb, params: PairParams) -> bool:
    if d.size < 2:
        return False
    parallel = np.abs(wrap_angle(hb - ha)) <= np.deg2rad(params.group_heading_deg)
    return bool(np.mean(parallel) >= params.group_fraction
                and np.max(d) <= params.group_distance
                and np.max(d) - np.min(d) <= params.group_distance_range)


def extract_pairs(tracks, dt: float = DT, *, scene: str | None = None,
                  source: str | None = None, params: PairParams | None = None,
                  stats: PairStats | None = None, **overrides) -> list[Pair]:
    """Every passing encounter of one file of tracks, resampled to ``dt`` s.

    Args:
        tracks: a :class:`~policies.realdata.loaders.TrackFile` or ``{id: Track}`` or
            ``{id: (times (T,) s, positions (T, 2) m)}``; ids unique within the file.
        dt: output step, s (the environment's 0.01 s by default).
        scene, source: names recorded in the conditions (default from the TrackFile).
        params: thresholds; keyword overrides (``min_distance=1.0``, ...) replace fields.
        stats: if given, filled with counts of candidates, rejections by reason and labels.

    Returns:
        Pairs sorted by (closest frame, ids); each yields two training views
        (:meth:`Pair.views`).
    """
    params = params or PairParams()
    if overrides:
        params = PairParams(**{**params.__dict__, **overrides})
    if params.goal not in GOAL_MODES:
        raise ValueError(f"unknown goal mode {params.goal!r}; expected one of {GOAL_MODES}")
    table, scene0, source0 = _as_tracks(tracks)
    scene = scene0 if scene is None else scene
    source = source0 if source is None else source
    stats = stats if stats is not None else PairStats()
    n_cut = int(round(params.duration / dt))
    cos_min = np.cos(np.deg2rad(params.min_crossing_angle_deg))

    pieces = []  # (pid, Track, slice)
    for pid in sorted(table):
        tr = table[pid]
        for sl in _segments(tr):
            if sl.stop - sl.start >= 2:
                pieces.append((pid, tr, sl))
    smooth_cache: dict[tuple[int, int], _Smooth] = {}

    def smooth(pid, tr, sl):
        key = (pid, sl.start)
        if key not in smooth_cache:
            smooth_cache[key] = _Smooth(tr.times[sl], tr.positions[sl], params.smoothing)
        return smooth_cache[key]

    pairs: list[Pair] = []
    for ia in range(len(pieces)):
        pa, ta, sa = pieces[ia]
        fa = ta.frames[sa]
        for ib in range(ia + 1, len(pieces)):
            pb, tb, sb = pieces[ib]
            if pb == pa:
                continue
            fb = tb.frames[sb]
            if fb[0] > fa[-1] or fa[0] > fb[-1]:
                continue
            common, ca, cb = np.intersect1d(fa, fb, assume_unique=True, return_indices=True)
            if common.size < 2:
                continue
            stats.candidates += 1
            xa, xb = ta.positions[sa][ca], tb.positions[sb][cb]
            d_raw = np.hypot(*(xa - xb).T)
            # The raw samples straddle the true minimum by at most half a step of relative
            # motion; 1 m of slack keeps every pair the splines could bring within range.
            if d_raw.min() > params.min_distance + 1.0:
                stats.rejected["too_far"] += 1
                continue
            times_c = ta.times[sa][ca]
            t_lo, t_hi = float(times_c[0]), float(times_c[-1])
            if t_hi - t_lo < params.duration - 1e-9:
                stats.rejected["too_short"] += 1
                continue
            spa, spb = smooth(pa, ta, sa), smooth(pb, tb, sb)
            grid = np.arange(t_lo, t_hi + 0.5 * dt, dt)
            grid = grid[grid <= t_hi + 1e-9]
            pos_a, pos_b = spa.position(grid), spb.position(grid)
            vel_a, vel_b = spa.velocity(grid), spb.velocity(grid)
            d = np.hypot(*(pos_a - pos_b).T)
            head_a = np.arctan2(vel_a[:, 1], vel_a[:, 0])
            head_b = np.arctan2(vel_b[:, 1], vel_b[:, 0])
            if _is_group(d, head_a, head_b, params):
                stats.rejected["together"] += 1
                continue
            i_min = int(np.argmin(d))
            if d[i_min] > params.min_distance:
                stats.rejected["too_far"] += 1
                continue
            margin = int(round(params.min_margin / dt))
            if i_min < margin or i_min > grid.size - 1 - margin:
                stats.rejected["too_short"] += 1
                continue
            s0 = int(np.clip(i_min - n_cut // 2, 0, grid.size - n_cut))
            if s0 + n_cut > grid.size or not (margin <= i_min - s0 <= n_cut - 1 - margin):
                stats.rejected["too_short"] += 1
                continue
            cut = slice(s0, s0 + n_cut)
            v_a0 = spa.lead_in_velocity(grid[s0], params.heading_window, dt)
            v_b0 = spb.lead_in_velocity(grid[s0], params.heading_window, dt)
            sp_a0, sp_b0 = np.hypot(*v_a0), np.hypot(*v_b0)
            if min(sp_a0, sp_b0) < params.min_speed:
                stats.rejected["standing"] += 1
                continue
            cos_ab = float(v_a0 @ v_b0 / (sp_a0 * sp_b0))
            if cos_ab > cos_min:
                stats.rejected["parallel"] += 1
                continue
            pair = _make_pair(params, dt, scene, source, (pa, pb), (ta, tb), (sa, sb),
                              grid[cut], (pos_a[cut], pos_b[cut]), (vel_a[cut], vel_b[cut]),
                              (v_a0, v_b0), i_min - s0, float(d[i_min]),
                              float(np.degrees(np.arccos(np.clip(cos_ab, -1.0, 1.0)))),
                              common, times_c, xa, xb)
            pairs.append(pair)
            stats.kept += 1
            stats.labels.update(pair.labels)
    pairs.sort(key=lambda p: (p.closest_frame, p.ids))
    return pairs


def _make_pair(params, dt, scene, source, ids, tracks, slices, grid, pos, vel, v0, i_closest,
               closest_distance, angle_deg, common, times_c, xa, xb) -> Pair:
    positions = np.stack(pos)
    velocities = np.stack(vel)
    headings, yaw_rates, starts, goals, labels, lateral, drops = [], [], [], [], [], [], []
    for k in (0, 1):
        fallback = float(np.arctan2(v0[k][1], v0[k][0]))
        h = _heading_from_velocity(velocities[k], fallback)
        headings.append(h)
        yaw_rates.append(np.gradient(h, dt))
        start = positions[k, 0].copy()
        direction = v0[k] / np.hypot(*v0[k])
        if params.goal == "initial_heading":
            goal = start + _GOAL_DISTANCE * direction
        elif params.goal == "cut_end":
            goal = positions[k, -1].copy()
        else:
            tr, sl = tracks[k], slices[k]
            goal = tr.positions[sl][-1].copy()
        starts.append(start)
        goals.append(goal)
        label, peak, drop = _label(positions[k], velocities[k], start, v0[k], i_closest,
                                   params)
        labels.append(label)
        lateral.append(peak)
        drops.append(drop)
    frame_of = np.interp(grid[[0, -1, i_closest]], times_c, common.astype(float))
    raw_closest = int(np.argmin(np.abs(times_c - grid[i_closest])))
    return Pair(
        scene=scene, source=source, ids=(int(ids[0]), int(ids[1])), dt=float(dt),
        t0=float(grid[0]), cut_frames=(int(round(frame_of[0])), int(round(frame_of[1]))),
        closest_frame=int(round(frame_of[2])), closest_time=float(grid[i_closest]),
        closest_distance=closest_distance, crossing_angle_deg=angle_deg,
        times=grid - grid[0], positions=positions, headings=np.stack(headings),
        velocities=velocities, yaw_rates=np.stack(yaw_rates), starts=np.stack(starts),
        goals=np.stack(goals), labels=(labels[0], labels[1]), lateral=np.array(lateral),
        speed_drop=np.array(drops), raw_frames=common.copy(), raw_times=times_c.copy(),
        raw_positions=np.stack([xa, xb]), raw_closest=raw_closest,
        raw_tracks=tuple(_piece(t, sl) for t, sl in zip(tracks, slices, strict=True)),
        goal_mode=params.goal,
        initial_velocities=np.stack(v0))


def _piece(track: Track, sl: slice) -> Track:
    return Track(track.ped_id, track.frames[sl].copy(), track.times[sl].copy(),
                 track.positions[sl].copy(),
                 None if track.velocities is None else track.velocities[sl].copy())


def training_views(pairs, frame: str = "reference"):
    """``(sequences [(T, 26)], labels [{"self", "other"}], conditions [dict])`` of both views
    of every pair, in pair order, person ``ids[0]`` first."""
    sequences, labels, conditions = [], [], []
    for pair in pairs:
        for seq, label, cond in pair.views(frame):
            sequences.append(seq)
            labels.append(label)
            conditions.append(cond)
    return sequences, labels, conditions


def scene_pairs(data_dir, scenes=None, dt: float = DT, file_dt: dict | None = None,
                **kwargs) -> dict[str, list[Pair]]:
    """``{"scene/file": [Pair]}`` for the given scenes (folder names, relative file paths or
    file names; default every scene under ``data_dir``). ``file_dt`` {file name: s per step}
    overrides the loader's physical default per file; ``kwargs`` go to :func:`extract_pairs`."""
    data_dir = Path(data_dir)
    if scenes is None:
        files = [p for paths in scene_files(data_dir).values() for p in paths]
    else:
        files = [p for s in scenes for p in resolve_scene(data_dir, s)]
    out: dict[str, list[Pair]] = {}
    for path in files:
        tracks = load_tracks(path, dt=(file_dt or {}).get(path.name))
        out[f"{path.parent.name}/{path.name}"] = extract_pairs(tracks, dt, **kwargs)
    return out


def count_pairs(data_dir, **kwargs) -> dict[str, dict]:
    """Per file under ``data_dir``: ``{"scene/file": {"dt", "tracks", "candidates",
    "rejected", "pairs", "labels"}}``; ``kwargs`` go to :func:`extract_pairs`."""
    out = {}
    for scene, paths in scene_files(data_dir).items():
        for path in paths:
            tracks = load_tracks(path)
            stats = PairStats()
            extract_pairs(tracks, stats=stats, **kwargs)
            out[f"{scene}/{path.name}"] = {
                "dt": tracks.dt, "tracks": len(tracks), "candidates": stats.candidates,
                "rejected": dict(stats.rejected), "pairs": stats.kept,
                "labels": dict(stats.labels)}
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or argv[0] in ("-h", "--help"):
        print("usage: python -m policies.realdata.pairs DATA_DIR", file=sys.stderr)
        return 2
    data_dir = Path(argv[0])
    if not data_dir.is_dir():
        print(f"no pedestrian data directory at {data_dir}", file=sys.stderr)
        return 1
    counts = count_pairs(data_dir)
    header = (f"{'scene/file':34s} {'dt s':>6s} {'tracks':>6s} {'cand.':>7s} {'pairs':>5s} "
              f"{'views':>5s}  labels (views)  rejected")
    print(header)
    total = 0
    for name, c in counts.items():
        labels = " ".join(f"{k}={v}" for k, v in sorted(c["labels"].items()))
        rejected = " ".join(f"{k}={v}" for k, v in sorted(c["rejected"].items()))
        print(f"{name:34s} {c['dt']:6.3f} {c['tracks']:6d} {c['candidates']:7d} "
              f"{c['pairs']:5d} {2 * c['pairs']:5d}  {labels}  [{rejected}]")
        total += c["pairs"]
    print(f"total {total} pairs ({2 * total} views); eth/ and eth_original/ hold the same people")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
