"""``recursive-crowd-bench perf``: run the sections, write ``perf.json`` and ``perf.png``.

Every figure is a median; ``--quick`` runs a reduced version of each section, for CI smoke
tests. The sections: ``kernel``, ``startup``, ``decision``, ``episodes``, ``env`` (steps/s
against MPE ``simple_spread`` and the growth of the step cost with the number of walkers),
``vector`` (walker-steps/s of the batched environment against SuperSuit and MPE2), ``library``,
``scaling``, ``partners`` (decision time against the number of partners weighed) and
``obstacles`` (the step cost of a crowd with 10 obstacles against without).

Usage::

    recursive-crowd-bench perf [--quick] [--out DIR] [--only SECTIONS] [--blas-threads N]
    python -m benchmarks.perf --quick
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from policies.primitives.library import json_default

from .. import provenance
from ..provenance import load_average
from .report import format_report, plot, targets

SECTIONS = ("kernel", "startup", "decision", "episodes", "env", "vector", "library", "scaling",
            "partners", "obstacles")
MACHINE_PACKAGES = ("numpy", "numba", "hmmlearn", "pymunk", "pettingzoo", "mpe2")


def machine() -> dict[str, Any]:
    """The machine, the versions that matter for speed, the kernel backend and BLAS threads."""
    from policies.primitives import kernels

    return {**provenance.machine(MACHINE_PACKAGES), "kernel_backend": kernels.backend(),
            "blas_threads": provenance.blas_threads()}


def _sections() -> dict[str, Callable[[bool], dict[str, Any]]]:
    from .decision import bench_decision
    from .env import bench_env
    from .episodes import bench_episodes
    from .kernel import bench_kernel
    from .library import bench_library
    from .obstacles import bench_obstacles
    from .partners import bench_partners
    from .scaling import bench_scaling
    from .startup import bench_startup
    from .vector import bench_vector

    return {"kernel": bench_kernel, "startup": bench_startup, "decision": bench_decision,
            "episodes": bench_episodes, "env": bench_env, "vector": bench_vector,
            "library": bench_library, "scaling": bench_scaling, "partners": bench_partners,
            "obstacles": bench_obstacles}


def run(quick: bool = False, only: Sequence[str] | None = None, out: Path | None = None,
        progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the sections (all by default) and return the result; with ``out``, write
    ``perf.json`` and ``perf.png`` there."""
    sections = list(only or SECTIONS)
    unknown = [s for s in sections if s not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown sections {unknown}; known: {SECTIONS}")
    started = time.perf_counter()
    res: dict[str, Any] = {"quick": quick, "sections": sections,
                           "load_average_start": load_average(), "machine": machine()}
    bench = _sections()
    for name in SECTIONS:
        if name in sections:
            if progress:
                progress(f"{name} (load {load_average()})")
            t0 = time.perf_counter()
            res[name] = bench[name](quick)
            res[name]["section_s"] = time.perf_counter() - t0
    res["load_average_end"] = load_average()
    res["elapsed_s"] = time.perf_counter() - started
    res["targets"] = targets(res)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        png = plot(res, out / "perf.png")
        res["plot"] = str(png) if png else None
        provenance.write_json(out / "perf.json", res, indent=1, default=json_default,
                              allow_nan=True)
    return res


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="a reduced run of every section (CI smoke test, < 60 s)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="where perf.json and perf.png go (default: results/perf-<time>)")
    parser.add_argument("--only", default=None, metavar="SECTIONS",
                        help=f"comma-separated subset of: {', '.join(SECTIONS)}")
    parser.add_argument("--blas-threads", default=None, metavar="N",
                        help="BLAS threads while measuring: a number, or 'default' for "
                             "numpy's default (one per CPU); default: as in effect (the "
                             "benchmark CLI sets 1 unless OPENBLAS_NUM_THREADS is set)")


def main_from_args(args: argparse.Namespace) -> int:
    only = [s.strip() for s in args.only.split(",") if s.strip()] if args.only else None
    if only:
        unknown = [s for s in only if s not in SECTIONS]
        if unknown:
            sys.stderr.write(f"recursive-crowd-bench: error: unknown perf sections {unknown}; "
                             f"known: {', '.join(SECTIONS)}\n")
            return 2
    out = args.out or Path("results") / time.strftime("perf-%Y%m%d-%H%M%S")
    limiter = _blas_limit(args.blas_threads)
    try:
        res = run(quick=args.quick, only=only, out=out,
                  progress=lambda s: print(f"perf: {s}", file=sys.stderr, flush=True))
    finally:
        if limiter is not None:
            limiter.unregister()
    print(format_report(res))
    print(f"\nresults: {out / 'perf.json'}")
    if res.get("plot"):
        print(f"plot: {res['plot']}")
    return 0


def _blas_limit(value):
    if value is None:
        return None
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        sys.stderr.write("perf: --blas-threads needs threadpoolctl; ignored\n")
        return None
    n = os.cpu_count() if value == "default" else int(value)
    return threadpool_limits(limits=n, user_api="blas")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.perf",
                                     description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return main_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
