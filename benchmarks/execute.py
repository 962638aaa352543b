"""Playing the missing episodes of runs on a backend, saving each line as it arrives.

Ctrl-C stops the workers and raises :class:`Interrupted` with everything finished kept.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from . import backends
from .provenance import write_json
from .rundir import RunState
from .runspec import episode_seed
from .summary import summarize, summary_markdown, timing


class Interrupted(Exception):
    """Raised by :func:`execute` on Ctrl-C once the workers are stopped."""

    def __init__(self, done: int, total: int, directories: Sequence[Path]):
        super().__init__(f"interrupted after {done} of {total} episodes")
        self.done, self.total, self.directories = done, total, list(directories)


def execute(states: Sequence[RunState], workers: int = 1, backend: str = "process",
            address: str | None = None, progress: bool = True,
            on_episode: Callable[[RunState, dict[str, Any]], None] | None = None,
            desc: str | None = None) -> None:
    """Play every missing episode of ``states``, append each line as it arrives, summarise.

    All runs share one pool of workers (so a sweep has no idle tail between runs). Each
    finished episode is written and flushed at once; Ctrl-C stops the workers and raises
    :class:`Interrupted` with everything finished kept. A worker that dies loses only its
    episode, which is reported and left for ``--resume``.
    """
    from tqdm import tqdm

    jobs: list[backends.Job] = []
    for k, state in enumerate(states):
        job = state.run.to_job()
        jobs += [(k, job, i) for i in range(state.spec.episodes) if i not in state.episodes]
    # Episode 0 of every run, then episode 1, ...: the rate (and so the ETA) stays even across
    # a sweep of cheap and costly runs, and an interrupted sweep has a little of every run.
    jobs.sort(key=lambda job: (job[2], job[0]))
    done_before = sum(len(s.episodes) for s in states)
    total = done_before + len(jobs)
    started = time.perf_counter()
    handles = {k: open(s.directory / "episodes.jsonl", "a") for k, s in enumerate(states)}
    bar = tqdm(total=total, initial=done_before, unit="ep", desc=desc, disable=not progress,
               file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
    if backend == "ray":
        outcomes = backends.ray_tasks(jobs, workers, address)
    elif workers <= 1 or len(jobs) <= 1:
        outcomes = backends.serial(jobs)
    else:
        outcomes = backends.processes(jobs, workers)
    try:
        for (k, _, index), line, lost in outcomes:
            state = states[k]
            if line is None:
                seed = episode_seed(state.spec.seed, index)
                state.lost[index] = lost or "lost"
                bar.write(f"{state.spec.name}: episode {index} (seed {seed}) was not saved: "
                          f"{lost}", file=sys.stderr)
                bar.update(1)
                continue
            handles[k].write(json.dumps(line, separators=(",", ":"), allow_nan=False) + "\n")
            handles[k].flush()
            state.episodes[index] = line
            if line.get("error"):
                bar.write(f"{state.spec.name}: episode {index} (seed {line['seed']}) failed:\n"
                          f"{line['error'].rstrip()}", file=sys.stderr)
            if on_episode is not None:
                on_episode(state, line)
            bar.update(1)
    except KeyboardInterrupt:
        close = getattr(outcomes, "close", None)
        if close is not None:
            close()
        bar.close()
        for h in handles.values():
            h.close()
        done = sum(len(s.episodes) for s in states)
        raise Interrupted(done, total, [s.directory for s in states]) from None
    finally:
        for h in handles.values():
            h.close()
    bar.close()
    elapsed = time.perf_counter() - started
    for state in states:
        state.summary = summarize(state.spec, state.episodes, state.entries)
        write_json(state.directory / "summary.json", state.summary)
        (state.directory / "summary.md").write_text(summary_markdown(state.summary))
        write_json(state.directory / "timing.json",
                   timing(state.episodes, elapsed, {"workers": workers, "backend": backend}))
