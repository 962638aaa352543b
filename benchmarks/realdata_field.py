"""The field's protocol on real people: every window of every pedestrian, per scene and subset.

``recursive-crowd-bench realdata --protocol field --data DIR --out OUT`` writes
``OUT/realdata.json`` in the schema ``{"protocol": {...}, "scenes": {SCENE: {SUBSET:
{"n_windows", "n_people", "methods": {METHOD: {"ade", "fde", "ade_ci95"}}}}}}``, SUBSET in
``all``, ``moving``, ``interacting`` (see :mod:`benchmarks.realdata_windows`) and
``encounters`` (the two-person encounter windows of the default protocol, each window once),
and ``"mean"`` over the scenes named in its ``"scenes"`` entry. eth is tested twice: ``eth``
read at the conventional 0.4 s per step and ``eth@0.667s`` at its real step (same windows and
ADE; the subsets' speeds and the interaction horizon change).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from .realdata_cases import STEP_DT, discover_scenes, rounded, scene_cases
from .realdata_windows import (
    BASELINES,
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


def scene_errors(files, dt: float) -> dict:
    """``{"people": (W,) str, "moving", "interacting": (W,) bool, "ade"/"fde": {method:
    (W,)}}`` over the windows of a scene's files read at ``dt`` s per step."""
    from policies.realdata import load_tracks

    people, moving, interacting, positions = [], [], [], []
    for path in files:
        windows = extract_windows(load_tracks(path, dt=dt))
        people.extend(f"{path.name}:{p}" for p in windows.people)
        moving.append(windows.moving)
        interacting.append(windows.interacting)
        positions.append(windows.positions)
    positions = np.concatenate(positions) if positions else np.zeros((0, N_OBS + N_PRED, 2))
    out = {"people": np.array(people), "moving": np.concatenate(moving),
           "interacting": np.concatenate(interacting), "ade": {}, "fde": {}}
    for method, pred in baseline_predictions(positions[:, :N_OBS]).items():
        out["ade"][method], out["fde"][method] = displacement_errors(pred, positions[:, N_OBS:])
    return out


def encounter_errors(files, scene: str, seed: int) -> dict:
    """The same errors on the distinct partner windows of the scene's encounters (all of
    them, at 0.4 s per step)."""
    cases, _, _, _ = scene_cases(files, scene, 0, seed)
    seen, people, positions = set(), [], []
    for case in cases:
        key = (case.source, case.ids[0], int(case.frames[0]))
        if key in seen:
            continue
        seen.add(key)
        people.append(f"{case.source}:{case.ids[0]}")
        positions.append(case.positions[0])
    positions = np.array(positions).reshape(-1, N_OBS + N_PRED, 2)
    out = {"people": np.array(people), "ade": {}, "fde": {}}
    for method, pred in baseline_predictions(positions[:, :N_OBS]).items():
        out["ade"][method], out["fde"][method] = displacement_errors(pred, positions[:, N_OBS:])
    return out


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
                 log=lambda message: None) -> dict:
    """The ``realdata.json`` of the field's protocol (see the module's docstring)."""
    from policies.realdata.loaders import ETH_BIWI_DT

    tests, files, notes = discover_scenes(data_dir, test_scenes)
    runs = [(scene, scene, STEP_DT) for scene in tests]
    if "eth" in tests:
        runs.insert(tests.index("eth") + 1, (ETH_REAL, "eth", ETH_BIWI_DT))
    scenes = {}
    for name, folder, dt in runs:
        t0 = time.perf_counter()
        errors = scene_errors(files[folder], dt)
        n = len(errors["people"])
        scenes[name] = {
            "all": subset_cell(errors, np.ones(n, dtype=bool), seed),
            "moving": subset_cell(errors, errors["moving"], seed),
            "interacting": subset_cell(errors, errors["interacting"], seed),
        }
        if encounters and dt == STEP_DT:
            enc = encounter_errors(files[folder], folder, seed)
            scenes[name]["encounters"] = subset_cell(
                enc, np.ones(len(enc["people"]), dtype=bool), seed)
        log(f"{name}: {n} windows in {time.perf_counter() - t0:.1f} s")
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
                "encounters": "secondary: the partner windows of the two-person encounters "
                              "(the default protocol), each window once, at 0.4 s",
            },
            "methods": {
                "constant_velocity": "the last observed step, repeated",
                f"constant_velocity_mean{MEAN_K}": f"the mean of the last {MEAN_K} observed "
                                                   "steps, repeated",
                "linear": "least-squares straight line through the 8 observed positions",
            },
            "ade_ci95": "95 % cluster bootstrap over people (2000 draws)",
            "seed": seed,
        },
        "notes": notes,
        "scenes": scenes,
    }


def format_field_table(report: dict) -> str:
    """Markdown: ADE / FDE (m) per method and scene, one table per subset, with windows and
    people per cell."""
    names = list(report["scenes"])
    lines = []
    for subset in SUBSETS:
        present = [s for s in names if subset in report["scenes"][s]]
        if not present:
            continue
        lines += [f"**{subset}** (ADE / FDE, m; [95 % interval of ADE])", "",
                  "| method | " + " | ".join(present) + " |",
                  "|---|" + "---|" * len(present)]
        for method in BASELINES:
            row = []
            for s in present:
                m = report["scenes"][s][subset]["methods"].get(method)
                if not m or m["ade"] is None:
                    row.append("-")
                    continue
                text = f"{m['ade']:.2f} / {m['fde']:.2f}"
                if m.get("ade_ci95"):
                    text += f" [{m['ade_ci95'][0]:.2f}, {m['ade_ci95'][1]:.2f}]"
                row.append(text)
            lines.append(f"| {method} | " + " | ".join(row) + " |")
        lines.append("| windows (people) | " + " | ".join(
            f"{report['scenes'][s][subset]['n_windows']} "
            f"({report['scenes'][s][subset]['n_people']})" for s in present) + " |")
        lines.append("")
    return "\n".join(lines)


def run_field(args) -> int:
    """``realdata --protocol field``: write ``OUT/realdata.json`` and print the tables."""
    t_start = time.perf_counter()

    def log(message):
        sys.stderr.write(f"[realdata field {time.perf_counter() - t_start:6.1f} s] "
                         f"{message}\n")

    report = field_report(Path(args.data), args.test_scene, args.seed, log=log)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "realdata.json", "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=1)
        fh.write("\n")
    sys.stdout.write(format_field_table(report))
    log(f"wrote {out_dir / 'realdata.json'}")
    return 0
