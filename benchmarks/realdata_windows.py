"""The field's test windows on real people: every pedestrian, every 8 + 12 step window.

Social-GAN (Gupta et al., CVPR 2018) and its successors evaluate every window of 8 observed
and 12 predicted steps (stride 1) of every pedestrian tracked over all 20 steps. This module
cuts those windows from one track file, labels them with subsets decided from the observation
only, and predicts them with the simple baselines.

Subsets (all from the 8 observed steps, never from the future):

- ``all``: every window.
- ``moving``: mean observed speed (the 7 observed step lengths over 7 steps' time) at least
  :data:`MOVING_SPEED`.
- ``interacting``: the constant-velocity predictions (last observed step) of the person and of
  someone else not in the person's group come within :data:`INTERACTION_DISTANCE` at some
  step of the next :data:`INTERACTION_HORIZON` seconds. "Someone else" is anyone tracked at the
  last two observed frames.
- A *group* member is someone tracked over all 8 observed steps, never farther than
  :data:`GROUP_DISTANCE` from the person in them, whose mean observed velocity differs from the
  person's by less than :data:`GROUP_VELOCITY`: people walking together, not passing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_OBS = 8
N_PRED = 12
MOVING_SPEED = 0.4
"""m/s: mean observed speed of a ``moving`` window at least this."""
INTERACTION_DISTANCE = 1.5
"""m: constant-velocity predictions closer than this make a window ``interacting``."""
INTERACTION_HORIZON = 4.8
"""s: how far ahead the interaction test looks (the 12 steps at 0.4 s)."""
GROUP_DISTANCE = 2.0
"""m: a group member stays within this over the whole observation."""
GROUP_VELOCITY = 0.5
"""m/s: a group member's mean observed velocity differs by less than this."""
MEAN_K = 4
"""Steps the mean-velocity baseline averages over."""
BASELINES = ("constant_velocity", f"constant_velocity_mean{MEAN_K}", "linear")


@dataclass
class Windows:
    """The windows of one file. ``positions`` (W, 20, 2) m, steps 0-7 observed; ``people``
    (W,) pedestrian ids; ``frames`` (W,) video frame of each window's first step;
    ``moving``, ``interacting`` (W,) bool; ``neighbours`` a list of W arrays (K, 2, 2): the
    others' positions at the last two observed steps (for the crowd-driven baselines);
    ``partners`` (W, 8, 2): the observed positions of the person an ``interacting`` window
    interacts with (:func:`interaction_partner`), NaN where untracked and in the other
    windows."""

    source: str
    dt: float
    positions: np.ndarray
    people: np.ndarray
    frames: np.ndarray
    moving: np.ndarray
    interacting: np.ndarray
    neighbours: list
    partners: np.ndarray

    def __len__(self) -> int:
        return int(self.positions.shape[0])


