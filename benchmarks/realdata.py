"""How well the project predicts real people: ETH/UCY, leave one scene out.

    python -m benchmarks.realdata --data ../shared/data/pedestrians --out results/realdata
    recursive-crowd-bench realdata --data DIR [--test-scene NAME] [--out OUT] [--max-pairs N]

Data: ETH (S. Pellegrini, A. Ess, K. Schindler, L. van Gool, "You'll never walk alone: modeling
social behavior for multi-target tracking", ICCV 2009) and UCY (A. Lerner, Y. Chrysanthou,
D. Lischinski, "Crowds by Example", Computer Graphics Forum 26(3), 2007), as the Social-GAN
files kept by Trajectron++ and OpenTraj (see the data's README). Not shipped with the project.

Protocol:

- DIR holds one folder per scene. Every folder is a test scene except ``train_only`` (only ever
  trains) and ``eth_original`` when ``eth`` is there too (the same people at another sampling:
  training on one while testing on the other would test on the training data).
- Test cases: the two-person encounters of the test scene (:func:`policies.realdata.extract_pairs`
  on the files read at 0.4 s per step, the field's convention, for every file including
  ``biwi_eth.txt``, whose real step is 0.667 s: its speeds then read 1.67 times too high). Each
  encounter gives up to two cases, each person in turn the *partner* whose future is predicted
  and the other the *observer*: :meth:`Pair.raw_window` cuts 8 observed and 12 future native
  steps (3.2 s and 4.8 s) with the closest approach inside the prediction. A case needs the
  observer tracked over the 8 observed steps.
- Methods, all starting at the partner's last observed position:
  constant velocity (the last observed step, repeated); level 0 (``HmmPredictor``: self-only
  recognition of the partner's recent states); level 1 (``RecursiveReasoner.predict(partner,
  observer, level=1)``: the partner responds to the observer, whom it models at level 0). The
  HMM methods see 100 Hz states, obtained by the pairs' own smoothing spline fitted to the 8
  observed samples only (the pair's stored 100 Hz views come from a spline over the whole
  track, future included, and cover only the 4 s cut). They use the last ``--window`` frames.
- Horizon: the primitives synthesise ``--horizon`` frames (default 200 = 2 s); the rest of the
  4.8 s continues at the synthesised path's final velocity (constant velocity), since a
  primitive is only 4 s long and by the time the prediction starts part of it is behind.
- Libraries: the synthetic one (shipped, or ``--synthetic-library``) and a real-data one
  trained on every other scene (``build_realdata_library``, at most ``--max-pairs`` encounters,
  the files at their physical step), cached under ``OUT/libraries``. Both are scored with the
  reference policies' variance floor (:func:`policies.recursive.scoring_floor`).
- ADE: mean distance over the 12 future steps, FDE: distance at the 12th, in metres, averaged
  over the cases of a scene; "mean" is the unweighted mean over scenes, as published tables do.
  These are encounters only, not every pedestrian of the scene: the figures are not directly
  comparable with published full-scene numbers.

Outputs: the markdown table on stdout, ``OUT/realdata.json`` and ``OUT/paths_<scene>.png``.
"""

from __future__ import annotations

from .provenance import limit_blas_threads

# Many small matrix products: BLAS threads would only fight over the cores.
limit_blas_threads()

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from policies.argtypes import non_negative_int, positive_int  # noqa: E402

from . import provenance  # noqa: E402

PROG = "recursive-crowd-bench realdata"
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


# -- arguments --------------------------------------------------------------------------------





