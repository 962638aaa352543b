"""The ``episodes`` section: whole episodes in one process, after a warm-up, against real time:
``six_agents`` with six ``estimating`` walkers and ``circle`` with 20."""

from __future__ import annotations

import statistics
import time
from typing import Any

from ..provenance import load_average
from .decision import warm_kernels


def _episode(scenario: str, spec: str, seed: int, max_steps: int,
             scenario_kwargs: dict | None = None) -> dict[str, Any]:
    import recursive_crowd_env
    from policies.registry import make_policy
    from policies.rollout import run_episode

    env = recursive_crowd_env.parallel_env(scenario=scenario, scenario_kwargs=scenario_kwargs,
                                           max_cycles=max_steps)
    policies = {a: make_policy(spec) for a in env.possible_agents}
    c0, t0 = time.process_time(), time.perf_counter()
    record = run_episode(env, policies, seed=seed, max_steps=max_steps,
                         record_decisions=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim = record.steps * record.dt
    env.close()
    return {"seed": seed, "steps": record.steps, "simulated_s": sim, "wall_s": wall,
            "cpu_s": cpu, "realtime_factor": sim / wall, "cpu_realtime_factor": sim / cpu,
            "collisions": len(record.collisions)}


def bench_episodes(quick: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"warm_up_s": warm_kernels()}  # first use: JIT, library, caches
    plans = {"six_agents": ("six_agents", None, [0] if quick else [0, 1, 2],
                            400 if quick else 2000),
             "circle_20": ("circle", {"n_agents": 20}, [0] if quick else [0, 1],
                           200 if quick else 2000)}
    for key, (scenario, kwargs, seeds, steps) in plans.items():
        runs = [_episode(scenario, "estimating", s, steps, kwargs) for s in seeds]
        out[key] = {"runs": runs, "max_steps": steps,
                    "median_wall_s": statistics.median(r["wall_s"] for r in runs),
                    "median_simulated_s": statistics.median(r["simulated_s"] for r in runs),
                    "median_realtime_factor": statistics.median(r["realtime_factor"]
                                                                for r in runs),
                    "median_cpu_realtime_factor": statistics.median(r["cpu_realtime_factor"]
                                                                    for r in runs)}
    out["load_average"] = load_average()
    return out
