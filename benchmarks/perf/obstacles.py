"""Step cost with static obstacles: the same crowd stepped with 10 obstacles and without.

Both worlds are ``custom`` layouts with the same 20 walkers (starts, goals and speeds of a
``random`` layout); the obstacles are 0.4 m boxes on a grid, away from every start and goal.
The two are timed in alternation in one run, each figure the median over ``repeats`` runs of
at least ``min_time`` seconds of ``step()`` calls with the same random actions, so the ratio
compares like with like on a loaded machine.

    python -m benchmarks.perf.obstacles [--quick]

:func:`bench_obstacles` is the ``obstacles`` section of ``recursive-crowd-bench perf``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np

from .. import provenance
from .env import _timed_steps

N_WALKERS = 20
N_OBSTACLES = 10
BOX_SIDE = 0.4


def crowd_kwargs(n_obstacles: int, n: int = N_WALKERS, seed: int = 0) -> dict[str, Any]:
    """The ``custom`` scenario parameters of the crowd with ``n_obstacles`` boxes."""
    from recursive_crowd_env.scenarios import make_scenario

    layout = make_scenario("random", {"n_agents": n}).layout(np.random.default_rng(seed))
    points = np.concatenate([layout.starts, layout.goals])
    half = layout.half_size - 1.0
    boxes = []
    for x in np.linspace(-half, half, 7):
        for y in np.linspace(-half, half, 7):
            if len(boxes) < n_obstacles and np.hypot(*(points - [x, y]).T).min() > 1.0:
                s = BOX_SIDE / 2
                boxes.append([[x - s, y - s], [x + s, y - s], [x + s, y + s], [x - s, y + s]])
    if len(boxes) < n_obstacles:
        raise RuntimeError(f"only {len(boxes)} boxes fit clear of the walkers")
    return {"starts": layout.starts.tolist(), "goals": layout.goals.tolist(),
            "speeds": layout.preferred_speeds.tolist(), "half_size": layout.half_size,
            "obstacles": boxes}


def run_obstacles(repeats: int = 5, min_time: float = 0.5, seed: int = 0) -> dict[str, Any]:
    """Median steps/s of the crowd without and with :data:`N_OBSTACLES` obstacles, and the
    ratio of their step costs (with / without)."""
    import recursive_crowd_env

    envs = {}
    for key, count in (("without", 0), ("with", N_OBSTACLES)):
        envs[key] = recursive_crowd_env.parallel_env(
            scenario="custom", scenario_kwargs=crowd_kwargs(count), max_cycles=10**9)
    rates: dict[str, list[float]] = {key: [] for key in envs}
    for r in range(repeats):
        for key, env in envs.items():  # alternated, so a load change hits both alike
            rates[key].append(_timed_steps(env, seed + r, min_time, min_steps=3,
                                           clock=time.process_time))
    for env in envs.values():
        env.close()
    median = {key: statistics.median(v) for key, v in rates.items()}
    return {"n_walkers": N_WALKERS, "n_obstacles": N_OBSTACLES, "repeats": repeats,
            "min_time_s": min_time, "clock": "process",
            "steps_per_s": median, "runs": rates,
            "cost_ratio": median["without"] / median["with"],
            "load_average": provenance.load_average()}


def bench_obstacles(quick: bool) -> dict[str, Any]:
    """The ``obstacles`` section of ``recursive-crowd-bench perf``."""
    return run_obstacles(repeats=1 if quick else 5, min_time=0.05 if quick else 0.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    res = bench_obstacles(args.quick)
    if args.json:
        print(json.dumps(res, indent=1))
        return
    sp = res["steps_per_s"]
    print(f"{res['n_walkers']} walkers: {sp['without']:.0f} steps/s without obstacles, "
          f"{sp['with']:.0f} with {res['n_obstacles']}: step cost ratio "
          f"{res['cost_ratio']:.2f}x (median of {res['repeats']}, {res['clock']} time)")


if __name__ == "__main__":
    main()