def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``recursive-crowd-bench realdata``."""
    parser.add_argument("--data", required=True, metavar="DIR",
                        help="pedestrian data directory, one folder per scene "
                             "(e.g. ../shared/data/pedestrians)")
    parser.add_argument("--test-scene", action="append", default=None, metavar="NAME",
                        help="test only this scene (repeatable); default every scene but "
                             f"{TRAIN_ONLY}")
    parser.add_argument("--out", default="results/realdata", metavar="OUT",
                        help="output directory: realdata.json, plots, cached libraries "
                             "(default results/realdata)")
    parser.add_argument("--max-pairs", type=non_negative_int, default=100, metavar="N",
                        help="encounters used to train each real-data library (default 100; "
                             "0: all)")
    parser.add_argument("--max-test-pairs", type=non_negative_int, default=150, metavar="N",
                        help="encounters tested per scene, drawn by --seed (default 150; 0: all)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="draws the training and test encounters (default 0)")
    parser.add_argument("--window", type=positive_int, default=100, metavar="FRAMES",
                        help="100 Hz frames of the observation the HMMs score (default 100 = "
                             f"1 s; at most {(N_OBS - 1) * FRAMES_PER_STEP + 1})")
    parser.add_argument("--horizon", type=positive_int, default=200, metavar="FRAMES",
                        help="frames the primitives synthesise before constant velocity takes "
                             f"over (default 200 = 2 s; at most {N_PRED * FRAMES_PER_STEP})")
    parser.add_argument("--observer-predictor", choices=("constant_velocity", "hmm"),
                        default="constant_velocity",
                        help="how the level-1 partner predicts the observer at level 0")
    parser.add_argument("--velocity-sd", type=float, default=None, metavar="SD",
                        help="scoring floor on the trunk velocity, m/s and rad/s (default: "
                             "policies.recursive.scoring_floor's)")
    parser.add_argument("--partner-sd", type=float, default=None, metavar="SD",
                        help="scoring floor on the partner dims, m and rad (default: "
                             "scoring_floor's)")
    parser.add_argument("--synthetic-library", default=None, metavar="PATH",
                        help="a saved library (PATH.npz/.json) instead of the shipped one")
    parser.add_argument("--no-realdata-library", action="store_true",
                        help="skip training real-data libraries")
    parser.add_argument("--train-states", type=positive_int, default=None, metavar="N",
                        help="HMM states of the real-data primitives (default: training's, 30)")
    parser.add_argument("--train-iter", type=positive_int, default=None, metavar="N",
                        help="EM iterations at most (default: training's, 100)")
    parser.add_argument("--jobs", type=positive_int, default=None, metavar="N",
                        help="training processes (default: all cores)")
    parser.add_argument("--plots", type=non_negative_int, default=4, metavar="N",
                        help="cases plotted per scene (default 4; 0: no plots)")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.realdata",
        description="Predict real people (ETH/UCY), leave one scene out: constant velocity, "
                    "level-0 HMM and level-1 predictions, ADE/FDE per scene.")
    add_arguments(parser)
    return run(parser.parse_args(sys.argv[1:] if argv is None else argv))


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; 0 on success, 2 (one line on stderr) on bad arguments or data."""
    from policies.realdata.loaders import TrackFormatError

    try:
        return _run(args)
    except (RealdataError, TrackFormatError) as exc:
        sys.stderr.write(f"{PROG}: error: {' '.join(str(exc).split())}\n")
        return 2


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


def observed_views(observed: np.ndarray, window: int):
    """100 Hz :class:`View` of the partner and the observer from their (2, 8, 2) observed
    positions, as the pairs resample tracks (same spline, heading and state vector)."""
    # The pairs' private helpers, so that test inputs are resampled exactly as the real-data
    # primitives' training sequences were.
    from policies.history import Window
    from policies.realdata.pairs import PairParams, _heading_from_velocity, _Smooth
    from policies.recursive import View
    from recursive_crowd_env.constants import DT
    from recursive_crowd_env.kinematics import state_sequence

    n = observed.shape[1]
    t = np.arange(n) * STEP_DT
    grid = np.arange((n - 1) * FRAMES_PER_STEP + 1) * DT
    smoothing = PairParams().smoothing
    pos, vel, head, yaw, anchors, goals = [], [], [], [], [], []
    for k in (0, 1):
        spline = _Smooth(t, observed[k], smoothing)
        p, v = spline.position(grid), spline.velocity(grid)
        lead = v[grid <= _LEAD_IN + 1e-9].mean(axis=0)
        speed = float(np.hypot(*lead))
        direction = lead / speed if speed > 1e-9 else np.array([1.0, 0.0])
        h = _heading_from_velocity(v, float(np.arctan2(direction[1], direction[0])))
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
        x = state_sequence(pos[k][w_], head[k][w_], vel[k][w_], yaw[k][w_], pos[o][w_],
                           head[o][w_], dt=DT, frame="reference", start=anchors[k],
                           goal=goals[k])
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
        entry = {"ade": _r(ade.mean()), "fde": _r(fde.mean()),
                 "error_by_step": [_r(x, 3) for x in err.mean(axis=0)]}
        if method != "constant_velocity":
            diff = ade - cv_ade
            lo, hi = _bootstrap_mean(diff, rng)
            entry.update({"ade_minus_cv": _r(diff.mean()), "ade_minus_cv_ci95": [_r(lo), _r(hi)],
                          "closer_than_cv": _r(np.mean(diff < 0))})
        out.setdefault(method, {})[lib] = entry
    return out


