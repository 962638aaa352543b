"""Recognition speed: batched forward kernel vs the emission GEMM alone vs looping hmmlearn.

Times, interleaved in one run (so background load hits all alike), the median of

1. ``kernels.forward_loglik`` of one W-frame (100), 26-dim window against the whole library,
2. ``kernels.emission_loglik`` of the same window (the GEMM the forward starts with),
3. a loop of hmmlearn ``GaussianHMM.score`` over every primitive (uniform start, same
   parameters),

plus, for reference, ``viterbi_all`` and a level-1-like sequence (window with all dims, then a
horizon with only the partner dims). The window is cut from one primitive (its means plus
noise along its states), so one model is near and the others are not, as in recognition.

BLAS threading changes the GEMM a lot on a busy machine: with two OpenBLAS threads on a
two-core machine that something else also uses, the 100 x 79 x 6000 GEMM went from about 1 ms
to 15 ms. Run as a script, this module therefore sets ``OPENBLAS_NUM_THREADS`` (and the OMP /
MKL equivalents) to 1 unless they are already set, before numpy is imported; the values in
effect are printed.

Usage::

    python -m benchmarks.perf_recognition [--library PATH] [--repeats 50] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_NUMPY_PRELOADED = "numpy" in sys.modules  # then the thread settings below come too late
if __name__ == "__main__":
    for _var in _THREAD_VARS:
        os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from benchmarks.machine import cpu_model  # noqa: E402
from policies.primitives import kernels  # noqa: E402
from policies.primitives.library import PrimitiveLibrary, synthetic_library  # noqa: E402


def _window(lib: PrimitiveLibrary, n_frames: int, rng: np.random.Generator, m: int):
    """A window walked through primitive m's states (its means plus its noise)."""
    states = np.sort(rng.integers(0, lib.n_states, n_frames))
    noise = rng.normal(size=(n_frames, lib.n_dims))
    return lib.means[m, states] + noise * np.sqrt(lib.variances[m, states])


def median_ms(samples: list[float]) -> float:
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


def run(library: PrimitiveLibrary, n_frames: int = 100, horizon: int = 200, repeats: int = 50,
        hmmlearn_repeats: int = 5, seed: int = 0) -> dict:
    """Measure and return a dict of medians (ms), ratios and a correctness check."""
    from policies.primitives.training import to_hmmlearn

    rng = np.random.default_rng(seed)
    m_true = int(rng.integers(library.n_primitives))
    x = _window(library, n_frames, rng, m_true)
    n_dims = library.n_dims
    level1 = np.concatenate([x, _window(library, horizon, rng, m_true)])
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
    import hmmlearn

    return {
        "machine": {"nproc": os.cpu_count(), "cpu": cpu_model(),
                    "python": platform.python_version(), "numpy": np.__version__,
                    "hmmlearn": hmmlearn.__version__,
                    "blas_threads_env": {k: os.environ.get(k) for k in _THREAD_VARS},
                    "numpy_imported_before_env": _NUMPY_PRELOADED},
        "library": {"n_primitives": library.n_primitives, "n_states": library.n_states,
                    "n_dims": n_dims, "checksum": library.checksum},
        "window_frames": n_frames,
        "level1_frames": int(level1.shape[0]),
        "repeats": {"kernels": repeats, "hmmlearn": min(repeats, hmmlearn_repeats)},
        "median_ms": med,
        "median_cpu_ms": med_cpu,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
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
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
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
    res = run(lib, n_frames=args.frames, horizon=args.horizon, repeats=args.repeats,
              hmmlearn_repeats=args.hmmlearn_repeats, seed=args.seed)
    if args.json:
        json.dump(res, sys.stdout, indent=1)
        print()
    else:
        _print(res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
