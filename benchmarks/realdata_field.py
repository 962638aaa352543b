"""The field's protocol on real people: every window of every pedestrian, per scene and subset.

``recursive-crowd-bench realdata --protocol field --data DIR --out OUT`` writes
``OUT/realdata.json`` in the schema ``{"protocol": {...}, "scenes": {SCENE: {SUBSET:
{"n_windows", "n_people", "methods": {METHOD: {"ade", "fde", "ade_ci95"}}}}}}``, SUBSET in
``all``, ``moving``, ``interacting`` (see :mod:`benchmarks.realdata_windows`) and
``encounters`` (the two-person encounter windows of the default protocol, each window once),
and ``"mean"`` over the scenes named in its ``"scenes"`` entry. eth is tested twice: ``eth``
read at the conventional 0.4 s per step and ``eth@0.667s`` at its real step (same windows and
ADE; the subsets' speeds and the interaction horizon change).

Methods: the baselines of :mod:`benchmarks.realdata_windows` and :mod:`benchmarks.realdata_crowd`,
the HMM methods of :mod:`benchmarks.realdata_hmm` (``hmm_level0_<library>``,
``hmm_level1_<library>``, the synthetic library and a real-data one trained on the other scene
folders) and the window primitives of :mod:`benchmarks.realdata_window_primitives`, learned
from the other scene folders. The costly predictions run in worker processes
(:mod:`benchmarks.realdata_field_jobs`).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from .realdata_cases import STEP_DT, RealdataError, discover_scenes, rounded, scene_cases
from .realdata_crowd import NEIGHBOUR_RANGE, SUBSTEP
from .realdata_windows import (
    GROUP_DISTANCE,
    GROUP_VELOCITY,
    INTERACTION_DISTANCE,
    INTERACTION_HORIZON,
    MEAN_K,
    MOVING_SPEED,
    N_OBS,
    N_PRED,
    baseline_predictions,
    cluster_bootstrap,
    displacement_errors,
    extract_windows,
)

SUBSETS = ("all", "moving", "interacting", "encounters")
ETH_REAL = "eth@0.667s"


def scene_windows(files, dt: float) -> list:
    """``[(file name, Windows)]`` of a scene's files read at ``dt`` s per step."""
    from policies.realdata import load_tracks

    return [(path.name, extract_windows(load_tracks(path, dt=dt))) for path in files]


def scene_errors(windows: list, predictions: list) -> dict:
    """``{"people": (W,) str, "keys": (W,) (file, id, first frame), "moving", "interacting":
    (W,) bool, "ade"/"fde": {method: (W,)}}`` over a scene's ``windows`` ``[(file name,
    Windows)]``, with the baselines and the further ``predictions`` ``[{method: (W_f, 12,
    2)}]`` of each file."""
    out = {"people": [], "keys": [], "moving": [], "interacting": [], "ade": {}, "fde": {}}
    for (name, w), extra in zip(windows, predictions, strict=True):
        out["people"].extend(f"{name}:{p}" for p in w.people)
        out["keys"].extend((name, int(p), int(f)) for p, f in zip(w.people, w.frames,
                                                                  strict=True))
        out["moving"].append(w.moving)
        out["interacting"].append(w.interacting)
        future = w.positions[:, N_OBS:]
        preds = baseline_predictions(w.positions[:, :N_OBS])
        preds.update(extra)
        for method, pred in preds.items():
            ade, fde = displacement_errors(pred, future)
            out["ade"].setdefault(method, []).append(ade)
            out["fde"].setdefault(method, []).append(fde)
    out["people"] = np.array(out["people"])
    for name in ("moving", "interacting"):
        out[name] = np.concatenate(out[name]).astype(bool)
    for name in ("ade", "fde"):
        out[name] = {m: np.concatenate(v) for m, v in out[name].items()}
    return out