def _r(x, digits: int = 4):
    x = float(x)
    return round(x, digits) if np.isfinite(x) else None


# -- libraries --------------------------------------------------------------------------------

def _fingerprint(files: list[Path]) -> list[list]:
    return [[f"{p.parent.name}/{p.name}", p.stat().st_size] for p in files]


def realdata_library(out_dir: Path, data_dir: Path, scenes: list[str], files: dict, args,
                     log):
    """The real-data library trained on ``scenes``, from the cache under ``out_dir`` or
    trained (and cached); ``(library, seconds, cached)``."""
    from policies.primitives.library import PrimitiveLibrary
    from policies.realdata import build_realdata_library

    training = {}
    if args.train_states is not None:
        training["n_states"] = args.train_states
    if args.train_iter is not None:
        training["n_iter"] = args.train_iter
    spec = {"scenes": scenes, "seed": args.seed, "max_pairs": args.max_pairs or None,
            "training": training,
            "files": _fingerprint([p for s in scenes for p in files[s]])}
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:10]
    stem = (f"real_{'+'.join(scenes)}_seed{args.seed}_pairs{args.max_pairs or 'all'}_"
            f"{digest}")
    path = out_dir / "libraries" / stem
    if path.with_suffix(".npz").exists() and path.with_suffix(".json").exists():
        t0 = time.perf_counter()
        return PrimitiveLibrary.load(path), time.perf_counter() - t0, True
    path.parent.mkdir(parents=True, exist_ok=True)
    log(f"training a real-data library on {', '.join(scenes)} "
        f"(at most {args.max_pairs or 'all'} encounters) ...")
    t0 = time.perf_counter()
    library = build_realdata_library(data_dir, scenes, seed=args.seed,
                                     max_pairs=args.max_pairs or None, n_jobs=args.jobs,
                                     training=training or None, path=path)
    return library, time.perf_counter() - t0, False


def synthetic_library(path):
    from policies.primitives import load_default_library
    from policies.primitives.library import PrimitiveLibrary

    return load_default_library() if path is None else PrimitiveLibrary.load(path)


# -- the run ----------------------------------------------------------------------------------

