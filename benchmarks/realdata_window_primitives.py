"""Window primitives (:mod:`policies.realdata.window_primitives`) in the field's protocol:
trained on the other scenes, applied where the interaction test fires, and the tries that chose
their settings on the tuning scene.

- ``window_primitives_cv_correction``: for a test scene, the primitives are learned from every
  ``interacting`` window of every *other* scene folder (``train_only`` included), read at
  0.4 s per step (the features are in units of the observed step, so the step time does not
  enter them). On the test scene's ``interacting`` windows they correct constant velocity;
  on the others the prediction is constant velocity.
- The settings (:data:`CHOSEN`) were chosen on a designated **tuning scene** only:
  ``train_only/crowds_zara03.txt``, never tested, with primitives learned from
  :data:`TUNING_TRAIN` (files of the test scenes, used there as training data only: the
  choice looked at no test scene's errors). ``python -m benchmarks.realdata_window_primitives
  --data DIR`` reprints that table of tries, each row one change from :data:`CHOSEN`.
"""

from __future__ import annotations

import numpy as np

METHOD = "window_primitives_cv_correction"
CHOSEN = {"n_primitives": 64, "min_step": 0.2, "target": "lateral", "mode": "posterior",
          "constant_velocity_primitive": False}
TUNING_SCENE = "train_only/crowds_zara03.txt"
TUNING_TRAIN = ("univ/students001.txt", "univ/students003.txt", "hotel/biwi_hotel.txt",
                "eth/biwi_eth.txt", "train_only/uni_examples.txt")
TRIES = (
    ("the argmax primitive instead of the posterior mean", {"mode": "argmax"}),
    ("the full correction (along-track too)", {"target": "full"}),
    ("constant velocity as one more primitive", {"constant_velocity_primitive": True}),
    ("4 primitives", {"n_primitives": 4}),
    ("16 primitives", {"n_primitives": 16}),
    ("256 primitives", {"n_primitives": 256}),
    ("no time-warp (lengths in m, not in observed steps)", {"min_step": 10.0}),
    ("unit step at least 0.05 m", {"min_step": 0.05}),
    ("unit step at least 0.4 m", {"min_step": 0.4}),
)


def interacting_windows(windows: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(observed (N, 8, 2), future (N, 12, 2), partners (N, 8, 2))`` of the
    ``interacting`` windows of ``windows`` ``[Windows]``."""
    from .realdata_windows import N_OBS

    parts = [(w.positions[w.interacting, :N_OBS], w.positions[w.interacting, N_OBS:],
              w.partners[w.interacting]) for w in windows]
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))


def fit(windows: list, seed: int = 0, **settings):
    """:class:`~policies.realdata.window_primitives.WindowPrimitives` (:data:`CHOSEN`, updated
    by ``settings``) learned from the interacting windows of ``windows``."""
    from policies.realdata.window_primitives import WindowPrimitives

    return WindowPrimitives(**{**CHOSEN, **settings}, seed=seed).fit(
        *interacting_windows(windows))


def predict(model, windows) -> np.ndarray:
    """(W, 12, 2): ``model``'s prediction on the interacting windows of ``windows``,
    constant velocity on the others."""
    from .realdata_windows import N_OBS, N_PRED, constant_velocity

    out = constant_velocity(windows.positions[:, :N_OBS])
    mask = windows.interacting
    if mask.any():
        out[mask] = model.predict(windows.positions[mask, :N_OBS], windows.partners[mask],
                                  N_PRED)
    return out


def tries(data_dir, seed: int = 0) -> list[dict]:
    """The table of tries on the tuning scene: per row the ADE change against constant
    velocity on its ``interacting`` and ``all`` windows, with the paired interval (bootstrap
    over people) on ``interacting``."""
    from pathlib import Path

    from policies.realdata import load_tracks

    from .realdata_windows import N_OBS, cluster_bootstrap, displacement_errors, extract_windows

    data_dir = Path(data_dir)
    train = [extract_windows(load_tracks(data_dir / f, dt=0.4)) for f in TUNING_TRAIN]
    test = extract_windows(load_tracks(data_dir / TUNING_SCENE, dt=0.4))
    future = test.positions[:, N_OBS:]
    cv, _ = displacement_errors(predict(_Zero(), test), future)
    rows = []
    for label, change in (("chosen: " + ", ".join(f"{k}={v}" for k, v in CHOSEN.items()), {}),
                          *TRIES):
        ade, _ = displacement_errors(predict(fit(train, seed, **change), test), future)
        m = test.interacting
        diff = ade[m] - cv[m]
        rows.append({"try": label, "interacting_change": float(ade[m].mean() / cv[m].mean() - 1),
                     "all_change": float(ade.mean() / cv.mean() - 1),
                     "interacting_diff_m": float(diff.mean()),
                     "interacting_diff_ci95": list(cluster_bootstrap(diff, test.people[m], seed)),
                     "n_interacting": int(m.sum())})
    return rows


class _Zero:
    """A model predicting constant velocity (zero correction), for the reference errors."""

    @staticmethod
    def predict(observed, partners, n_pred):
        from .realdata_windows import constant_velocity

        return constant_velocity(observed, n_pred)


def main(argv=None) -> int:
    """``python -m benchmarks.realdata_window_primitives --data DIR``: the tries on the
    tuning scene as a markdown table."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m benchmarks.realdata_window_primitives",
                                     description=main.__doc__)
    parser.add_argument("--data", required=True, metavar="DIR")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rows = tries(args.data, args.seed)
    print(f"| try | interacting ({rows[0]['n_interacting']} w): ADE vs CV | paired "
          "difference, m [95 %] | all: ADE vs CV |")
    print("|---|---|---|---|")
    for r in rows:
        lo, hi = r["interacting_diff_ci95"]
        print(f"| {r['try']} | {100 * r['interacting_change']:+.1f} % | "
              f"{r['interacting_diff_m']:+.4f} [{lo:+.4f}, {hi:+.4f}] | "
              f"{100 * r['all_change']:+.1f} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
