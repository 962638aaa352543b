"""Primitive-based predictions on the field's windows, and variants of them measured one at a
time against constant velocity.

Level 0 (``HmmPredictor``: self-only recognition of the person's recent states, the
primitive's synthesis for ``horizon`` frames) on the windows of
:mod:`benchmarks.realdata_windows`, resampled to 100 Hz as the encounter protocol does
(:func:`benchmarks.realdata_cases.observed_views`). Self-only recognition ignores the partner
dims, so the views are built with a stand-in partner 5 m to the person's side.

Variants (each changes one thing against ``hmm_level0``):

- ``hmm_level0_observed_tail``: past the synthesised ``horizon`` the prediction continues at the
  last observed step's velocity instead of the synthesised path's final velocity.
- ``hmm_level0_cv_correction``: the synthesised path only corrects constant velocity. Its
  deviation from its own initial velocity, in the frame of that velocity and scaled by the
  ratio of observed to synthesised initial speed, is added to the constant-velocity
  prediction (last observed step) in the frame of the observed velocity, and held past the
  horizon.
"""

from __future__ import annotations

import numpy as np

from .realdata_cases import FRAMES_PER_STEP, N_OBS, N_PRED, STEP_DT, observed_views

VARIANTS = ("hmm_level0", "hmm_level0_observed_tail", "hmm_level0_cv_correction")
_STAND_IN_OFFSET = np.array([0.0, 5.0])