def _run(args) -> int:
    from policies.realdata.loaders import TrackFormatError

    t_start = time.perf_counter()
    data_dir = Path(args.data)
    tests, files, notes = discover_scenes(data_dir, args.test_scene)
    max_window = (N_OBS - 1) * FRAMES_PER_STEP + 1
    if args.window > max_window:
        raise RealdataError(f"--window {args.window} is longer than the observation "
                            f"({max_window} frames)")
    if args.horizon > N_PRED * FRAMES_PER_STEP:
        raise RealdataError(f"--horizon {args.horizon} is longer than the prediction "
                            f"({N_PRED * FRAMES_PER_STEP} frames)")
    floor = scoring_floor_of(args)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)

    def log(message):
        sys.stderr.write(f"[realdata {time.perf_counter() - t_start:6.1f} s] {message}\n")
        sys.stderr.flush()

    for note in notes:
        log(note)
    try:
        synthetic = synthetic_library(args.synthetic_library)
    except (OSError, ValueError) as exc:
        raise RealdataError(f"cannot load the synthetic library: {exc}") from None
    if synthetic.frame != "reference":
        raise RealdataError("the synthetic library must be built in the 'reference' frame")

    report = {
        "data_dir": str(data_dir),
        "command": command_line(args),
        "protocol": {
            "n_obs": N_OBS, "n_pred": N_PRED, "step_dt": STEP_DT,
            "window_frames": args.window, "horizon_frames": args.horizon,
            "extension": "constant velocity (the synthesised path's final velocity) after "
                         "the horizon",
            "observer_predictor": args.observer_predictor,
            "max_pairs": args.max_pairs or None, "max_test_pairs": args.max_test_pairs or None,
            "seed": args.seed,
            "scoring_floor_sd": {"velocity": _r(np.sqrt(floor[0]), 4),
                                 "joints": _r(np.sqrt(floor[3]), 4),
                                 "partner": _r(np.sqrt(floor[23]), 4)},
        },
        "notes": notes,
        "libraries": {SYNTHETIC: {"source": args.synthetic_library or "shipped default",
                                  "primitives": len(synthetic),
                                  "checksum": synthetic.checksum}},
        "machine": provenance.machine(("numpy",)),
        "git_commit": git_commit(),
        "scenes": {},
        "timings_s": {},
    }
    rows = {}
    plotted = {}
    for scene in tests:
        t_scene = time.perf_counter()
        cases, found, used, dropped = scene_cases(files[scene], scene, args.max_test_pairs,
                                                  args.seed)
        log(f"{scene}: {found} encounters, {used} tested, {len(cases)} cases (dropped: "
            f"{dropped['short_track']} tracked < {N_OBS + N_PRED} steps, "
            f"{dropped['observer_untracked']} observer untracked)")
        predictors = {SYNTHETIC: LibraryPredictors(synthetic, args.horizon,
                                                   args.observer_predictor, floor)}
        lib_info = None
        train = [s for s in files if s != scene]
        if args.no_realdata_library:
            pass
        elif not train:
            notes.append(f"{scene}: no other scene to train a real-data library on")
        else:
            try:
                library, seconds, cached = realdata_library(out_dir, data_dir, train, files,
                                                            args, log)
            except TrackFormatError:
                raise
            except ValueError as exc:
                notes.append(f"{scene}: no real-data library ({exc})")
            else:
                predictors[REALDATA] = LibraryPredictors(library, args.horizon,
                                                         args.observer_predictor, floor)
                real = library.info.get("realdata", {})
                lib_info = {"train_scenes": train, "primitives": len(library),
                            "pairs_found": real.get("pairs_found"),
                            "pairs_used": real.get("pairs_used"),
                            "checksum": library.checksum, "cached": cached,
                            "seconds": round(seconds, 1)}
                log(f"{scene}: real-data library of {len(library)} primitives "
                    f"({'cached' if cached else f'trained in {seconds:.0f} s'})")
        t_eval = time.perf_counter()
        preds, errors = evaluate(cases, predictors, args.window)
        t_done = time.perf_counter()
        summary = summarise(errors, args.seed)
        report["scenes"][scene] = {
            "files": [f"{scene}/{p.name}" for p in files[scene]],
            "pairs": used, "pairs_found": found, "cases": len(cases),
            "cases_dropped": dropped, "methods": summary,
            "realdata_library": lib_info,
        }
        report["timings_s"][scene] = {
            "total": round(t_done - t_scene, 1), "evaluation": round(t_done - t_eval, 1),
            "per_case_ms": round(1000 * (t_done - t_eval) / max(1, len(cases)), 1)}
        rows[scene] = summary
        log(f"{scene}: evaluated in {t_done - t_eval:.1f} s")
        if args.plots and cases:
            plotted[scene] = plot_cases(out_dir / f"paths_{scene}.png", scene, cases, preds,
                                        errors, args.plots)
    report["plots"] = {s: str(p) for s, p in plotted.items() if p}
    report["timings_s"]["total"] = round(time.perf_counter() - t_start, 1)
    text = format_report(report)
    report["verdict"] = verdict_lines(report)
    with open(out_dir / "realdata.json", "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=1)
        fh.write("\n")
    sys.stdout.write(text)
    log(f"wrote {out_dir / 'realdata.json'}")
    return 0


def scoring_floor_of(args) -> np.ndarray:
    """The per-dim variance floor (26,) the libraries are scored with."""
    from policies.recursive import scoring_floor

    sds = {}
    for name in ("velocity_sd", "partner_sd"):
        value = getattr(args, name, None)
        if value is None:
            continue
        if not (np.isfinite(value) and value > 0):
            raise RealdataError(f"--{name.replace('_', '-')} must be > 0, got {value}")
        sds[name] = value
    return scoring_floor(**sds)


def git_commit() -> str | None:
    """The project's commit (with "+dirty" when tracked files differ), or None outside git."""
    commit, dirty = provenance.git_commit()
    return None if commit is None else commit + ("+dirty" if dirty else "")


def command_line(args) -> str:
    """The ``python -m benchmarks.realdata`` command that repeats this run."""
    parts = ["python -m benchmarks.realdata", "--data", str(args.data)]
    for name in (args.test_scene or []):
        parts += ["--test-scene", name]
    defaults = argparse.ArgumentParser()
    add_arguments(defaults)
    for action in defaults._actions:
        if action.dest in ("help", "data", "test_scene") or not action.option_strings:
            continue
        value = getattr(args, action.dest, action.default)
        if value == action.default:
            continue
        flag = action.option_strings[0]
        parts += [flag] if value is True else [flag, str(value)]
    return " ".join(parts)


# -- reporting --------------------------------------------------------------------------------

def _keys(report) -> list[tuple[str, str]]:
    keys = [("constant_velocity", "none")]
    for method in ("hmm_level0", "level1"):
        for lib in (SYNTHETIC, REALDATA):
            if any(lib in s["methods"].get(method, {}) for s in report["scenes"].values()):
                keys.append((method, lib))
    return keys


def _entry(scene_report, method, lib):
    return scene_report["methods"].get(method, {}).get(lib)


def format_report(report) -> str:
    scenes = list(report["scenes"])
    keys = _keys(report)
    head = "| method | library | " + " | ".join(scenes) + " | mean |"
    sep = "|---|---|" + "---|" * (len(scenes) + 1)
    lines = [f"ADE / FDE, m ({N_OBS} observed steps, {N_PRED} predicted, {STEP_DT} s per step; "
             f"primitives synthesise {report['protocol']['horizon_frames'] / 100:g} s, then "
             "constant velocity)", "", head, sep]
    for method, lib in keys:
        cells, ades, fdes = [], [], []
        for s in scenes:
            e = _entry(report["scenes"][s], method, lib)
            if e is None or e["ade"] is None:
                cells.append("n/a")
                continue
            cells.append(f"{e['ade']:.2f} / {e['fde']:.2f}")
            ades.append(e["ade"])
            fdes.append(e["fde"])
        mean = f"{np.mean(ades):.2f} / {np.mean(fdes):.2f}" if len(ades) == len(scenes) \
            else "n/a"
        lines.append(f"| {METHOD_TITLES[method]} | {LIBRARY_TITLES[lib]} | "
                     + " | ".join(cells) + f" | {mean} |")
    lines.append("| encounters (cases) | | " + " | ".join(
        f"{report['scenes'][s]['pairs']} ({report['scenes'][s]['cases']})" for s in scenes)
        + " | |")
    lines += ["", "ADE minus constant velocity, m [95 % bootstrap interval]; share of cases "
              "closer than constant velocity", "", head, sep]
    for method, lib in keys[1:]:
        cells = []
        for s in scenes:
            e = _entry(report["scenes"][s], method, lib)
            if e is None or e.get("ade_minus_cv") is None:
                cells.append("n/a")
                continue
            lo, hi = e["ade_minus_cv_ci95"]
            ci = f" [{lo:+.2f}, {hi:+.2f}]" if lo is not None else ""
            cells.append(f"{e['ade_minus_cv']:+.2f}{ci}; {100 * e['closer_than_cv']:.0f} %")
        lines.append(f"| {METHOD_TITLES[method]} | {LIBRARY_TITLES[lib]} | "
                     + " | ".join(cells) + " | |")
    lines += ["", *verdict_lines(report)]
    if report["notes"]:
        lines += ["", "Notes: " + "; ".join(report["notes"]) + "."]
    return "\n".join(lines) + "\n"


def verdict_lines(report) -> list[str]:
    """Where each HMM prediction beats constant velocity on ADE (the 95 % interval of the
    paired difference below zero), where it loses (above zero) and where it is a tie."""
    out = []
    for method, lib in _keys(report)[1:]:
        better, worse, tie = [], [], []
        for s, sr in report["scenes"].items():
            e = _entry(sr, method, lib)
            if e is None or e.get("ade_minus_cv") is None:
                continue
            lo, hi = e["ade_minus_cv_ci95"]
            if hi is not None and hi < 0:
                better.append(s)
            elif lo is not None and lo > 0:
                worse.append(s)
            else:
                tie.append(s)
        parts = [f"beats constant velocity on {', '.join(better)}" if better else
                 "beats constant velocity on no scene"]
        if worse:
            parts.append(f"is worse on {', '.join(worse)}")
        if tie:
            parts.append(f"no clear difference on {', '.join(tie)}")
        out.append(f"- {METHOD_TITLES[method]}, {LIBRARY_TITLES[lib]} library: "
                   + "; ".join(parts) + ".")
    return out


def plot_cases(path: Path, scene: str, cases, preds, errors, n: int):
    """Up to ``n`` cases, chosen at quantiles of the constant-velocity error (typical to hard,
    not the ones that flatter a method), their real and predicted paths; the file written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cv = errors[("constant_velocity", "none")].mean(axis=1)
    order = np.argsort(cv)
    quantiles = np.linspace(0.25, 0.95, n) if n > 1 else np.array([0.5])
    picks = list(dict.fromkeys(int(order[int(q * (len(order) - 1))]) for q in quantiles))
    styles = {("constant_velocity", "none"): ("tab:gray", "--"),
              ("hmm_level0", SYNTHETIC): ("tab:blue", "-"),
              ("hmm_level0", REALDATA): ("tab:cyan", "-"),
              ("level1", SYNTHETIC): ("tab:red", "-"),
              ("level1", REALDATA): ("tab:orange", "-")}
    fig, axes = plt.subplots(1, len(picks), figsize=(4.2 * len(picks), 4.4), squeeze=False)
    for ax, i in zip(axes[0], picks, strict=True):
        c = cases[i]
        obs, fut = c.positions[:, :N_OBS], c.positions[:, N_OBS:]
        ax.plot(*obs[0].T, "k.-", label="partner, observed")
        ax.plot(*np.vstack([obs[0, -1:], fut[0]]).T, "g.-", label="partner, real future")
        other = c.positions[1]
        ax.plot(*other[np.isfinite(other[:, 0])].T, ".:", color="0.6", label="observer")
        for key, pred in preds.items():
            colour, ls = styles.get(key, ("k", "-"))
            lib = "" if key[1] == "none" else f" ({LIBRARY_TITLES[key[1]]})"
            ax.plot(*np.vstack([obs[0, -1:], pred[i]]).T, ls, color=colour, lw=1.2,
                    label=f"{METHOD_TITLES[key[0]]}{lib}")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{c.source} {c.ids[0]} (vs {c.ids[1]}): CV ADE {cv[i]:.2f} m",
                     fontsize=9)
        ax.set_xlabel("x, m")
    axes[0, 0].set_ylabel("y, m")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle(f"{scene}: predicted versus real paths (8 observed, 12 predicted steps)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.12, 1, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":
    raise SystemExit(main())
