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
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from policies.argtypes import non_negative_int, positive_int  # noqa: E402

from . import provenance  # noqa: E402
from .realdata_cases import (  # noqa: E402
    FRAMES_PER_STEP,
    N_OBS,
    N_PRED,
    REALDATA,
    STEP_DT,
    SYNTHETIC,
    TRAIN_ONLY,
    LibraryPredictors,
    RealdataError,
    discover_scenes,
    evaluate,
    rounded,
    scene_cases,
    summarise,
)
from .realdata_libraries import realdata_library, synthetic_library  # noqa: E402
from .realdata_report import format_report, plot_cases, verdict_lines  # noqa: E402

PROG = "recursive-crowd-bench realdata"


# -- arguments --------------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``recursive-crowd-bench realdata``."""
    parser.add_argument("--data", required=True, metavar="DIR",
                        help="pedestrian data directory, one folder per scene "
                             "(e.g. ../shared/data/pedestrians)")
    parser.add_argument("--protocol", choices=("encounters", "field"), default="encounters",
                        help="encounters: the two-person encounters with the HMM predictions "
                             "(default); field: every window of every pedestrian with the "
                             "baselines, the HMM methods and the window primitives, subsets "
                             "all/moving/interacting/encounters")
    parser.add_argument("--no-crowd", action="store_true",
                        help="--protocol field: skip the social-force and ORCA predictions")
    parser.add_argument("--no-hmm", action="store_true",
                        help="--protocol field: skip the HMM predictions")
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
                        help="training processes, and --protocol field's prediction "
                             "processes (default: all cores)")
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
        if getattr(args, "protocol", "encounters") == "field":
            from .realdata_field import run_field

            return run_field(args)
        return _run(args)
    except (RealdataError, TrackFormatError) as exc:
        sys.stderr.write(f"{PROG}: error: {' '.join(str(exc).split())}\n")
        return 2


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
            "scoring_floor_sd": {"velocity": rounded(np.sqrt(floor[0]), 4),
                                 "joints": rounded(np.sqrt(floor[3]), 4),
                                 "partner": rounded(np.sqrt(floor[23]), 4)},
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


if __name__ == "__main__":
    raise SystemExit(main())
