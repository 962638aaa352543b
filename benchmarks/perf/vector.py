"""Batched-environment throughput: walker-steps per second of ``CrowdVectorEnv`` against
SuperSuit's vectorisation of the parallel environment and against MPE2 ``simple_spread``.

All three step ``worlds`` worlds of ``walkers`` walkers (``six_agents``; MPE2
``simple_spread`` with ``N=walkers``) with pre-drawn uniform random actions, in the same process,
their runs interleaved so that all see the same load; resets are part of stepping (every one
resets a finished world itself). A walker-step is one walker slot advanced by one step. Each
figure is the median over ``repeats`` runs of at least ``min_time`` seconds of process time,
each ratio the median of the per-repeat ratios.

- ``batched``: :class:`~recursive_crowd_env.vector.CrowdVectorEnv`;
- ``supersuit``: ``concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(black_death_v3(
  parallel_env)), worlds, num_cpus=0)``, what a SuperSuit user trains on;
- ``mpe``: ``simple_spread`` under the same SuperSuit vectorisation, and ``mpe_raw``, its
  bare ``parallel_env`` stepped world after world (no wrapper cost); the target is against
  the faster of the two.

    python -m benchmarks.perf.vector [--quick] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .. import provenance

POOL = 16
"""Pre-drawn action batches, cycled."""


def _rate(step: Callable[[int], None], min_time: float, clock=time.process_time) -> float:
    """Calls per second of ``step(k)`` over at least ``min_time`` s (and 3 calls)."""
    calls, elapsed = 0, 0.0
    while elapsed < min_time or calls < 3:
        t0 = clock()
        step(calls)
        elapsed += clock() - t0
        calls += 1
    return calls / elapsed


def _uniform(rng, low, high, shape) -> list[np.ndarray]:
    return [(low + rng.random(shape) * (high - low)).astype(np.float32) for _ in range(POOL)]


def batched_runner(worlds: int, walkers: int, seed: int):
    """``(step, walker slots per step)`` of the batched environment."""
    from recursive_crowd_env.vector import CrowdVectorEnv

    env = CrowdVectorEnv(worlds, scenario="six_agents") if walkers == 6 else CrowdVectorEnv(
        worlds, scenario="random", scenario_kwargs={"n_agents": walkers})
    env.reset(seed=seed)
    space = env.single_action_space
    pool = _uniform(np.random.default_rng(seed), space.low, space.high, (worlds, walkers, 3))
    return (lambda k: env.step(pool[k % POOL])), worlds * walkers


def _supersuit(parallel, worlds: int, seed: int):
    import supersuit as ss

    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(parallel), worlds,
                                 num_cpus=0, base_class="gymnasium")
    obs, _ = venv.reset(seed=seed)
    space = venv.action_space
    pool = _uniform(np.random.default_rng(seed), space.low, space.high, (obs.shape[0],
                                                                         *space.shape))
    return (lambda k: venv.step(pool[k % POOL])), obs.shape[0]


def supersuit_runner(worlds: int, walkers: int, seed: int):
    """SuperSuit's vectorisation of the parallel environment, or None without SuperSuit."""
    try:
        import supersuit as ss
    except ImportError:
        return None
    import recursive_crowd_env

    kw = {"scenario": "six_agents"} if walkers == 6 else {
        "scenario": "random", "scenario_kwargs": {"n_agents": walkers}}
    return _supersuit(ss.black_death_v3(recursive_crowd_env.parallel_env(**kw)), worlds, seed)


def _spread():
    try:
        from mpe2 import simple_spread_v3 as spread
    except ImportError:
        try:
            from mpe2 import simple_spread_v4 as spread
        except ImportError:
            return None
    return spread


def mpe_runner(worlds: int, walkers: int, seed: int):
    """MPE2 ``simple_spread`` under SuperSuit, or None without mpe2 or SuperSuit."""
    spread = _spread()
    try:
        import supersuit  # noqa: F401
    except ImportError:
        return None
    if spread is None:
        return None
    return _supersuit(spread.parallel_env(N=walkers, continuous_actions=True,
                                          max_cycles=10**9), worlds, seed)


