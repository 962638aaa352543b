"""Calibrating the level-estimation threshold on seeded encounters (docs/method.md, section 7).

An estimating walker meets, head-on, a target that walks at level 0 (straight) in half of the
episodes and at level 1 (it yields) in the other half. Every window it scores gives the mean
distance between the target's level-0 prediction and its observed path. Windows of the level-0
targets are labelled 0; windows of the level-1 targets that end after the target's first
response are labelled 1. The threshold is the one that classifies the most windows right
(the midpoint between neighbouring errors), written to ``policies/data/calibration.json``
with the window length it holds for (``--estimate-window``, default the policy's 100 frames):

    python -m policies.calibration --episodes 20 --seed 0
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .estimating import DEFAULT_ESTIMATE_WINDOW, LevelEstimatingPolicy
from .recursive import RecursiveLevelPolicy
from .rollout import run_episode

DEFAULT_OUT = Path(__file__).resolve().parent / "data" / "calibration.json"


def collect_errors(episodes: int, seed: int, scenario_kwargs=None, library=None,
                   estimate_window: int | None = None):
    """(errors (n,), labels (n,)) of the scored windows of ``episodes`` seeded encounters."""
    import recursive_crowd_env

    errors, labels = [], []
    seeds = np.random.SeedSequence(seed).generate_state(episodes)
    for k, episode_seed in enumerate(seeds.tolist()):
        target_level = k % 2
        env = recursive_crowd_env.parallel_env(scenario="head_on",
                                               scenario_kwargs=scenario_kwargs, max_cycles=1500)
        # An infinite threshold keeps the observer at level 1 whatever it sees: only its
        # measurements matter here.
        window = {} if estimate_window is None else {"estimate_window": estimate_window}
        observer = LevelEstimatingPolicy(threshold=np.inf, library=library, **window)
        target = RecursiveLevelPolicy(level=target_level, library=library)
        record = run_episode(env, {"walker_0": observer, "walker_1": target}, seed=episode_seed)
        responses = [d["step"] for d in record.decisions["walker_1"]
                     if d.get("primitive") is not None]
        first_response = responses[0] if responses else None
        for step, _name, error in observer.errors:
            if target_level == 0:
                errors.append(error)
                labels.append(0)
            elif first_response is not None and step > first_response:
                errors.append(error)
                labels.append(1)
    return np.array(errors), np.array(labels, dtype=int)


def best_threshold(errors: np.ndarray, labels: np.ndarray) -> tuple[float, float]:
    """The threshold (m) that classifies the most windows right, and that accuracy."""
    if errors.size == 0 or len(set(labels.tolist())) < 2:
        raise ValueError("calibration needs windows of both level-0 and level-1 targets")
    order = np.argsort(errors)
    e, y = errors[order], labels[order]
    candidates = np.concatenate([[e[0] / 2], (e[1:] + e[:-1]) / 2, [e[-1] * 2 + 1e-6]])
    best, best_acc = candidates[0], -1.0
    for c in candidates:
        acc = float(np.mean((e >= c) == (y == 1)))
        if acc > best_acc + 1e-12:
            best, best_acc = c, acc
    return float(max(best, 1e-6)), best_acc


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m policies.calibration",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--estimate-window", type=int, default=DEFAULT_ESTIMATE_WINDOW,
                        help="frames per scored window (default %(default)s)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    if args.episodes < 2:
        parser.error("--episodes must be at least 2 (one of each target level)")
    try:  # the policy's own check of the window
        LevelEstimatingPolicy(threshold=np.inf, estimate_window=args.estimate_window)
    except ValueError as exc:
        parser.error(f"--estimate-window: {exc}")
    errors, labels = collect_errors(args.episodes, args.seed,
                                    estimate_window=args.estimate_window)
    threshold, accuracy = best_threshold(errors, labels)
    from .primitives import load_default_library

    result = {
        "threshold_m": round(threshold, 5),
        "accuracy": round(accuracy, 4),
        "windows": {"level_0": int(np.sum(labels == 0)), "level_1": int(np.sum(labels == 1))},
        "median_error_m": {
            "level_0": float(np.median(errors[labels == 0])),
            "level_1": float(np.median(errors[labels == 1]))},
        "estimate_window_frames": args.estimate_window,
        "episodes": args.episodes, "seed": args.seed, "scenario": "head_on",
        "library_checksum": load_default_library().checksum,
        "command": f"python -m policies.calibration --episodes {args.episodes} "
                   f"--seed {args.seed}" + (
                       "" if args.estimate_window == DEFAULT_ESTIMATE_WINDOW
                       else f" --estimate-window {args.estimate_window}"),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