def frame_grid(track_file) -> tuple[np.ndarray, np.ndarray, int]:
    """``(grid (F, P, 2) m with NaN where untracked, pedestrian ids (P,), video frame of row
    0)`` of a :class:`~policies.realdata.loaders.TrackFile` on its frame step."""
    ids = np.array(sorted(track_file.tracks), dtype=np.int64)
    first = min(int(t.frames[0]) for t in track_file.tracks.values())
    last = max(int(t.frames[-1]) for t in track_file.tracks.values())
    step = track_file.frame_step
    grid = np.full(((last - first) // step + 1, len(ids), 2), np.nan)
    for j, ped in enumerate(ids):
        track = track_file.tracks[int(ped)]
        rows = (track.frames - first) // step
        on_grid = (track.frames - first) % step == 0
        grid[rows[on_grid], j] = track.positions[on_grid]
    return grid, ids, first


def extract_windows(track_file, dt: float | None = None) -> Windows:
    """Every 20-step window of every pedestrian of ``track_file`` (stride 1), labelled.

    Args:
        track_file: a :class:`~policies.realdata.loaders.TrackFile`.
        dt: seconds per step for the subsets' speeds and horizon; default the file's ``dt``.
    """
    dt = float(track_file.dt if dt is None else dt)
    grid, ids, first = frame_grid(track_file)
    n_frames, n_people = grid.shape[:2]
    length = N_OBS + N_PRED
    tracked = np.isfinite(grid[..., 0])
    positions, people, starts, moving, interacting, neighbours = [], [], [], [], [], []
    partners = []
    if n_frames >= length:
        # full[s, j]: person j tracked over the 20 steps starting at s.
        run = np.lib.stride_tricks.sliding_window_view(tracked, length, axis=0).all(axis=-1)
        for s, j in zip(*np.nonzero(run), strict=True):
            window = grid[s:s + length, j]
            obs_end = s + N_OBS - 1
            others = _others(grid, tracked, s, j)
            positions.append(window)
            people.append(ids[j])
            starts.append(first + s * track_file.frame_step)
            moving.append(mean_speed(window[:N_OBS], dt) >= MOVING_SPEED)
            k = interaction_partner(window[:N_OBS], grid[s:obs_end + 1, others], dt)
            interacting.append(k is not None)
            partners.append(np.full((N_OBS, 2), np.nan) if k is None
                            else grid[s:obs_end + 1, others[k]])
            neighbours.append(np.transpose(grid[obs_end - 1:obs_end + 1, others], (1, 0, 2))
                              [np.all(tracked[obs_end - 1:obs_end + 1, others], axis=0)])
    return Windows(
        str(track_file.path.name), dt,
        np.array(positions).reshape(-1, length, 2), np.array(people, dtype=np.int64),
        np.array(starts, dtype=np.int64), np.array(moving, dtype=bool),
        np.array(interacting, dtype=bool), neighbours,
        np.array(partners, dtype=float).reshape(-1, N_OBS, 2))


def _others(grid, tracked, s, j) -> np.ndarray:
    """Indices of the people other than ``j`` tracked at the last observed step."""
    at_end = tracked[s + N_OBS - 1].copy()
    at_end[j] = False
    return np.nonzero(at_end)[0]


def mean_speed(observed: np.ndarray, dt: float) -> float:
    """Mean speed (m/s) over the observed steps ``observed`` (N, 2)."""
    steps = np.diff(observed, axis=0)
    return float(np.hypot(steps[:, 0], steps[:, 1]).mean() / dt)


def is_group(observed: np.ndarray, other: np.ndarray, dt: float) -> bool:
    """Whether ``other`` (N, 2) walks with the person ``observed`` (N, 2) over the observation
    (see the module's docstring); False when ``other`` is not tracked throughout."""
    if not np.all(np.isfinite(other)):
        return False
    gap = np.hypot(*(other - observed).T)
    v_self = (observed[-1] - observed[0]) / ((len(observed) - 1) * dt)
    v_other = (other[-1] - other[0]) / ((len(other) - 1) * dt)
    return bool(gap.max() <= GROUP_DISTANCE
                and np.hypot(*(v_self - v_other)) < GROUP_VELOCITY)


def is_interacting(observed: np.ndarray, others: np.ndarray, dt: float) -> bool:
    """Whether the constant-velocity futures of the person ``observed`` (N, 2) and of one of
    ``others`` (N, K, 2, NaN where untracked) come within :data:`INTERACTION_DISTANCE` in the
    next :data:`INTERACTION_HORIZON` s, group members excluded."""
    return interaction_partner(observed, others, dt) is not None


def interaction_partner(observed: np.ndarray, others: np.ndarray, dt: float) -> int | None:
    """Index into ``others`` (N, K, 2) of the one whose constant-velocity future comes closest
    to the person's, when within :data:`INTERACTION_DISTANCE` (see :func:`is_interacting`);
    None when nobody does."""
    steps = np.arange(1, int(np.floor(INTERACTION_HORIZON / dt + 1e-9)) + 1)[:, None]
    own = observed[-1] + steps * (observed[-1] - observed[-2])
    best, best_gap = None, INTERACTION_DISTANCE
    for k in range(others.shape[1]):
        other = others[:, k]
        if not np.all(np.isfinite(other[-2:])) or is_group(observed, other, dt):
            continue
        theirs = other[-1] + steps * (other[-1] - other[-2])
        gap = float(np.hypot(*(own - theirs).T).min())
        if gap < best_gap:
            best, best_gap = k, gap
    return best


# -- baselines --------------------------------------------------------------------------------

def constant_velocity(observed: np.ndarray, n_pred: int = N_PRED, k: int = 1) -> np.ndarray:
    """(W, n_pred, 2): the mean step of the last ``k`` observed steps of ``observed``
    (W, N, 2), repeated from the last observed position (``k = 1``: the last step)."""
    step = (observed[:, -1] - observed[:, -1 - k]) / k
    ahead = np.arange(1, n_pred + 1)[None, :, None]
    return observed[:, -1:, :] + ahead * step[:, None, :]


def linear_fit(observed: np.ndarray, n_pred: int = N_PRED) -> np.ndarray:
    """(W, n_pred, 2): the least-squares straight line through each observation (W, N, 2),
    position against step, extrapolated."""
    n = observed.shape[1]
    t = np.arange(n, dtype=float)
    design = np.stack([np.ones(n), t], axis=1)
    coef = np.linalg.lstsq(design, observed.transpose(1, 0, 2).reshape(n, -1), rcond=None)[0]
    future = np.stack([np.ones(n_pred), np.arange(n, n + n_pred, dtype=float)], axis=1)
    return (future @ coef).reshape(n_pred, -1, 2).transpose(1, 0, 2)


def baseline_predictions(observed: np.ndarray) -> dict[str, np.ndarray]:
    """``{method: (W, 12, 2)}`` of the baselines in :data:`BASELINES`."""
    return {"constant_velocity": constant_velocity(observed),
            f"constant_velocity_mean{MEAN_K}": constant_velocity(observed, k=MEAN_K),
            "linear": linear_fit(observed)}


def displacement_errors(prediction: np.ndarray, future: np.ndarray) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """``(ADE (W,), FDE (W,))`` in m of ``prediction`` against ``future`` (W, 12, 2)."""
    d = np.hypot(*(prediction - future).transpose(2, 0, 1))
    return d.mean(axis=1), d[:, -1]


def cluster_bootstrap(values: np.ndarray, clusters: np.ndarray, seed: int,
                      n_boot: int = 2000) -> tuple[float, float]:
    """95 % percentile interval of the mean of ``values`` (W,), resampling the clusters
    (people) with replacement and keeping each one's windows together."""
    labels, index = np.unique(clusters, return_inverse=True)
    sums = np.bincount(index, weights=values, minlength=len(labels))
    counts = np.bincount(index, minlength=len(labels)).astype(float)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(labels), size=(n_boot, len(labels)))
    weights = np.stack([np.bincount(d, minlength=len(labels)) for d in draws])
    means = (weights @ sums) / (weights @ counts)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)