def extend_at(path: np.ndarray, start: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """The 12 native future positions (12, 2) of a 100 Hz ``path`` (H, 2, relative to the
    smoothed last position) moved to ``start`` and continued at ``velocity`` (m/s) past its
    end."""
    from recursive_crowd_env.constants import DT

    total = N_PRED * FRAMES_PER_STEP
    path = np.asarray(path, float)
    if path.shape[0] < total:
        k = np.arange(1, total - path.shape[0] + 1)[:, None] * DT
        path = np.concatenate([path, path[-1] + k * np.asarray(velocity, float)])
    return path[FRAMES_PER_STEP - 1:total:FRAMES_PER_STEP] + start


def cv_correction(path: np.ndarray, smoothed_last: np.ndarray, observed: np.ndarray,
                  dt_frame: float) -> np.ndarray:
    """(12, 2): constant velocity from ``observed`` (N, 2, 0.4 s steps) plus the deviation of
    the 100 Hz ``path`` (H, 2, starting one frame after ``smoothed_last``) from a straight
    line at its initial velocity, turned and scaled into the observed velocity's frame."""
    path = np.asarray(path, float)
    v_obs = (observed[-1] - observed[-2]) / STEP_DT
    v_syn = (path[0] - smoothed_last) / dt_frame
    t = np.arange(1, len(path) + 1)[:, None] * dt_frame
    deviation = path - smoothed_last - t * v_syn
    s_obs, s_syn = float(np.hypot(*v_obs)), float(np.hypot(*v_syn))
    if s_obs < 1e-6 or s_syn < 1e-6:
        deviation = np.zeros_like(deviation)
    else:
        a_syn, a_obs = np.arctan2(v_syn[1], v_syn[0]), np.arctan2(v_obs[1], v_obs[0])
        c, s = np.cos(a_obs - a_syn), np.sin(a_obs - a_syn)
        deviation = (s_obs / s_syn) * deviation @ np.array([[c, s], [-s, c]])
    total = N_PRED * FRAMES_PER_STEP
    if len(deviation) < total:
        deviation = np.concatenate([deviation,
                                    np.repeat(deviation[-1:], total - len(deviation), 0)])
    ahead = np.arange(1, N_PRED + 1)[:, None] * STEP_DT
    return observed[-1] + ahead * v_obs + deviation[FRAMES_PER_STEP - 1:total:FRAMES_PER_STEP]


def level0_variants(positions: np.ndarray, library, horizon: int = 200, window: int = 100,
                    floor=None) -> dict[str, np.ndarray]:
    """``{variant: (W, 12, 2)}`` for :data:`VARIANTS` on windows ``positions`` (W, 20, 2) at
    0.4 s per step."""
    from policies.prediction import HmmPredictor
    from policies.recursive import floor_variances, scoring_floor
    from recursive_crowd_env.constants import DT

    predictor = HmmPredictor(floor_variances(library, scoring_floor() if floor is None
                                             else floor))
    out = {v: np.zeros((len(positions), N_PRED, 2)) for v in VARIANTS}
    for i, window_positions in enumerate(positions):
        obs = window_positions[:N_OBS]
        pair = np.stack([obs, obs + _STAND_IN_OFFSET])
        person, _ = observed_views(pair, window)
        start = obs[-1] - person.window.positions[-1]
        path, _ = predictor.predict(person.window, horizon)
        path = np.asarray(path, float)
        synthesised_end = (path[-1] - path[-2]) / DT if len(path) >= 2 else np.zeros(2)
        out["hmm_level0"][i] = extend_at(path, start, synthesised_end)
        out["hmm_level0_observed_tail"][i] = extend_at(path, start,
                                                       (obs[-1] - obs[-2]) / STEP_DT)
        out["hmm_level0_cv_correction"][i] = cv_correction(path, person.window.positions[-1],
                                                           obs, DT)
    return out


def measure(data_dir, scenes, n_windows: int = 150, seed: int = 0) -> dict:
    """``{scene: {"n_windows", "n_people", "constant_velocity": ADE, VARIANT: {"ade",
    "ade_minus_cv", "ade_minus_cv_ci95"}}}`` on ``n_windows`` ``interacting`` windows per
    scene drawn by ``seed``, with the shipped synthetic library."""
    from policies.primitives import load_default_library
    from policies.realdata import load_tracks
    from policies.realdata.loaders import resolve_scene

    from .realdata_cases import rounded
    from .realdata_windows import (
        cluster_bootstrap,
        constant_velocity,
        displacement_errors,
        extract_windows,
    )

    library = load_default_library()
    report = {}
    for scene in scenes:
        positions, people = [], []
        for path in resolve_scene(data_dir, scene):
            w = extract_windows(load_tracks(path, dt=STEP_DT))
            positions.append(w.positions[w.interacting])
            people.extend(f"{path.name}:{p}" for p in w.people[w.interacting])
        positions, people = np.concatenate(positions), np.array(people)
        pick = np.random.default_rng(seed).choice(len(positions),
                                                  min(n_windows, len(positions)), replace=False)
        positions, people = positions[np.sort(pick)], people[np.sort(pick)]
        cv, _ = displacement_errors(constant_velocity(positions[:, :N_OBS]),
                                    positions[:, N_OBS:])
        cell = {"n_windows": len(positions), "n_people": len(set(people)),
                "constant_velocity": rounded(cv.mean())}
        for name, pred in level0_variants(positions, library).items():
            ade, _ = displacement_errors(pred, positions[:, N_OBS:])
            cell[name] = {"ade": rounded(ade.mean()), "ade_minus_cv": rounded((ade - cv).mean()),
                          "ade_minus_cv_ci95": [rounded(x) for x in
                                                cluster_bootstrap(ade - cv, people, seed)]}
        report[scene] = cell
    return report


def main(argv=None) -> int:
    """``python -m benchmarks.realdata_primitives --data DIR [--scene NAME ...]``: the
    variants' ADE against constant velocity, as JSON on stdout."""
    import argparse
    import json

    parser = argparse.ArgumentParser(prog="python -m benchmarks.realdata_primitives",
                                     description=main.__doc__)
    parser.add_argument("--data", required=True, metavar="DIR")
    parser.add_argument("--scene", action="append", default=None, metavar="NAME")
    parser.add_argument("--windows", type=int, default=150, metavar="N")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    report = measure(args.data, args.scene or ["zara1", "hotel"], args.windows, args.seed)
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
