"""The ``startup`` section: a fresh process importing the environment and the reference policies
and loading the shipped library, against a fresh process doing a bare ``import numpy``; which
heavy modules were imported on the way."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from typing import Any

from ..provenance import ROOT, load_average

HEAVY_MODULES = ("hmmlearn", "sklearn", "scipy", "numba", "matplotlib", "torch", "mpe2")

_STARTUP_CODE = """
import json, sys, time
t0 = time.perf_counter()
import numpy
t1 = time.perf_counter()
import recursive_crowd_env
import policies.baselines, policies.estimating, policies.recursive, policies.registry
from policies.primitives import load_default_library
load_default_library()
t2 = time.perf_counter()
print(json.dumps({"numpy_s": t1 - t0, "rest_s": t2 - t1, "total_s": t2 - t0,
                  "heavy": [m for m in HEAVY if m in sys.modules]}))
"""

_NUMPY_CODE = """
import json, time
t0 = time.perf_counter()
import numpy
print(json.dumps({"total_s": time.perf_counter() - t0}))
"""


def _fresh(code: str) -> tuple[dict[str, Any], float]:
    root = ROOT
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=root, env=env)
    wall = time.perf_counter() - t0
    return json.loads(out.stdout.strip().splitlines()[-1]), wall


def bench_startup(quick: bool) -> dict[str, Any]:
    code = _STARTUP_CODE.replace("HEAVY", repr(HEAVY_MODULES))
    runs = 2 if quick else 7
    full, bare, full_wall, bare_wall = [], [], [], []
    heavy: set[str] = set()
    _fresh(_NUMPY_CODE)  # warm the file cache once
    _fresh(code)
    for _ in range(runs):  # alternate, so that load hits both alike
        res, wall = _fresh(_NUMPY_CODE)
        bare.append(res["total_s"])
        bare_wall.append(wall)
        res, wall = _fresh(code)
        full.append(res["total_s"])
        full_wall.append(wall)
        heavy.update(res["heavy"])
    return {"runs": runs,
            "imports_and_library_s": statistics.median(full),
            "bare_numpy_s": statistics.median(bare),
            "process_wall_s": statistics.median(full_wall),
            "bare_numpy_process_wall_s": statistics.median(bare_wall),
            "heavy_modules_imported": sorted(heavy),
            "load_average": load_average()}
