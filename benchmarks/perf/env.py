"""Environment throughput: steps per second of ``recursive_crowd_v0`` against MPE ``simple_spread``.

Both environments run in the same process on the same machine with pre-drawn uniform random
actions, so that only ``step()`` is timed (action sampling and resets are not). Each figure is
the median over ``repeats`` runs of at least ``min_time`` seconds each.

    python -m benchmarks.perf.env            # table: 2, 3, 6, 20, 100 walkers + growth to 500
    python -m benchmarks.perf.env --quick    # shorter runs, smaller growth curve
    python -m benchmarks.perf.env --json     # the same numbers as JSON

:func:`run_perf` returns the numbers as a JSON-serialisable dict; :func:`bench_env` is the
``env`` section of ``recursive-crowd-bench perf``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import provenance

COUNTS: tuple[int, ...] = (2, 3, 6, 20, 100)
GROWTH: tuple[int, ...] = (2, 5, 10, 20, 50, 100, 200, 300, 500)
QUICK_GROWTH: tuple[int, ...] = (2, 10, 50, 100, 200)
_ACTION_POOL = 64


def _random_actions(env, rng: np.random.Generator) -> list[dict[str, np.ndarray]]:
    pool = []
    for _ in range(_ACTION_POOL):
        actions = {}
        for agent in env.possible_agents:
            space = env.action_space(agent)
            actions[agent] = (space.low + rng.random(space.shape) * (space.high - space.low)
                              ).astype(space.dtype)
        pool.append(actions)
    return pool


CLOCKS = {"process": time.process_time, "wall": time.perf_counter}


def _timed_steps(env, seed: int, min_time: float, min_steps: int, clock=time.process_time,
                 max_chunk: int = 32) -> float:
    """Steps per second of ``env`` over at least ``min_time`` s of ``step()`` calls.

    Steps are timed in chunks (to keep the clock's own cost out) that never cross a reset."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    pool = _random_actions(env, rng)
    every = len(env.possible_agents)
    steps, elapsed, chunk = 0, 0.0, 1
    while elapsed < min_time or steps < min_steps:
        if not env.agents:
            env.reset(seed=seed + steps + 1)
        if len(env.agents) == every:
            batch = [pool[(steps + k) % _ACTION_POOL] for k in range(chunk)]
        else:  # PettingZoo envs may reject actions for agents that have finished
            batch = [{a: pool[steps % _ACTION_POOL][a] for a in env.agents}]
        done = 0
        t0 = clock()
        for actions in batch:
            env.step(actions)
            done += 1
            if not env.agents:
                break
        elapsed += clock() - t0
        steps += done
        per_step = elapsed / steps
        chunk = int(max(1, min(max_chunk, (min_time - elapsed) / max(per_step, 1e-9))))
    return steps / elapsed


def crowd_env(n: int):
    import recursive_crowd_env

    return recursive_crowd_env.parallel_env(scenario="random", scenario_kwargs={"n_agents": n},
                                            max_cycles=10**9)


def mpe_env(n: int):
    """MPE ``simple_spread`` (parallel, continuous actions) with ``n`` agents, or None without
    ``mpe2``; ``simple_spread_v3``, or ``_v4`` where mpe2 (1.2 on) no longer ships v3."""
    try:
        from mpe2 import simple_spread_v3 as spread
    except ImportError:
        try:
            from mpe2 import simple_spread_v4 as spread
        except ImportError:
            return None
    return spread.parallel_env(N=n, continuous_actions=True, max_cycles=10**9)


def _rates(make, n: int, repeats: int, min_time: float, seed: int, clock) -> list[float]:
    env = make(n)
    if env is None:
        return []
    out = [_timed_steps(env, seed + r, min_time, min_steps=3, clock=clock)
           for r in range(repeats)]
    env.close()
    return out


def load_1min() -> float | None:
    """The 1-minute load average (None where the platform has none)."""
    load = provenance.load_average()
    return None if load is None else load[0]


def run_perf(counts: Sequence[int] = COUNTS, growth: Sequence[int] = GROWTH, repeats: int = 5,
             min_time: float = 0.5, seed: int = 0, mpe: bool = True,
             clock: str = "process") -> dict[str, Any]:
    """Median steps/s of the crowd and of MPE ``simple_spread`` at equal agent counts.

    Runs of the two environments alternate, so that both see the same load; ``ratio_vs_mpe``
    is the median of the per-repeat ratios. ``clock="process"`` counts the CPU time of this
    process (steadier on a shared machine), ``"wall"`` elapsed time. Returns ``{"machine",
    "settings", "rows": [{n, crowd_steps_per_s, mpe_steps_per_s, ratio_vs_mpe}], "growth":
    [{n, crowd_steps_per_s, step_ms, cost_vs_6}], "cost_100_over_6"}``; MPE figures are None
    when ``mpe2`` is missing or ``mpe=False``; ``"load_1min"`` is the 1-minute load average at
    the start and at the end.
    """
    load_start = load_1min()
    tick = CLOCKS[clock]
    crowd: dict[int, list[float]] = {}
    rows = []
    for n in counts:
        c_rates, m_rates = [], []
        for r in range(repeats):
            c_rates += _rates(crowd_env, n, 1, min_time, seed + r, tick)
            if mpe:
                m_rates += _rates(mpe_env, n, 1, min_time, seed + r, tick)
        crowd[n] = c_rates
        paired = [c / m for c, m in zip(c_rates, m_rates, strict=False)]
        rows.append({
            "n": n, "crowd_steps_per_s": statistics.median(c_rates),
            "mpe_steps_per_s": statistics.median(m_rates) if m_rates else None,
            "ratio_vs_mpe": statistics.median(paired) if paired else None})
    for n in sorted(set(growth) | {6, 100}):
        if n not in crowd:
            crowd[n] = _rates(crowd_env, n, repeats, min_time, seed, tick)
    rate = {n: statistics.median(v) for n, v in crowd.items()}
    curve = [{"n": n, "crowd_steps_per_s": rate[n], "step_ms": 1e3 / rate[n],
              "cost_vs_6": rate[6] / rate[n]} for n in growth]
    return {"machine": provenance.machine(("numpy", "pymunk", "pettingzoo", "mpe2")),
            "settings": {"repeats": repeats, "min_time_s": min_time, "seed": seed,
                         "scenario": "random", "statistic": "median", "clock": clock},
            "rows": rows, "growth": curve, "cost_100_over_6": rate[6] / rate[100],
            "load_1min": {"start": load_start, "end": load_1min()}}


def bench_env(quick: bool) -> dict[str, Any]:
    """The ``env`` section of ``recursive-crowd-bench perf``."""
    if quick:
        res = run_perf(counts=(3, 6, 20), growth=(2, 20, 100, 200), repeats=1, min_time=0.05)
    else:
        res = run_perf(counts=(3, 6, 20), growth=GROWTH, repeats=5, min_time=0.5)
    res["load_average"] = provenance.load_average()
    return res


def format_report(result: dict[str, Any]) -> str:
    m = result["machine"]
    st = result["settings"]
    lines = [f"machine: {m['cpu']}, nproc {m['nproc']}, python {m['python']}, "
             f"numpy {m['numpy']}, pymunk {m['pymunk']}, mpe2 {m['mpe2']}",
             f"median of {st['repeats']} runs of >= {st['min_time_s']} s ({st['clock']} time), "
             f"random actions, scenario {st['scenario']!r}",
             "1-minute load average: " + " -> ".join(
                 "n/a" if x is None else f"{x:.2f}"
                 for x in result.get("load_1min", {}).values()),
             "", "| agents | crowd steps/s | MPE simple_spread steps/s | crowd / MPE |",
             "|---:|---:|---:|---:|"]
    for r in result["rows"]:
        mpe = "n/a" if r["mpe_steps_per_s"] is None else f"{r['mpe_steps_per_s']:.0f}"
        ratio = "n/a" if r["ratio_vs_mpe"] is None else f"{r['ratio_vs_mpe']:.2f}x"
        lines.append(f"| {r['n']} | {r['crowd_steps_per_s']:.0f} | {mpe} | {ratio} |")
    lines += ["", "| agents | crowd steps/s | ms/step | cost / cost at 6 |",
              "|---:|---:|---:|---:|"]
    for g in result["growth"]:
        lines.append(f"| {g['n']} | {g['crowd_steps_per_s']:.0f} | {g['step_ms']:.3f} | "
                     f"{g['cost_vs_6']:.1f} |")
    lines += ["", f"step cost at 100 walkers / at 6: {result['cost_100_over_6']:.1f}x"]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    parser.add_argument("--quick", action="store_true", help="short runs, small growth curve")
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--min-time", type=float, default=None, help="seconds per run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-mpe", action="store_true", help="skip MPE simple_spread")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="process",
                        help="process CPU time (default, steadier under load) or wall time")
    args = parser.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 5)
    min_time = args.min_time or (0.1 if args.quick else 0.5)
    result = run_perf(growth=QUICK_GROWTH if args.quick else GROWTH, repeats=repeats,
                      min_time=min_time, seed=args.seed, mpe=not args.no_mpe, clock=args.clock)
    print(json.dumps(result, indent=2) if args.json else format_report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
