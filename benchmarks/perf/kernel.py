"""The ``kernel`` section: forward log-likelihood of a window under every primitive, by the
kernels (the active backend and the pure-numpy path), beside the emission GEMM alone (the
floor) and a loop of hmmlearn ``score`` calls over the same models; also ``viterbi_all`` and
``recognise`` on a level-1 sequence.

Run as a script it measures a library of any size (default: a synthetic one)::

    python -m benchmarks.perf.kernel [--library PATH] [--repeats 50] [--json]

As a script it sets one BLAS thread unless the variables are already set, before numpy is
imported: BLAS threading changes the GEMM a lot on a busy machine.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from typing import Any

from ..provenance import BLAS_THREAD_VARS, limit_blas_threads

_NUMPY_PRELOADED = "numpy" in sys.modules  # then the thread settings below come too late
if __name__ == "__main__":
    limit_blas_threads()

import numpy as np  # noqa: E402

from policies.primitives import kernels  # noqa: E402
from policies.primitives.library import PrimitiveLibrary, synthetic_library  # noqa: E402

from .. import provenance  # noqa: E402
from .hmmlearn_scoring import HmmlearnScoring  # noqa: E402
from .timing import time_interleaved, window  # noqa: E402


def bench_kernel(quick: bool, seed: int = 0) -> dict[str, Any]:
    from policies.primitives import load_default_library

    library = load_default_library()
    rng = np.random.default_rng(seed)
    m_true = int(rng.integers(library.n_primitives))
    x = window(library, 100, rng, m_true)
    level1 = np.concatenate([x, window(library, 150, rng, m_true)])
    mask = np.zeros(level1.shape, dtype=bool)
    mask[:100, [0, 1, 2, 23, 24, 25]] = True  # the reasoner's default recognition dims
    mask[100:, 23:26] = True  # horizon: partner dims only
    active = kernels.backend()
    scoring = HmmlearnScoring()
    models = scoring.models(library)

    def with_backend(name, f):
        def run():
            kernels.set_backend(name)
            try:
                return f()
            finally:
                kernels.set_backend(active_request)
        return run

    active_request = "numba" if active == "numba" else "numpy"
    cases: dict[str, Callable[[], Any]] = {
        "emission_gemm": lambda: kernels.emission_loglik(library, x),
        "forward": lambda: kernels.forward_loglik(library, x),
        "viterbi_all": lambda: kernels.viterbi_all(library, x),
        "recognise_level1": lambda: kernels.recognise(library, level1, mask=mask),
        "forward_level1": lambda: kernels.forward_loglik(library, level1, mask=mask),
    }
    if active == "numba":
        cases["forward_numpy"] = with_backend("numpy", lambda: kernels.forward_loglik(library, x))
        cases["recognise_level1_numpy"] = with_backend(
            "numpy", lambda: kernels.recognise(library, level1, mask=mask))

    def hmmlearn_loop():
        for h in models:
            h.mask_ = None
            h.score(x)

    ref = np.array([h.score(x) for h in models])
    got = kernels.forward_loglik(library, x)
    max_rel = float(np.max(np.abs(got - ref) / np.maximum(np.abs(ref), 1e-300)))
    rec = kernels.recognise(library, level1, mask=mask)
    full = kernels.forward_loglik(library, level1, mask=mask)
    repeats, hmm_repeats = (8, 1) if quick else (60, 5)
    med, med_cpu = time_interleaved(cases, repeats, hmmlearn_loop, hmm_repeats)
    return {
        "library": {"n_primitives": library.n_primitives, "n_states": library.n_states,
                    "n_dims": library.n_dims, "checksum": library.checksum},
        "backend": active, "window_frames": 100, "level1_frames": int(level1.shape[0]),
        "repeats": {"kernels": repeats, "hmmlearn": hmm_repeats},
        "median_ms": med, "median_cpu_ms": med_cpu,
        "hmmlearn_over_forward": med["hmmlearn_loop"] / med["forward"],
        "forward_over_gemm": med["forward"] / med["emission_gemm"],
        "hmmlearn_per_model_ms": med["hmmlearn_loop"] / library.n_primitives,
        "forward_vs_hmmlearn_max_rel_diff": max_rel,
        "recognise_equals_argmax": bool(rec.primitive == int(np.argmax(full))),
        "recognise_candidates": int(rec.candidates),
        "load_average": provenance.load_average(),
    }




def measure(library: PrimitiveLibrary, n_frames: int = 100, horizon: int = 200, repeats: int = 50,
        hmmlearn_repeats: int = 5, seed: int = 0) -> dict:
    """Measure and return a dict of medians (ms), ratios and a correctness check."""
    from policies.primitives.training import to_hmmlearn

    rng = np.random.default_rng(seed)
    m_true = int(rng.integers(library.n_primitives))
    x = window(library, n_frames, rng, m_true)
    n_dims = library.n_dims
    level1 = np.concatenate([x, window(library, horizon, rng, m_true)])
    mask = np.zeros(level1.shape, dtype=bool)
    mask[:n_frames] = True
    mask[n_frames:, max(0, n_dims - 3):] = True  # partner dims

    models = [to_hmmlearn(library, m, start="uniform") for m in range(library.n_primitives)]
    ref = np.array([h.score(x) for h in models])
    got = kernels.forward_loglik(library, x)
    max_rel = float(np.max(np.abs(got - ref) / np.maximum(np.abs(ref), 1e-300)))

    cases = {
        "forward": lambda: kernels.forward_loglik(library, x),
        "emission_gemm": lambda: kernels.emission_loglik(library, x),
        "viterbi_all": lambda: kernels.viterbi_all(library, x),
        "forward_level1": lambda: kernels.forward_loglik(library, level1, mask=mask),
    }
    def hmmlearn_loop():
        for h in models:
            h.score(x)

    med, med_cpu = time_interleaved(cases, repeats, hmmlearn_loop, hmmlearn_repeats)
    return {
        "machine": {**provenance.machine(("numpy", "hmmlearn")),
                    "blas_threads_env": {k: os.environ.get(k) for k in BLAS_THREAD_VARS},
                    "numpy_imported_before_env": _NUMPY_PRELOADED},
        "library": {"n_primitives": library.n_primitives, "n_states": library.n_states,
                    "n_dims": n_dims, "checksum": library.checksum},
        "window_frames": n_frames,
        "level1_frames": int(level1.shape[0]),
        "repeats": {"kernels": repeats, "hmmlearn": min(repeats, hmmlearn_repeats)},
        "median_ms": med,
        "median_cpu_ms": med_cpu,
        "load_average": provenance.load_average(),
        "ratios": {
            "forward_over_gemm": med["forward"] / med["emission_gemm"],
            "hmmlearn_over_forward": med["hmmlearn_loop"] / med["forward"],
            "hmmlearn_per_model_ms": med["hmmlearn_loop"] / library.n_primitives,
            "cpu_forward_over_gemm": med_cpu["forward"] / med_cpu["emission_gemm"],
            "cpu_hmmlearn_over_forward": med_cpu["hmmlearn_loop"] / med_cpu["forward"],
        },
        "recognised": int(np.argmax(got)),
        "window_from": m_true,
        "forward_vs_hmmlearn_max_rel_diff": max_rel,
    }


def _print(res: dict) -> None:
    mach, lib, med, cpu, rat = (res["machine"], res["library"], res["median_ms"],
                                res["median_cpu_ms"], res["ratios"])
    print(f"machine: {mach['nproc']} cpus, {mach['cpu']}; numpy {mach['numpy']}, "
          f"hmmlearn {mach['hmmlearn']}; BLAS env {mach['blas_threads_env']}; load average "
          f"{res['load_average']}")
    print(f"library: M={lib['n_primitives']} S={lib['n_states']} D={lib['n_dims']}; window "
          f"{res['window_frames']} frames; medians over {res['repeats']['kernels']} "
          f"(hmmlearn {res['repeats']['hmmlearn']}) interleaved runs")
    print(f"  {'':<28}{'wall ms':>10}{'cpu ms':>10}")
    rows = [
        ("emission GEMM", "emission_gemm", "1.00x"),
        ("forward_loglik (batched)", "forward",
         f"{rat['forward_over_gemm']:.2f}x GEMM (cpu {rat['cpu_forward_over_gemm']:.2f}x)"),
        ("hmmlearn score loop", "hmmlearn_loop",
         f"{rat['hmmlearn_over_forward']:.1f}x forward (cpu "
         f"{rat['cpu_hmmlearn_over_forward']:.1f}x), {rat['hmmlearn_per_model_ms']:.3f} ms "
         "per model"),
        ("viterbi_all", "viterbi_all", ""),
        ("forward, level-1 sequence", "forward_level1",
         f"{res['level1_frames']} frames, horizon: partner dims only"),
    ]
    for label, key, note in rows:
        print(f"  {label:<28}{med[key]:10.3f}{cpu[key]:10.3f}   {note}")
    print(f"forward vs hmmlearn: max relative difference "
          f"{res['forward_vs_hmmlearn_max_rel_diff']:.2e}; recognised {res['recognised']} "
          f"(window cut from {res['window_from']})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.perf.kernel",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", help="library path (without or with .npz/.json); default: a "
                                      "synthetic 200-primitive library")
    ap.add_argument("--n-primitives", type=int, default=200,
                    help="size of the synthetic library")
    ap.add_argument("--frames", type=int, default=100, help="window length W")
    ap.add_argument("--horizon", type=int, default=200, help="level-1 horizon H (frames)")
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--hmmlearn-repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args(argv)
    if args.library:
        lib = PrimitiveLibrary.load(args.library)
    else:
        lib = synthetic_library(n_primitives=args.n_primitives, seed=args.seed)
    res = measure(lib, n_frames=args.frames, horizon=args.horizon, repeats=args.repeats,
              hmmlearn_repeats=args.hmmlearn_repeats, seed=args.seed)
    if args.json:
        json.dump(res, sys.stdout, indent=1)
        print()
    else:
        _print(res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
