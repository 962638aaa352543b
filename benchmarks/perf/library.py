"""The ``library`` section: building a library of 200 primitives on all cores."""

from __future__ import annotations

import os
import time
from typing import Any

from ..provenance import load_average


def bench_library(quick: bool) -> dict[str, Any]:
    from policies.primitives import build_library, load_default_library

    n_rec = 2 if quick else 100
    t0 = time.perf_counter()
    lib = build_library(seed=0, n_recordings=n_rec, n_jobs=None, progress=False)
    wall = time.perf_counter() - t0
    shipped = load_default_library()
    return {"n_primitives": lib.n_primitives, "n_recordings": n_rec, "workers": os.cpu_count(),
            "wall_s": wall, "per_primitive_s": wall / lib.n_primitives,
            "same_as_shipped": (lib.checksum == shipped.checksum) if n_rec == 100 else None,
            "load_average": load_average()}
