"""The ``scaling`` section: decision time against the number of primitives (the library subset,
or tiled with perturbed copies) and against the level, for ``perf.png``."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..provenance import load_average
from .decision import level_policies, run_decisions, warm_kernels
from .timing import median_ms


def sized_library(library, n: int, seed: int = 0):
    """``n`` primitives: the first ``n`` of ``library`` or, beyond its size, tiled copies whose
    means move by one standard deviation of the scoring variances (the trained ones floored
    by ``policies.recursive.scoring_floor``), so that no two are equal but the copies stay as
    plausible as the originals (a hard case for recognise's pruning)."""
    from policies.primitives.library import PrimitiveLibrary
    from policies.recursive import scoring_floor

    m = library.n_primitives
    if n <= m:
        return library.subset(np.arange(n))
    idx = np.arange(n) % m
    rng = np.random.default_rng(seed)
    means = library.means[idx].copy()
    sd = np.sqrt(np.maximum(library.variances[idx], scoring_floor()))
    means[m:] += sd[m:] * rng.standard_normal(means[m:].shape)
    return PrimitiveLibrary(library.startprob[idx], library.transmat[idx], means,
                            library.variances[idx], labels=[library.labels[i] for i in idx],
                            conditions=[library.conditions[i] for i in idx],
                            seeds=[library.seeds[i] for i in idx], frame=library.frame,
                            dt=library.dt, variance_floor=library.variance_floor,
                            info={"tiled_from": library.checksum, "n": int(n)})


def bench_scaling(quick: bool) -> dict[str, Any]:
    from policies.primitives import load_default_library

    base = load_default_library()
    sizes = (50, 200, 800) if quick else (50, 100, 200, 400, 800)
    levels = (0, 1, 2) if quick else (0, 1, 2, 3, 4)
    steps = 400 if quick else 1400
    by_size, by_level = [], []
    warm_kernels()
    for n in sizes:
        lib = sized_library(base, n)
        log = run_decisions(level_policies(2, library=lib), "six_agents", [0], steps)
        by_size.append({"n_primitives": n, "responding_decisions": len(log["responded"]),
                        "median_ms": median_ms(log["responded"]) if log["responded"] else None})
    for level in levels:
        log = run_decisions(level_policies(level), "six_agents", [0], steps)
        timed = log["responded"] if level > 0 else log["level0_acts"]
        by_level.append({"level": level, "decisions": len(timed),
                         "median_ms": median_ms(timed) if timed else None,
                         "timed": "decisions that ran the recursion" if level else
                                  "act() at decision steps (level 0 walks on: no recursion)"})
    return {"by_primitives": by_size, "by_level": by_level, "steps_per_episode": steps,
            "load_average": load_average()}