def mpe_raw_runner(worlds: int, walkers: int, seed: int):
    """MPE2 ``simple_spread`` parallel environments stepped one after the other."""
    spread = _spread()
    if spread is None:
        return None
    envs = [spread.parallel_env(N=walkers, continuous_actions=True, max_cycles=10**9)
            for _ in range(worlds)]
    for e, env in enumerate(envs):
        env.reset(seed=seed + e)
    rng = np.random.default_rng(seed)
    space = envs[0].action_space(envs[0].possible_agents[0])
    pool = [{a: x for a, x in zip(envs[0].possible_agents, batch, strict=True)}
            for batch in _uniform(rng, space.low, space.high, (walkers, *space.shape))]

    def step(k):
        actions = pool[k % POOL]
        for env in envs:
            env.step(actions)
    return step, worlds * walkers


RUNNERS = {"batched": batched_runner, "supersuit": supersuit_runner, "mpe": mpe_runner,
           "mpe_raw": mpe_raw_runner}


def run_vector(worlds: int = 64, walkers: int = 6, repeats: int = 5, min_time: float = 1.0,
               seed: int = 0) -> dict[str, Any]:
    """Median walker-steps per second of every runner and the batched one's ratios."""
    load_start = provenance.load_average()
    runners = {}
    for name, make in RUNNERS.items():
        built = make(worlds, walkers, seed)
        if built is not None:
            runners[name] = built
    rates: dict[str, list[float]] = {name: [] for name in runners}
    for step, _ in runners.values():
        step(0)  # warm caches and lazily built state
    for _ in range(repeats):
        for name, (step, slots) in runners.items():
            rates[name].append(slots * _rate(step, min_time))
    medians = {name: statistics.median(v) for name, v in rates.items()}
    ratios = {}
    for name in ("supersuit", "mpe", "mpe_raw"):
        if name in rates:
            ratios[name] = statistics.median(
                b / o for b, o in zip(rates["batched"], rates[name], strict=True))
    mpe_best = max((n for n in ("mpe", "mpe_raw") if n in medians), key=medians.get,
                   default=None)
    return {"machine": provenance.machine(("numpy", "pymunk", "pettingzoo", "supersuit",
                                           "mpe2")),
            "settings": {"worlds": worlds, "walkers": walkers, "repeats": repeats,
                         "min_time_s": min_time, "seed": seed, "clock": "process",
                         "statistic": "median", "scenario": "six_agents" if walkers == 6
                         else f"random {walkers}"},
            "walker_steps_per_s": medians, "runs": rates, "batched_over": ratios,
            "ratio_vs_supersuit": ratios.get("supersuit"),
            "ratio_vs_mpe": ratios.get(mpe_best) if mpe_best else None, "mpe_baseline": mpe_best,
            "load_average": {"start": load_start, "end": provenance.load_average()}}


def bench_vector(quick: bool) -> dict[str, Any]:
    """The ``vector`` section of ``recursive-crowd-bench perf``."""
    if quick:
        return run_vector(worlds=16, repeats=1, min_time=0.1)
    return run_vector()


def format_report(result: dict[str, Any]) -> str:
    st = result["settings"]
    lines = [f"{st['worlds']} worlds x {st['walkers']} walkers ({st['scenario']}), random "
             f"actions, median of {st['repeats']} runs of >= {st['min_time_s']} s process time",
             "", "| runner | walker-steps/s | batched / runner |", "|---|---:|---:|"]
    for name, rate in result["walker_steps_per_s"].items():
        ratio = result["batched_over"].get(name)
        lines.append(f"| {name} | {rate:.0f} | {'' if ratio is None else f'{ratio:.1f}x'} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="16 worlds, one short run")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--min-time", type=float, default=1.0, help="seconds per run")
    args = parser.parse_args(argv)
    result = bench_vector(True) if args.quick else run_vector(repeats=args.repeats,
                                                              min_time=args.min_time)
    print(json.dumps(result, indent=1) if args.json else format_report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
