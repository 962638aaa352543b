"""Where and with what a result was made: machine, versions, git commit, BLAS threads, JSON files.

This module imports nothing heavy at the top (numpy included), so that an entry point can call
:func:`limit_blas_threads` before anything loads a BLAS library.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BLAS_THREAD_VARS: tuple[str, ...] = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                     "MKL_NUM_THREADS")


def limit_blas_threads() -> None:
    """One BLAS thread per process unless the user chose otherwise.

    Benchmarks run one episode (or many small matrix products) per process; BLAS threads
    inside each would only oversubscribe the cores. Takes effect only before numpy is imported.
    """
    for var in BLAS_THREAD_VARS:
        os.environ.setdefault(var, "1")


def single_thread_env() -> dict[str, str]:
    """The environment variables that give a worker process one BLAS thread."""
    return {var: "1" for var in BLAS_THREAD_VARS}


def blas_threads() -> Any:
    """The BLAS thread pools in effect (threadpoolctl), else the variables that set them."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return {k: os.environ.get(k) for k in BLAS_THREAD_VARS}
    return [{"api": i.get("internal_api"), "threads": i.get("num_threads")}
            for i in threadpool_info()]


def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo``, else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def load_average() -> list[float] | None:
    """The 1, 5 and 15-minute load averages (None where the platform has none): on a shared
    machine timings mean little without them."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def versions(names: Sequence[str]) -> dict[str, str | None]:
    """Installed version of each distribution in ``names`` (None if it is not installed).

    Read from the package metadata, so nothing is imported to ask.
    """
    from importlib.metadata import version

    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = version(name)
        except Exception:
            out[name] = None
    return out


def machine(packages: Sequence[str] = ("numpy",)) -> dict[str, Any]:
    """CPU, core count, Python, platform and the versions of ``packages``."""
    return {"cpu": cpu_model(), "nproc": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), **versions(packages)}


def git_commit() -> tuple[str | None, bool | None]:
    """The project's commit and whether tracked files differ from it; ``(None, None)``
    outside a git checkout."""
    commit = dirty = None
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
        if commit:
            status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                    cwd=ROOT, capture_output=True, text=True, timeout=10)
            dirty = bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return commit, dirty


def project_version() -> str:
    """The installed project's version, else the environment package's own."""
    from importlib.metadata import version

    try:
        return version("recursive-crowd")
    except Exception:
        import recursive_crowd_env
        return recursive_crowd_env.__version__


def run_provenance(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Versions, git commit and command line, for a run's ``config.json``."""
    import numpy as np

    commit, dirty = git_commit()
    found = {"python": platform.python_version(), "numpy": np.__version__,
             **versions(("pymunk", "pettingzoo", "hmmlearn"))}
    return {"argv": list(sys.argv if argv is None else argv), "version": project_version(),
            "git_commit": commit, "git_dirty": dirty, "versions": found,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def write_json(path: Path, data: Any, *, indent: int = 2, sort_keys: bool = False,
               default: Callable[[Any], Any] | None = None, allow_nan: bool = False) -> None:
    """Write ``data`` as JSON atomically (a temporary file, then a rename), creating the
    directory: a run killed while writing leaves the old file or the new one, never half.

    NaN and infinity are refused unless ``allow_nan``, since they are not JSON.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=indent, sort_keys=sort_keys, default=default,
                      allow_nan=allow_nan)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text + "\n")
    os.replace(tmp, path)