def encounter_mask(files, scene: str, keys: list, seed: int) -> np.ndarray:
    """(W,) bool: the windows that are a partner's window of one of the scene's two-person
    encounters (:func:`~benchmarks.realdata_cases.scene_cases`, all of them, at 0.4 s per
    step), each window once however many encounters cut it."""
    cases, _, _, _ = scene_cases(files, scene, 0, seed)
    wanted = {(Path(c.source).name, int(c.ids[0]), int(c.frames[0])) for c in cases}
    index = {key: i for i, key in enumerate(keys)}
    missing = wanted - set(index)
    if missing:
        raise RealdataError(f"{scene}: {len(missing)} encounter windows are not among the "
                            f"scene's full 20-step windows")
    mask = np.zeros(len(keys), dtype=bool)
    mask[[index[key] for key in wanted]] = True
    return mask


def subset_cell(errors: dict, mask: np.ndarray, seed: int) -> dict:
    """One SUBSET entry of the schema from a scene's errors restricted to ``mask``."""
    people = errors["people"][mask]
    cell = {"n_windows": int(mask.sum()), "n_people": int(len(np.unique(people))),
            "methods": {}}
    for method in errors["ade"]:
        ade, fde = errors["ade"][method][mask], errors["fde"][method][mask]
        if not len(ade):
            cell["methods"][method] = {"ade": None, "fde": None, "ade_ci95": None}
            continue
        cell["methods"][method] = {
            "ade": rounded(ade.mean()), "fde": rounded(fde.mean()),
            "ade_ci95": [rounded(x) for x in cluster_bootstrap(ade, people, seed)]}
        if method != "constant_velocity":
            # Paired: the same windows, the same people drawn for both methods.
            diff = ade - errors["ade"]["constant_velocity"][mask]
            cell["methods"][method]["ade_minus_cv"] = rounded(diff.mean())
            cell["methods"][method]["ade_minus_cv_ci95"] = [
                rounded(x) for x in cluster_bootstrap(diff, people, seed)]
    return cell


def mean_entry(scenes: dict, names: list[str]) -> dict:
    """The unweighted mean over ``names`` of every (subset, method) ADE/FDE they all have."""
    out = {"scenes": names}
    for subset in SUBSETS:
        cells = [scenes[s][subset] for s in names if subset in scenes[s]]
        if len(cells) != len(names):
            continue
        methods = {}
        for method in cells[0]["methods"]:
            values = [c["methods"][method] for c in cells]
            if any(v["ade"] is None for v in values):
                continue
            methods[method] = {k: rounded(np.mean([v[k] for v in values]))
                               for k in ("ade", "fde")}
        out[subset] = {"n_windows": sum(c["n_windows"] for c in cells),
                       "n_people": sum(c["n_people"] for c in cells), "methods": methods}
    return out


