"""Training interaction primitives: one left-to-right Gaussian HMM per demonstration.

hmmlearn trains (Baum-Welch, ``GaussianHMM(covariance_type="diag")``); the project's own
kernels score. hmmlearn (and scikit-learn behind it) is slow to import, so it is imported
inside the functions that need it, never at module import.

Choices (docs/method.md, sections 3 and 9):

- Topology: start in state 0 (``startprob = [1, 0, ...]``), transitions only i -> i and
  i -> i+1, the last state absorbing. hmmlearn's M-step keeps zero transitions at zero, so the
  band survives training.
- Initialisation from equal time segments: state k starts with the mean and variance of the
  k-th of ``n_states`` equal slices of the sequence and with an expected stay of one slice.
  ``init_params=""`` so hmmlearn's k-means start (which breaks left-to-right models: states
  drop out, rows become zero, log-likelihood NaN) never runs; ``params="tmc"`` (the start
  state is fixed by design).
- Variance floor: hmmlearn 0.3.3 applies ``min_covar`` only at initialisation, not in the M-step,
  so EM runs one iteration at a time and the variances are floored after every M-step
  (``covars_prior=0`` so the floor is the only regularisation of the variances).
- ``transmat_prior``: a pseudo-count of ``transition_pseudocount`` on both allowed transitions of
  every row, so no allowed transition dies (a zero a_{i,i+1} would cut the chain, and it could
  never come back).
- A state that receives no posterior mass in an iteration keeps its previous mean and variance
  (hmmlearn would divide 0 by 0).
- Parallel training runs in worker processes (``spawn``) with BLAS limited to one thread each,
  including ``n_jobs=1``, so the arrays are bit-identical whatever ``n_jobs`` is. Callers'
  scripts therefore need the usual ``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Mapping, Sequence

import numpy as np

from .library import FRAMES, PrimitiveLibrary

__all__ = [
    "DEFAULT_N_ITER",
    "DEFAULT_N_STATES",
    "DEFAULT_TOL",
    "DEFAULT_VARIANCE_FLOOR",
    "to_hmmlearn",
    "train_library",
    "train_primitive",
]

DEFAULT_N_STATES = 30
DEFAULT_VARIANCE_FLOOR = 1e-3
"""Variance floor in state-vector units squared: a standard deviation of about 3 cm, 3 cm/s,
0.03 rad/s or 1.8 degrees, well below the differences between demonstrations."""
DEFAULT_N_ITER = 100
DEFAULT_TOL = 1e-2
"""EM stops when the log-likelihood (nats) gains less than this in one iteration."""
DEFAULT_TRANSITION_PSEUDOCOUNT = 1e-2

_BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def _floor_array(variance_floor, n_dims: int) -> np.ndarray:
    vf = np.broadcast_to(np.asarray(variance_floor, dtype=np.float64), (n_dims,))
    if not (np.isfinite(vf).all() and (vf > 0).all()):
        raise ValueError(f"variance_floor must be finite and > 0, got {variance_floor!r}")
    return vf


def _band(n_states: int) -> np.ndarray:
    return np.eye(n_states, dtype=bool) | np.eye(n_states, k=1, dtype=bool)


def _segment_init(x: np.ndarray, n_states: int, vf: np.ndarray):
    """Means, variances (floored) and transitions from ``n_states`` equal time slices."""
    n_frames = x.shape[0]
    edges = np.linspace(0, n_frames, n_states + 1).round().astype(int)
    means = np.empty((n_states, x.shape[1]))
    variances = np.empty_like(means)
    transmat = np.zeros((n_states, n_states))
    for k in range(n_states):
        seg = x[edges[k]:edges[k + 1]]
        means[k] = seg.mean(axis=0)
        variances[k] = np.maximum(seg.var(axis=0), vf)
        if k < n_states - 1:
            leave = 1.0 / len(seg)
            transmat[k, k] = 1.0 - leave
            transmat[k, k + 1] = leave
    transmat[-1, -1] = 1.0
    return means, variances, transmat


def train_primitive(sequence, n_states: int = DEFAULT_N_STATES,
                    variance_floor=DEFAULT_VARIANCE_FLOOR, seed: int = 0,
                    n_iter: int = DEFAULT_N_ITER, tol: float = DEFAULT_TOL,
                    transition_pseudocount: float = DEFAULT_TRANSITION_PSEUDOCOUNT) -> dict:
    """Fit one left-to-right diagonal-Gaussian HMM to one (T, D) demonstration.

    Parameters
    ----------
    sequence
        (T, D) state vectors, T >= 2 * n_states frames (at least two per state).
    n_states
        Number of HMM states S.
    variance_floor
        Lower bound on every output variance (state-vector units squared): a float or (D,).
    seed
        Passed to hmmlearn as ``random_state``. With this initialisation EM draws no random
        numbers, so the result depends only on the sequence; the seed is kept for provenance.
    n_iter, tol
        At most ``n_iter`` EM iterations; stop when the log-likelihood gains less than ``tol``.
    transition_pseudocount
        Dirichlet pseudo-count added to both allowed transitions of every row in the M-step.

    Returns
    -------
    dict with ``startprob`` (S,), ``transmat`` (S, S), ``means`` (S, D), ``variances`` (S, D)
    (float64 arrays), ``log_likelihood`` (float, nats, of the sequence under the returned
    model, start in state 0), ``n_iter`` (int, iterations run) and ``converged`` (bool).
    """
    from hmmlearn import hmm

    x = np.asarray(sequence, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"sequence has shape {x.shape}, expected (T, D)")
    n_frames, n_dims = x.shape
    if n_states < 1:
        raise ValueError("n_states must be >= 1")
    if n_frames < 2 * n_states:
        raise ValueError(f"sequence has {n_frames} frames; {n_states} states need at least "
                         f"{2 * n_states}")
    if not np.isfinite(x).all():
        raise ValueError("sequence contains non-finite values")
    if not transition_pseudocount > 0:
        raise ValueError("transition_pseudocount must be > 0")
    vf = _floor_array(variance_floor, n_dims)
    band = _band(n_states)
    means, variances, transmat = _segment_init(x, n_states, vf)
    startprob = np.zeros(n_states)
    startprob[0] = 1.0

    model = hmm.GaussianHMM(
        n_components=n_states, covariance_type="diag", n_iter=1, tol=0.0,
        init_params="", params="tmc", random_state=seed, implementation="log",
        transmat_prior=np.where(band, 1.0 + transition_pseudocount, 1.0),
        covars_prior=0.0, covars_weight=1.0, means_prior=0.0, means_weight=0.0,
        min_covar=float(vf.min()))
    model.startprob_ = startprob
    model.transmat_ = transmat
    model.means_ = means
    model.covars_ = variances

    previous = -np.inf
    converged = False
    iterations = 0
    for iterations in range(1, n_iter + 1):  # noqa: B007
        with np.errstate(invalid="ignore", divide="ignore"):
            model.fit(x)
        logprob = float(model.monitor_.history[-1])  # before this iteration's M-step
        # the diag getter returns full (S, D, D) matrices
        new_means = np.asarray(model.means_, dtype=np.float64)
        new_vars = np.diagonal(model.covars_, axis1=1, axis2=2)
        lost = ~(np.isfinite(new_means).all(axis=1) & np.isfinite(new_vars).all(axis=1))
        means = np.where(lost[:, None], means, new_means)
        variances = np.where(lost[:, None], variances, np.maximum(new_vars, vf))
        model.means_ = means
        model.covars_ = variances
        tm = np.where(band, model.transmat_, 0.0)
        model.transmat_ = tm / tm.sum(axis=1, keepdims=True)
        if not math.isfinite(logprob):
            raise FloatingPointError(f"EM log-likelihood became {logprob} at iteration "
                                     f"{iterations}")
        if logprob - previous < tol:
            converged = True
            break
        previous = logprob

    result = {
        "startprob": np.asarray(model.startprob_, dtype=np.float64).copy(),
        "transmat": np.asarray(model.transmat_, dtype=np.float64).copy(),
        "means": means.copy(),
        "variances": variances.copy(),
        "log_likelihood": float(model.score(x)),
        "n_iter": iterations,
        "converged": converged,
    }
    return result


def _train_job(args):
    index, sequence, kwargs = args
    return index, train_primitive(sequence, **kwargs)


@contextlib.contextmanager
def _single_threaded_blas_env():
    """Set the BLAS thread variables to 1 for processes spawned inside the block."""
    saved = {k: os.environ.get(k) for k in _BLAS_ENV}
    try:
        for k in _BLAS_ENV:
            os.environ[k] = "1"
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def train_library(sequences: Sequence, labels: Sequence[Mapping], conditions: Sequence[Mapping],
                  seeds: Sequence[int], frame: str, dt: float, n_jobs: int | None = None,
                  progress: bool = True, info: Mapping | None = None,
                  **kw) -> PrimitiveLibrary:
    """Train one primitive per demonstration, in parallel, and assemble a library.

    Parameters
    ----------
    sequences
        M arrays (T_i, D) (lengths may differ; D must agree).
    labels, conditions, seeds
        One dict / dict / int per sequence; stored in the library. ``seeds[i]`` is passed to
        :func:`train_primitive` as its seed.
    frame, dt
        Library metadata: ``"reference"`` or ``"trunk"``, and the frame period (s).
    n_jobs
        Worker processes; None or <= 0: all cores (``os.cpu_count()``). Every job runs in a
        spawned worker with single-threaded BLAS, so results are bit-identical for any n_jobs.
    progress
        Show a tqdm progress bar (stderr).
    info
        Extra library ``info``; training settings, hmmlearn version and per-primitive
        log-likelihoods / iterations / convergence are added under ``"training"``.
    **kw
        Passed to :func:`train_primitive` (``n_states``, ``variance_floor``, ``n_iter``,
        ``tol``, ``transition_pseudocount``).
    """
    import concurrent.futures as cf
    import multiprocessing as mp

    from tqdm import tqdm

    n = len(sequences)
    if n == 0:
        raise ValueError("no sequences to train")
    for name, value in (("labels", labels), ("conditions", conditions), ("seeds", seeds)):
        if len(value) != n:
            raise ValueError(f"{name} has {len(value)} entries for {n} sequences")
    if frame not in FRAMES:
        raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
    bad = {"seed"} & set(kw)
    if bad:
        raise TypeError("pass per-primitive seeds through `seeds`, not `seed`")
    arrays = [np.ascontiguousarray(s, dtype=np.float64) for s in sequences]
    dims = {a.shape[1] if a.ndim == 2 else None for a in arrays}
    if len(dims) != 1 or None in dims:
        raise ValueError(f"sequences must all be (T, D) with the same D; got dims {dims}")
    settings = {
        "n_states": int(kw.get("n_states", DEFAULT_N_STATES)),
        "variance_floor": kw.get("variance_floor", DEFAULT_VARIANCE_FLOOR),
        "n_iter": int(kw.get("n_iter", DEFAULT_N_ITER)),
        "tol": float(kw.get("tol", DEFAULT_TOL)),
        "transition_pseudocount": float(kw.get("transition_pseudocount",
                                               DEFAULT_TRANSITION_PSEUDOCOUNT)),
    }
    unknown = set(kw) - set(settings)
    if unknown:
        raise TypeError(f"unknown training options {sorted(unknown)}")
    vf = settings["variance_floor"]
    vf = float(vf) if np.ndim(vf) == 0 else [float(v) for v in np.asarray(vf).reshape(-1)]
    settings["variance_floor"] = vf

    if n_jobs is None or n_jobs <= 0:
        workers = os.cpu_count() or 1
    else:
        workers = int(n_jobs)
    workers = max(1, min(workers, n))
    jobs = [(i, arrays[i], dict(settings, seed=int(seeds[i]))) for i in range(n)]
    results: list[dict | None] = [None] * n
    ctx = mp.get_context("spawn")
    with _single_threaded_blas_env(), \
            cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool, \
            tqdm(total=n, disable=not progress, desc="training primitives", unit="hmm") as bar:
        futures = [pool.submit(_train_job, job) for job in jobs]
        for fut in cf.as_completed(futures):
            i, res = fut.result()
            results[i] = res
            bar.update(1)

    import hmmlearn

    lib_info = dict(info or {})
    lib_info["training"] = {
        **settings,
        "hmmlearn_version": hmmlearn.__version__,
        "numpy_version": np.__version__,
        "log_likelihoods": [r["log_likelihood"] for r in results],
        "iterations": [r["n_iter"] for r in results],
        "converged": [r["converged"] for r in results],
        "n_frames": [int(a.shape[0]) for a in arrays],
    }
    return PrimitiveLibrary(
        np.stack([r["startprob"] for r in results]),
        np.stack([r["transmat"] for r in results]),
        np.stack([r["means"] for r in results]),
        np.stack([r["variances"] for r in results]),
        labels=list(labels), conditions=list(conditions), seeds=[int(s) for s in seeds],
        frame=frame, dt=dt, variance_floor=vf, info=lib_info)


def to_hmmlearn(library: PrimitiveLibrary, m: int, start: str = "first"):
    """An hmmlearn ``GaussianHMM`` with primitive m's parameters (for checks and benchmarks).

    ``start="uniform"`` gives it a uniform ``startprob_`` (what the kernels' ``uniform`` start
    computes); ``"first"`` the primitive's own.
    """
    from hmmlearn import hmm

    s = library.n_states
    model = hmm.GaussianHMM(n_components=s, covariance_type="diag", init_params="",
                            params="", implementation="log")
    if start == "uniform":
        model.startprob_ = np.full(s, 1.0 / s)
    elif start == "first":
        model.startprob_ = np.array(library.startprob[m])
    else:
        raise ValueError(f"start must be 'uniform' or 'first', got {start!r}")
    model.transmat_ = np.array(library.transmat[m])
    model.means_ = np.array(library.means[m])
    model.covars_ = np.array(library.variances[m])
    model.n_features = library.n_dims
    return model
