"""Confidence intervals of the benchmark's summaries.

A rate that is 0 or 1 per episode (an episode collided or not) gets a Wilson score interval:
unlike the percentile bootstrap it does not collapse to a point when every episode agrees, so
"0 collisions in 50 episodes" reads as [0, 0.071], not [0, 0]. Continuous metrics keep the
seeded percentile bootstrap over episodes.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / n`` (``n`` > 0)."""
    if n <= 0:
        raise ValueError(f"a Wilson interval needs n > 0 trials, got {n}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes={successes} is not in 0..{n}")
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n))
    # at p = 0 or 1 one bound is exactly 0 or 1; rounding must not move it past
    return max(0.0, centre - half) if successes else 0.0, \
        min(1.0, centre + half) if successes < n else 1.0


def binary_summary(values) -> dict[str, Any] | None:
    """Mean, 95 % Wilson interval and count of the finite 0/1 ``values`` (None if there are
    none); ``ValueError`` if one is neither 0 nor 1."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    if not np.all((v == 0) | (v == 1)):
        raise ValueError("a binary rate's per-episode values must be 0 or 1")
    k = int(v.sum())
    lo, hi = wilson_interval(k, int(v.size))
    return {"mean": k / v.size, "ci95": [lo, hi], "n": int(v.size), "interval": "wilson"}


def bootstrap_summary(values, seed: int, n_boot: int) -> dict[str, Any] | None:
    """Mean, 95 % percentile-bootstrap interval and count of the finite ``values`` (None if
    there are none), seeded."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    # A fresh generator per metric keeps each CI independent of which other metrics exist.
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, v.size, size=(n_boot, v.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return {"mean": float(v.mean()), "ci95": [float(lo), float(hi)], "n": int(v.size),
            "interval": "bootstrap"}
