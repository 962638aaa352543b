"""Timing helpers shared by the perf sections: medians, interleaved cases, synthetic windows."""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence

import numpy as np


def window(library, n_frames: int, rng: np.random.Generator, m: int) -> np.ndarray:
    """A window walked through primitive ``m``'s states (its means plus its noise), so that one
    model is near and the others are not, as in recognition."""
    states = np.sort(rng.integers(0, library.n_states, n_frames))
    noise = rng.normal(size=(n_frames, library.n_dims))
    return library.means[m, states] + noise * np.sqrt(library.variances[m, states])


def median_ms(samples: Sequence[float]) -> float:
    """The median of ``samples`` (seconds) in milliseconds."""
    return 1e3 * statistics.median(samples)


def time_interleaved(cases: dict, repeats: int, slow, slow_repeats: int):
    """Median wall and CPU times (ms) of ``cases`` (name -> callable) and of ``slow`` (as
    ``"hmmlearn_loop"``), run interleaved so that load changes hit every case alike; every
    case is called once first to warm caches and lazily built parameters."""
    names = [*cases, "hmmlearn_loop"]
    wall: dict[str, list[float]] = {k: [] for k in names}
    cpu: dict[str, list[float]] = {k: [] for k in names}
    for f in cases.values():
        f()
    for i in range(repeats):
        todo = list(cases.items())
        if i < slow_repeats:
            todo.append(("hmmlearn_loop", slow))
        for name, f in todo:
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    return ({k: median_ms(v) for k, v in wall.items()},
            {k: median_ms(v) for k, v in cpu.items()})




def p95_ms(values: Sequence[float]) -> float:
    """The 95th percentile of ``values`` (seconds) in milliseconds."""
    return 1e3 * float(np.percentile(values, 95))