def field_report(data_dir, test_scenes=None, seed: int = 0, encounters: bool = True,
                 crowd: bool = True, hmm_libraries=None, window_primitives: bool = True,
                 jobs: int | None = 1, log=lambda message: None) -> dict:
    """The ``realdata.json`` of the field's protocol (see the module's docstring).

    ``hmm_libraries(folder, train_folders, files)`` gives the ``{name: PrimitiveLibrary}`` the HMM
    methods of a test scene ``folder`` use (``hmm_level0_<name>``, ``hmm_level1_<name>``),
    trained on ``train_folders`` at most (``files``: ``{folder: [paths]}``); None: no HMM
    methods. ``jobs``: processes for the
    crowd simulations and HMM predictions (None: every core). ``window_primitives``: the
    method of :mod:`benchmarks.realdata_window_primitives`, learned from the other scene
    folders."""
    from policies.realdata.loaders import ETH_BIWI_DT

    from .realdata_field_jobs import run_field_jobs

    t0 = time.perf_counter()
    tests, files, notes = discover_scenes(data_dir, test_scenes)
    runs = [(scene, scene, STEP_DT) for scene in tests]
    if "eth" in tests:
        runs.insert(tests.index("eth") + 1, (ETH_REAL, "eth", ETH_BIWI_DT))
    windows = {name: scene_windows(files[folder], dt) for name, folder, dt in runs}
    log(f"windows cut in {time.perf_counter() - t0:.1f} s")
    libraries, objects, library_info = {}, {}, {}
    if hmm_libraries is not None:
        for name, folder, _ in runs:
            train = [s for s in files if s != folder]
            for lib_name, lib in hmm_libraries(folder, train, files).items():
                key = next((k for k, o in objects.items() if o is lib), f"{lib_name}:{folder}")
                objects[key] = lib
                libraries.setdefault(name, []).append(key)
                library_info.setdefault(lib_name, {})[folder] = {
                    "primitives": len(lib), "checksum": lib.checksum,
                    "train_scenes": None if lib_name == "synthetic" else train}
    t1 = time.perf_counter()
    heavy = run_field_jobs(windows, libraries, objects, crowd=crowd, jobs=jobs, log=log)
    log(f"crowd and HMM predictions in {time.perf_counter() - t1:.1f} s")
    learned = _window_primitives(windows, runs, files, seed, log) if window_primitives else {}
    scenes = {}
    for name, folder, dt in runs:
        extra = [heavy.get((name, f), {}) for f in range(len(windows[name]))]
        for f, preds in enumerate(learned.get(name, [])):
            extra[f].update(preds)
        errors = scene_errors(windows[name], extra)
        n = len(errors["people"])
        scenes[name] = {
            "all": subset_cell(errors, np.ones(n, dtype=bool), seed),
            "moving": subset_cell(errors, errors["moving"], seed),
            "interacting": subset_cell(errors, errors["interacting"], seed),
        }
        if encounters and dt == STEP_DT:
            scenes[name]["encounters"] = subset_cell(
                errors, encounter_mask(files[folder], folder, errors["keys"], seed), seed)
        log(f"{name}: {n} windows")
    averaged = [name for name, _, dt in runs if dt == STEP_DT]
    if averaged:
        scenes["mean"] = mean_entry(scenes, averaged)
    return {
        "protocol": {
            "name": "field: leave one scene out, every pedestrian, every window",
            "n_obs": N_OBS, "n_pred": N_PRED, "stride": 1, "step_dt": STEP_DT,
            "eth_real_step_dt": rounded(ETH_BIWI_DT) if "eth" in tests else None,
            "subsets": {
                "all": "every window of every pedestrian tracked over all 20 steps",
                "moving": f"mean observed speed >= {MOVING_SPEED} m/s",
                "interacting": f"constant-velocity predictions of the person and someone "
                               f"else within {INTERACTION_DISTANCE} m in the next "
                               f"{INTERACTION_HORIZON} s; group members excluded (tracked "
                               f"over the observation, always within {GROUP_DISTANCE} m, mean "
                               f"velocities less than {GROUP_VELOCITY} m/s apart)",
                "encounters": "secondary: the windows that are a partner's window of a "
                              "two-person encounter (the default protocol), each once; "
                              "chosen knowing the future, so not a test of prediction alone",
            },
            "methods": {
                "constant_velocity": "the last observed step, repeated",
                f"constant_velocity_mean{MEAN_K}": f"the mean of the last {MEAN_K} observed "
                                                   "steps, repeated",
                "linear": "least-squares straight line through the 8 observed positions",
                "social_force": "the person simulated by the project's social-force "
                                "function, desired velocity the last observed step's, among "
                                "the others moving at constant velocity",
                "orca": "the same with the project's ORCA function",
                "window_primitives_cv_correction": "primitives of task-shaped windows "
                                                   "(3.2 s + 4.8 s) learned from the other "
                                                   "scenes, the posterior-weighted lateral "
                                                   "correction to constant velocity in its "
                                                   "frame, on interacting windows; constant "
                                                   "velocity elsewhere",
                "hmm_level0_<library>": "the HMM level-0 prediction (self-only recognition "
                                        "of the last 1 s at 100 Hz, 2 s synthesis, then the "
                                        "synthesised final velocity)",
                "hmm_level1_<library>": "level 1 on interacting windows (the person responds "
                                        "to the one the interaction test found, predicted "
                                        "by constant velocity); level 0 elsewhere",
            },
            "libraries": {
                "synthetic": "the shipped synthetic library",
                "real": "real-data library trained on every other scene folder (including "
                        "train_only), 100 encounters drawn by the seed",
                "per_scene": library_info,
            },
            "crowd_simulation": {"substep_s": SUBSTEP, "neighbour_range_m": NEIGHBOUR_RANGE,
                                 "driven_by": "the pure functions of policies.baselines "
                                              "(not the environment)"},
            "ade_ci95": "95 % cluster bootstrap over people (2000 draws)",
            "ade_minus_cv": "paired ADE difference to constant_velocity on the same windows, "
                            "with its ade_minus_cv_ci95 by the same bootstrap",
            "seed": seed,
        },
        "notes": notes,
        "scenes": scenes,
    }


