"""The costly predictions of the field's protocol (crowd simulations, HMMs), in worker processes.

Every window of every scene is predicted, so the work is cut into jobs (one file's crowd
simulations; a chunk of :data:`CHUNK` windows for one library's HMM predictions), run largest
first over ``jobs`` processes. Each worker receives the libraries once, at start. Results do
not depend on the number of processes: every prediction is deterministic and each job's
output goes back to its own windows.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np

CHUNK = 400
"""Windows per HMM job: large enough to keep a worker's plan cache warm, small enough to
balance two processes."""

_WORKER: dict = {}


def _start_worker(libraries: dict, horizon: int, window: int, floor) -> None:
    from .provenance import limit_blas_threads
    from .realdata_hmm import FieldHmm

    limit_blas_threads()
    _WORKER.clear()
    _WORKER.update({name: FieldHmm(lib, horizon, window, floor)
                    for name, lib in libraries.items()})


def _run_job(job):
    kind, key, payload = job
    if kind == "crowd":
        from .realdata_crowd import crowd_predictions
        from .realdata_windows import N_OBS, N_PRED

        return key, crowd_predictions(payload, N_OBS, N_PRED)
    library_name, positions, interacting, partners, dt = payload
    preds = _WORKER[library_name].predict(positions, interacting, partners, dt)
    # "real:eth" (the real-data library trained without eth) gives hmm_level0_real
    return key, {f"{level}_{library_name.split(':')[0]}": p for level, p in preds.items()}


def field_jobs(runs: dict, libraries: dict, crowd: bool = True) -> list:
    """The jobs of ``runs`` ``{run: [(file, Windows)]}`` for ``libraries`` ``{run: [library
    names]}``: ``(kind, (run, file index, first window), payload)``, largest first."""
    jobs, sizes = [], []
    for run, files in runs.items():
        for f, (_, windows) in enumerate(files):
            if crowd and len(windows):
                jobs.append(("crowd", (run, f, 0), windows))
                sizes.append(4 * len(windows))
            for name in libraries.get(run, []):
                for a in range(0, len(windows), CHUNK):
                    b = min(len(windows), a + CHUNK)
                    jobs.append(("hmm", (run, f, a), (
                        name, windows.positions[a:b], windows.interacting[a:b],
                        windows.partners[a:b], windows.dt)))
                    sizes.append(b - a)
    order = np.argsort(-np.asarray(sizes), kind="stable")
    return [jobs[i] for i in order]


def run_field_jobs(runs: dict, libraries: dict, library_objects: dict, crowd: bool = True,
                   horizon: int = 200, window: int = 100, floor=None, jobs: int | None = None,
                   log=lambda message: None) -> dict:
    """``{(run, file index): {method: (W, 12, 2)}}``: the crowd simulations and the HMM
    predictions (:class:`benchmarks.realdata_hmm.FieldHmm`) of every window of ``runs``.

    Args:
        runs: ``{run: [(file name, Windows)]}``.
        libraries: ``{run: [library key]}``, the libraries each run is predicted with; a key
            ``"kind:scene"`` names methods ``hmm_level0_<kind>`` and ``hmm_level1_<kind>``.
        library_objects: ``{library key: PrimitiveLibrary}``.
        jobs: worker processes (None: every core; 1: none, in this process).
    """
    todo = field_jobs(runs, libraries, crowd)
    out: dict = {}
    n_jobs = max(1, min(int(jobs or os.cpu_count() or 1), len(todo) or 1))
    init = (library_objects, horizon, window, floor)

    def collect(key, preds):
        run, f, a = key
        n = len(runs[run][f][1])
        cell = out.setdefault((run, f), {})
        for method, p in preds.items():
            if method not in cell:
                cell[method] = np.full((n, p.shape[1], 2), np.nan)
            cell[method][a:a + len(p)] = p

    if n_jobs == 1:
        _start_worker(*init)
        for k, job in enumerate(todo):
            collect(*_run_job(job))
            log(f"job {k + 1}/{len(todo)} done")
        return out
    with ProcessPoolExecutor(n_jobs, mp_context=get_context("spawn"), initializer=_start_worker,
                             initargs=init) as pool:
        for k, (key, preds) in enumerate(pool.map(_run_job, todo)):
            collect(key, preds)
            if (k + 1) % 10 == 0 or k + 1 == len(todo):
                log(f"{k + 1}/{len(todo)} prediction jobs done")
    return out
