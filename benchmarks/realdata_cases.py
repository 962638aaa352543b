"""The test cases of the real-data benchmark and their errors: scenes, encounters, predictions.

See :mod:`benchmarks.realdata` for the protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

N_OBS = 8
N_PRED = 12
STEP_DT = 0.4
"""Seconds per native step assumed for every test file (the field's convention)."""
FRAMES_PER_STEP = 40
"""100 Hz frames per native 0.4 s step."""
TRAIN_ONLY = "train_only"
SAME_PEOPLE = {"eth_original": "eth"}
"""Folder -> folder holding the same people; the first is dropped when both are present."""
SYNTHETIC = "synthetic"
REALDATA = "realdata"
METHODS = ("constant_velocity", "hmm_level0", "level1")
METHOD_TITLES = {"constant_velocity": "constant velocity", "hmm_level0": "level 0 (HMM)",
                 "level1": "level 1"}
LIBRARY_TITLES = {"none": "-", SYNTHETIC: "synthetic", REALDATA: "real, other scenes"}
_GOAL_DISTANCE = 10.0
_LEAD_IN = 1.0


class RealdataError(Exception):
    """A problem with the arguments or the data directory: one line, exit status 2."""


# -- scenes -----------------------------------------------------------------------------------

def discover_scenes(data_dir, test_scenes=None) -> tuple[list[str], dict[str, list[Path]], list]:
    """``(test scenes, {scene: files} of every usable scene, notes)`` under ``data_dir``."""
    from policies.realdata.loaders import scene_files

    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise RealdataError(f"no pedestrian data directory at {data_dir}")
    files = scene_files(data_dir)
    if not files:
        raise RealdataError(f"no scene folder with track files (*.txt) under {data_dir}")
    notes = []
    for dup, original in SAME_PEOPLE.items():
        if dup in files and original in files:
            del files[dup]
            notes.append(f"{dup}/ skipped: the same people as {original}/")
    candidates = [s for s in files if s != TRAIN_ONLY]
    if test_scenes:
        for name in test_scenes:
            if name == TRAIN_ONLY:
                raise RealdataError(f"{TRAIN_ONLY} only ever trains; choose another test scene")
            if name not in candidates:
                raise RealdataError(f"no test scene {name!r} under {data_dir}; "
                                    f"scenes there: {', '.join(candidates) or 'none'}")
        chosen = list(dict.fromkeys(test_scenes))
    else:
        chosen = candidates
    if not chosen:
        raise RealdataError(f"no test scene under {data_dir} (only {TRAIN_ONLY})")
    return chosen, files, notes


# -- test cases -------------------------------------------------------------------------------

@dataclass
class Case:
    """One prediction: ``positions`` (2, 20, 2) m, row 0 the partner (predicted), row 1 the
    observer, steps 0-7 observed."""

    scene: str
    source: str
    ids: tuple[int, int]
    frames: np.ndarray
    positions: np.ndarray
    closest_index: int


def scene_cases(files, scene: str, max_pairs: int, seed: int):
    """``(cases, pairs found, pairs used, {reason: cases dropped})`` of one test scene: a
    person tracked for less than 20 steps, or an observer not tracked over the 8 observed."""
    from policies.realdata import extract_pairs, load_tracks
    from policies.realdata.library import select_pairs

    pairs = []
    for path in files:
        pairs.extend(extract_pairs(load_tracks(path, dt=STEP_DT, scene=scene)))
    found = len(pairs)
    pairs = select_pairs(pairs, max_pairs or None, seed)
    cases, dropped = [], {"short_track": 0, "observer_untracked": 0}
    for pair in pairs:
        for person in (0, 1):
            w = pair.raw_window(N_OBS, N_PRED, person=person)
            if w is None:
                dropped["short_track"] += 1
                continue
            if not np.all(np.isfinite(w.positions[1, :N_OBS])):
                dropped["observer_untracked"] += 1
                continue
            cases.append(Case(scene, pair.source, w.ids, w.frames, w.positions,
                              int(w.closest_index)))
    return cases, found, len(pairs), dropped


def observed_views(observed: np.ndarray, window: int, joints: bool = True,
                   step_dt: float = STEP_DT):
    """100 Hz :class:`View` of the partner and the observer from their (2, 8, 2) observed
    positions, as the pairs resample tracks (same spline, heading and state vector).

    ``joints=False`` leaves the 20 joint dims at zero instead of running the gait model: the
    HMM predictions score only the trunk velocity and partner dims (``HmmPredictor``'s
    default dims, the reasoner's ``velocity_partner``), so they predict the same, faster."""
    # The pairs' private helpers, so that test inputs are resampled exactly as the real-data
    # primitives' training sequences were.
    from policies.history import Window
    from policies.realdata.pairs import PairParams
    from policies.realdata.smoothing import SmoothedPiece, heading_from_velocity
    from policies.recursive import View
    from recursive_crowd_env.constants import DT
    from recursive_crowd_env.kinematics import state_sequence
    from recursive_crowd_env.state_vector import partner_reference, trunk_velocity

    n = observed.shape[1]
    t = np.arange(n) * step_dt
    grid = np.arange(int(np.floor((n - 1) * step_dt / DT + 1e-6)) + 1) * DT
    smoothing = PairParams().smoothing
    pos, vel, head, yaw, anchors, goals = [], [], [], [], [], []
    for k in (0, 1):
        spline = SmoothedPiece(t, observed[k], smoothing)
        p, v = spline.position(grid), spline.velocity(grid)
        lead = v[grid <= _LEAD_IN + 1e-9].mean(axis=0)
        speed = float(np.hypot(*lead))
        direction = lead / speed if speed > 1e-9 else np.array([1.0, 0.0])
        h = heading_from_velocity(v, float(np.arctan2(direction[1], direction[0])))
        pos.append(p)
        vel.append(v)
        head.append(h)
        yaw.append(np.gradient(h, DT))
        anchors.append(p[0].copy())
        goals.append(p[0] + _GOAL_DISTANCE * direction)
    # The states only over the window: the gait model is a per-frame Python loop and most of
    # the cost, and a real person's gait phase is unknown anyway.
    w_ = slice(max(0, grid.size - window), grid.size)
    steps = np.arange(grid.size)[w_]
    views = []
    for k in (0, 1):
        o = 1 - k
        if joints:
            x = state_sequence(pos[k][w_], head[k][w_], vel[k][w_], yaw[k][w_], pos[o][w_],
                               head[o][w_], dt=DT, frame="reference", start=anchors[k],
                               goal=goals[k])
        else:
            x = np.zeros((steps.size, 26))
            x[:, 0:3] = trunk_velocity(head[k][w_], vel[k][w_], yaw[k][w_])
            x[:, 23:26] = partner_reference(anchors[k], goals[k], pos[k][w_], pos[o][w_],
                                            head[o][w_])
        w = Window(steps.copy(), pos[k][w_].copy(), head[k][w_].copy(), vel[k][w_].copy(),
                   x[:, 0:3].copy(), x[:, 3:23].copy())
        views.append(View(w, anchors[k], goals[k]))
    return views[0], views[1]


def extend_and_sample(path: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The 12 native future positions (12, 2) of a 100 Hz path (H, 2) that starts one frame
    after the last observation, moved so that it starts from ``start`` instead of the
    smoothed last position, continued at its final velocity past its end."""
    from recursive_crowd_env.constants import DT

    total = N_PRED * FRAMES_PER_STEP
    path = np.asarray(path, float)
    h = path.shape[0]
    if h < total:
        last = path[-1]
        velocity = (path[-1] - path[-2]) / DT if h >= 2 else np.zeros(2)
        k = np.arange(1, total - h + 1)[:, None] * DT
        path = np.concatenate([path, last + k * velocity])
    return path[FRAMES_PER_STEP - 1:total:FRAMES_PER_STEP] + start


def constant_velocity(observed: np.ndarray) -> np.ndarray:
    """(12, 2): the last observed native step repeated."""
    step = observed[-1] - observed[-2]
    return observed[-1] + np.arange(1, N_PRED + 1)[:, None] * step


class LibraryPredictors:
    """Level-0 and level-1 predictions of one library, floored as the reference policies
    score."""

    def __init__(self, library, horizon: int, observer_predictor: str, floor: np.ndarray):
        from policies.prediction import HmmPredictor
        from policies.recursive import RecursiveReasoner, floor_variances

        scored = floor_variances(library, floor)
        self.horizon = int(horizon)
        self.level0 = HmmPredictor(scored)
        self.reasoner = RecursiveReasoner(scored, horizon=self.horizon,
                                          predictor=observer_predictor)

    def predict(self, partner, observer):
        """``{"hmm_level0": (H, 2), "level1": (H, 2)}`` 100 Hz paths of the partner."""
        p0, _ = self.level0.predict(partner.window, self.horizon)
        p1, _, _ = self.reasoner.predict(partner, observer, level=1)
        return {"hmm_level0": p0, "level1": p1}


def evaluate(cases: list[Case], predictors: dict, window: int):
    """Per case: the 12 predicted positions of every (method, library) and the errors.

    Returns ``(predictions {(method, library): (N, 12, 2)}, errors {(method, library): (N, 12)})``.
    """
    keys = [("constant_velocity", "none")] + [(m, lib) for lib in predictors
                                              for m in ("hmm_level0", "level1")]
    preds = {k: np.zeros((len(cases), N_PRED, 2)) for k in keys}
    for i, case in enumerate(cases):
        obs = case.positions[:, :N_OBS]
        preds[("constant_velocity", "none")][i] = constant_velocity(obs[0])
        if predictors:
            partner, observer = observed_views(obs, window)
            start = obs[0, -1] - partner.window.positions[-1]
            for lib, pred in predictors.items():
                for method, path in pred.predict(partner, observer).items():
                    preds[(method, lib)][i] = extend_and_sample(path, start)
    truth = np.stack([c.positions[0, N_OBS:] for c in cases]) if cases else \
        np.zeros((0, N_PRED, 2))
    errors = {k: np.hypot(*(v - truth).transpose(2, 0, 1)) for k, v in preds.items()}
    return preds, errors


# -- statistics -------------------------------------------------------------------------------

def _bootstrap_mean(values: np.ndarray, rng, n_boot: int = 2000) -> tuple[float, float]:
    if values.size < 2:
        return float("nan"), float("nan")
    idx = rng.integers(0, values.size, size=(n_boot, values.size))
    means = values[idx].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def summarise(errors: dict, seed: int) -> dict:
    """``{method: {library: {"ade", "fde", ...}}}`` of one scene, m: the mean error at each of
    the 12 steps, and for the HMM methods the paired difference of ADE to constant velocity
    (mean and 95 % bootstrap interval) and the share of cases closer than constant velocity."""
    rng = np.random.default_rng(seed)
    cv_ade = errors[("constant_velocity", "none")].mean(axis=1)
    out: dict = {}
    for (method, lib), err in errors.items():
        ade, fde = err.mean(axis=1), err[:, -1]
        if ade.size == 0:
            out.setdefault(method, {})[lib] = {"ade": None, "fde": None}
            continue
        entry = {"ade": rounded(ade.mean()), "fde": rounded(fde.mean()),
                 "error_by_step": [rounded(x, 3) for x in err.mean(axis=0)]}
        if method != "constant_velocity":
            diff = ade - cv_ade
            lo, hi = _bootstrap_mean(diff, rng)
            entry.update({"ade_minus_cv": rounded(diff.mean()),
                          "ade_minus_cv_ci95": [rounded(lo), rounded(hi)],
                          "closer_than_cv": rounded(np.mean(diff < 0))})
        out.setdefault(method, {})[lib] = entry
    return out


def rounded(x, digits: int = 4):
    x = float(x)
    return round(x, digits) if np.isfinite(x) else None
