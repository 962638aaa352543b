"""Two-person passing encounters cut from real pedestrian tracks, as 26-dim training sequences.

Data: ETH (S. Pellegrini, A. Ess, K. Schindler, L. van Gool, "You'll never walk alone: modeling
social behavior for multi-target tracking", ICCV 2009) and UCY (A. Lerner, Y. Chrysanthou,
D. Lischinski, "Crowds by Example", Computer Graphics Forum 26(3), 2007).

An encounter (:func:`extract_pairs`) is two people of one file who

1. are both tracked without a gap over a cut of ``duration`` s (default 4 s, the paper's
   interaction length) that holds their closest approach at least ``min_margin`` s from
   either end (so that they did approach, then part);
2. come within ``min_distance`` m of each other (centre to centre);
3. walk at ``min_speed`` m/s or more as they enter the cut (initial speed, see
   :mod:`.smoothing`; standing people have no heading);
4. head towards or across each other: the angle between their initial headings (mean velocity
   direction over the ``heading_window`` s leading up to the cut) is
   ``min_crossing_angle_deg`` or more;
5. are not walking together: over their common time, a pair whose headings stay within
   ``group_heading_deg`` of each other for ``group_fraction`` of it while their distance
   stays under ``group_distance`` m and varies by less than ``group_distance_range`` m is a
   group, not an encounter (groups are common in these scenes, see the data's README).

Each kept pair is resampled to the environment's 100 Hz (``dt`` = 0.01 s) by smoothing
splines (:mod:`.smoothing`, which also says how the initial heading and speed are taken) and
becomes a :class:`~policies.realdata.encounter.Pair`, with a reference line per person chosen
by ``goal`` (:mod:`.encounter`).

Labels (heuristic, self relative to its initial line, from the cut's start to the closest
approach): ``lateral`` = the signed peak offset from the line (m, left positive), ``speed_drop``
= 1 - min speed / initial speed. ``swerve_left`` / ``swerve_right`` when
``|lateral| >= lateral_threshold``, ``slow`` when ``speed_drop >= slow_threshold``, the larger
relative excess deciding when both hold, else ``straight``. Curved walkways read as swerves.

``python -m policies.realdata.pairs DIR`` prints how many pairs every scene under DIR gives.
"""

from __future__ import annotations

import sys
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from recursive_crowd_env.constants import DT
from recursive_crowd_env.state_vector import wrap_angle

from .encounter import INTERACTION_DISTANCE, Pair, RawWindow
from .loaders import Track, TrackFile, load_tracks, resolve_scene, scene_files
from .smoothing import SmoothedPiece, gap_free_pieces, heading_from_velocity

__all__ = [
    "GOAL_MODES",
    "INTERACTION_DISTANCE",
    "LABELS",
    "REJECT_REASONS",
    "Pair",
    "PairParams",
    "PairStats",
    "RawWindow",
    "count_pairs",
    "extract_pairs",
    "scene_pairs",
    "training_views",
]

LABELS = ("straight", "swerve_left", "swerve_right", "slow")
GOAL_MODES = ("initial_heading", "cut_end", "track_end")
REJECT_REASONS = ("too_far", "too_short", "together", "standing", "parallel")

_GOAL_DISTANCE = 10.0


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
        for sl in gap_free_pieces(tr):
            if sl.stop - sl.start >= 2:
                pieces.append((pid, tr, sl))
    smooth_cache: dict[tuple[int, int], SmoothedPiece] = {}

    def smooth(pid, tr, sl):
        key = (pid, sl.start)
        if key not in smooth_cache:
            smooth_cache[key] = SmoothedPiece(tr.times[sl], tr.positions[sl], params.smoothing)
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
        h = heading_from_velocity(velocities[k], fallback)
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