def _window_primitives(windows: dict, runs: list, files: dict, seed: int, log) -> dict:
    """``{run: [{METHOD: (W_f, 12, 2)}]}``: the window primitives of each test folder, learned
    from the interacting windows of every other folder (at 0.4 s per step)."""
    from . import realdata_window_primitives as wp

    by_folder = {name: [w for _, w in windows[name]] for name, _, dt in runs if dt == STEP_DT}
    for folder in files:
        if folder not in by_folder:
            by_folder[folder] = [w for _, w in scene_windows(files[folder], STEP_DT)]
    out, models = {}, {}
    for name, folder, _ in runs:
        if folder not in models:
            train = [w for other, ws in by_folder.items() if other != folder for w in ws]
            t0 = time.perf_counter()
            # no interacting window to learn from: constant velocity throughout
            models[folder] = wp.fit(train, seed) if any(w.interacting.any() for w in train) \
                else None
            log(f"{folder}: window primitives learned in {time.perf_counter() - t0:.1f} s")
        out[name] = [{wp.METHOD: wp.predict(models[folder], w)} for _, w in windows[name]]
    return out


def run_field(args) -> int:
    """``realdata --protocol field``: write ``OUT/realdata.json`` and print the tables."""
    from .realdata_field_tables import format_field_table
    from .realdata_libraries import realdata_library, synthetic_library

    t_start = time.perf_counter()
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)

    def log(message):
        sys.stderr.write(f"[realdata field {time.perf_counter() - t_start:6.1f} s] "
                         f"{message}\n")
        sys.stderr.flush()

    synthetic = synthetic_library(args.synthetic_library)
    trained: dict = {}

    def hmm_libraries(folder, train, files):
        libs = {"synthetic": synthetic}
        if not getattr(args, "no_realdata_library", False) and train:
            if tuple(train) not in trained:
                try:
                    trained[tuple(train)], seconds, cached = realdata_library(
                        out_dir, Path(args.data), train, files, args, log)
                except ValueError as exc:  # no encounters to train on
                    trained[tuple(train)], seconds, cached = None, 0.0, False
                    log(f"{folder}: no real-data library ({exc})")
                else:
                    log(f"{folder}: real-data library "
                        f"({'cached' if cached else f'trained in {seconds:.0f} s'})")
            if trained[tuple(train)] is not None:
                libs["real"] = trained[tuple(train)]
        return libs

    report = field_report(Path(args.data), args.test_scene, args.seed,
                          crowd=not getattr(args, "no_crowd", False),
                          hmm_libraries=None if getattr(args, "no_hmm", False)
                          else hmm_libraries, jobs=args.jobs, log=log)
    report["timings_s"] = {"total": round(time.perf_counter() - t_start, 1)}
    with open(out_dir / "realdata.json", "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=1)
        fh.write("\n")
    sys.stdout.write(format_field_table(report))
    log(f"wrote {out_dir / 'realdata.json'}")
    return 0
