"""Where episodes run: in this process, in local worker processes, or as Ray tasks.

Each backend turns a list of jobs into an iterator of outcomes ``(job, line, why_lost)``, in
the order they finish; a job whose worker died has ``line`` None and says why.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Iterator, Sequence
from multiprocessing.connection import wait
from typing import Any

from .episode import play_episode
from .provenance import ROOT, single_thread_env
from .runspec import one_line

Job = tuple[int, dict[str, Any], int]  # (run number, CheckedRun.to_job(), episode index)
Outcome = tuple[Job, dict[str, Any] | None, str | None]  # (job, line, why it was lost)


def serial(jobs: Sequence[Job]) -> Iterator[Outcome]:
    for job in jobs:
        yield job, play_episode(job[1], job[2]), None


def _worker_main(conn) -> None:
    # Ctrl-C goes to the whole process group; the parent alone decides what to do with it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if job is None:
            return
        try:
            conn.send(play_episode(job[0], job[1]))
        except (BrokenPipeError, OSError):
            return


class _Worker:
    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        self.process.start()
        child.close()
        self.job: Job | None = None

    def stop(self, force: bool) -> None:
        if not force and self.process.is_alive():
            try:
                self.conn.send(None)
            except OSError:
                pass
            self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


def _context():
    methods = multiprocessing.get_all_start_methods()
    # forkserver forks workers from a clean, single-threaded server (fork from a process
    # running tqdm's monitor thread is unsafe); spawn where forkserver does not exist.
    method = "forkserver" if "forkserver" in methods else "spawn"
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(["benchmarks.episode", "recursive_crowd_env",
                                    "policies.registry", "policies.rollout"])
    return ctx


def processes(jobs: Sequence[Job], workers: int) -> Iterator[Outcome]:
    ctx = _context()
    pending = deque(jobs)
    pool = [_Worker(ctx) for _ in range(min(workers, len(pending)))]
    deaths = 0
    clean = False
    try:
        while pending or any(w.job is not None for w in pool):
            for k, w in enumerate(pool):
                if w.job is None and pending:
                    job = pending.popleft()
                    try:
                        w.conn.send((job[1], job[2]))
                        w.job = job
                    except OSError:
                        pending.appendleft(job)
                        w.stop(force=True)
                        pool[k] = _Worker(ctx)
            busy = [w for w in pool if w.job is not None]
            ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy]))
            for k, w in enumerate(pool):
                if w.job is None or (w.conn not in ready and w.process.sentinel not in ready):
                    continue
                job, w.job = w.job, None
                line = None
                if w.conn in ready or w.conn.poll():
                    try:
                        line = w.conn.recv()
                    except (EOFError, OSError):
                        line = None
                if line is not None:
                    yield job, line, None
                    continue
                w.process.join(timeout=5)  # the pipe can close before the process is reaped
                code = w.process.exitcode
                w.stop(force=True)
                deaths += 1
                why = (f"the worker died (exit code {code}" +
                       (f", signal {-code}" if code is not None and code < 0 else "") + ")")
                yield job, None, why
                if deaths > 2 * len(pool) + 3:
                    raise RuntimeError(f"{deaths} workers died; giving up (last: {why})")
                pool[k] = _Worker(ctx)
        clean = True
    finally:
        for w in pool:
            w.stop(force=not clean)


def ray_tasks(jobs: Sequence[Job], workers: int | None,
              address: str | None) -> Iterator[Outcome]:
    import ray

    root = str(ROOT)
    threads = single_thread_env()
    if address:
        import benchmarks
        import policies
        import recursive_crowd_env
        # A cluster's nodes may not have the project: ship the three packages with the job.
        runtime_env = {"py_modules": [recursive_crowd_env, policies, benchmarks],
                       "env_vars": threads}
        ray.init(address=address, runtime_env=runtime_env, log_to_driver=False,
                 logging_level="WARNING")
    else:
        env_vars = {**threads, "PYTHONPATH": os.pathsep.join(
            p for p in (root, os.environ.get("PYTHONPATH")) if p)}
        # "local": a new local Ray, as --address's help promises. With address=None, Ray joins
        # the cluster RAY_ADDRESS names or the last one `ray start` left on the machine, and
        # then refuses num_cpus (ValueError: a traceback instead of a run).
        ray.init(address="local", num_cpus=workers, include_dashboard=False,
                 log_to_driver=False, logging_level="WARNING",
                 runtime_env={"env_vars": env_vars})
    remote = ray.remote(num_cpus=1, max_retries=1)(play_episode)
    limit = 2 * max(1, int(ray.cluster_resources().get("CPU", 1)))
    pending = deque(jobs)
    running: dict[Any, Job] = {}
    try:
        while pending or running:
            while pending and len(running) < limit:
                job = pending.popleft()
                running[remote.remote(job[1], job[2])] = job
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                job = running.pop(ref)
                try:
                    yield job, ray.get(ref), None
                except ray.exceptions.RayError as exc:
                    yield job, None, f"the Ray task failed ({one_line(exc)[:300]})"
    finally:
        for ref in running:
            ray.cancel(ref, force=True)
        ray.shutdown()
