"""Run directories: ``config.json``, ``episodes.jsonl``, and reading them back to resume.

A run directory holds::

    config.json     everything needed to repeat the run (argv, scenario and its arguments,
                    SPEC, episodes, seed, versions, git commit, primitive library checksum)
    episodes.jsonl  one JSON line per finished episode, appended and flushed as it finishes:
                    index, seed, metrics, who yielded, error (traceback or null), and a compact
                    record (positions every 0.1 s, collisions, decisions, predicted paths)
    summary.json    ``{"scenario", "policies", "episodes", "metrics": {NAME: {"mean", "ci95",
                    "n"} | null}, ...}``: deterministic, the same for any backend
    summary.md      the same as markdown tables, with the metric definitions
    timing.json     wall-clock numbers (decision latencies, seconds per episode): these are the
                    only outputs that change from one machine or worker count to another
    .lock           held by the process running or resuming the run (see :mod:`.dirlock`); it
                    is neither a result nor a sign that the directory holds a run
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .dirlock import DirectoryInUse, DirectoryLock
from .provenance import write_json
from .runspec import BenchmarkError, CheckedRun, RunSpec, episode_seed, one_line
from .yielding import YIELD_DEFINITION

REFERENCE_PREFIXES = ("level:", "estimating")


@dataclass
class RunState:
    """A run directory being filled: the checked run, its finished and lost episodes."""

    run: CheckedRun
    directory: Path
    episodes: dict[int, dict[str, Any]] = field(default_factory=dict)
    lost: dict[int, str] = field(default_factory=dict)
    summary: dict[str, Any] | None = None

    @property
    def spec(self) -> RunSpec:
        return self.run.spec

    @property
    def entries(self) -> list[str]:
        return list(self.run.entries)


_HELD: dict[Path, DirectoryLock] = {}  # the directories this process holds, until it exits


def hold(directory: Path, fresh: bool = False) -> None:
    """Hold ``directory`` (created if missing) for the rest of this process's life.

    Call it before reading or writing anything of a run there: a second run or resume of the
    same directory is then refused with :class:`BenchmarkError` naming the directory and the
    process that holds it, and so is a directory that cannot be created or written. With
    ``fresh``, a directory that already holds a run is refused too (:func:`check_fresh`), and
    it is checked under the lock, so that two runs cannot both find it fresh.
    """
    directory = Path(directory)
    key = directory.resolve()
    if key not in _HELD:
        try:
            _HELD[key] = DirectoryLock(directory).acquire()
        except DirectoryInUse as exc:
            raise BenchmarkError(str(exc)) from None
        except OSError as exc:
            raise BenchmarkError(f"{directory}: cannot write a run there "
                                 f"({exc.strerror or one_line(exc)})") from None
    if fresh:
        check_fresh(directory)


def held() -> list[Path]:
    """The directories this process holds, in the order it took them."""
    return [lock.directory for lock in _HELD.values()]


def check_fresh(directory: Path) -> None:
    """Refuse to start a new run where one already is."""
    directory = Path(directory)
    if (directory / "config.json").exists() or (directory / "episodes.jsonl").exists():
        raise BenchmarkError(f"{directory} already holds a run; finish it with --resume "
                             f"{directory} or choose another --out")


def prepare(run: CheckedRun, directory: Path, config: dict[str, Any] | None = None,
            resume: bool = False) -> RunState:
    """Create (or, with ``resume``, reopen) a run directory; nothing is played yet.

    On resume, finished episodes are read back (a truncated last line is dropped from the
    file) and only the missing ones will be played.
    """
    spec = run.spec
    directory = Path(directory)
    path = directory / "episodes.jsonl"
    directory.mkdir(parents=True, exist_ok=True)
    if config is not None:
        write_json(directory / "config.json", config)
    if not resume:
        path.write_text("")
        return RunState(run, directory, {})
    episodes = load_episodes(path, repair=True)
    for ep in episodes.values():
        if ep.get("seed") != episode_seed(spec.seed, ep["index"]):
            raise BenchmarkError(f"{path}: episode {ep['index']} has seed {ep.get('seed')}, "
                                 "not the one config.json gives; the file belongs to another "
                                 "run")
    # A run resumed with fewer --episodes keeps its extra lines on disk but not in the summary.
    episodes = {i: ep for i, ep in episodes.items() if i < spec.episodes}
    return RunState(run, directory, episodes)


def spec_from_config(config: dict[str, Any], path: Path) -> RunSpec:
    """The :class:`RunSpec` a run's ``config.json`` (read from ``path``) gives.

    ``BenchmarkError`` names the file and the first missing or ill-typed setting.
    """
    for key in ("scenario", "policies", "episodes", "seed"):
        if key not in config:
            raise BenchmarkError(f"{path}: no {key!r}; not a complete run config")
    for key, kind in (("scenario", str), ("policies", str), ("episodes", int), ("seed", int),
                      ("max_cycles", (int, type(None))), ("scenario_args", (dict, type(None)))):
        value = config.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise BenchmarkError(f"{path}: {key!r} is {value!r}, of the wrong type")
    max_cycles = config.get("max_cycles")
    if config["seed"] < 0 or config["episodes"] < 1 or (max_cycles is not None
                                                         and max_cycles < 1):
        raise BenchmarkError(f"{path}: 'seed' must be >= 0, 'episodes' and 'max_cycles' >= 1; "
                             f"got {config['seed']}, {config['episodes']}, {max_cycles}")
    return RunSpec.from_dict(config)


def load_episodes(path: Path, repair: bool = False) -> dict[int, dict[str, Any]]:
    """Finished episodes of an ``episodes.jsonl`` by index.

    A truncated or garbled line (a run killed while writing) is skipped; with ``repair`` the
    file is rewritten without such lines so that new lines can be appended after it.
    """
    path = Path(path)
    if not path.exists():
        return {}
    if not path.is_file():
        raise BenchmarkError(f"{path}: not a regular file")
    raw = path.read_bytes()
    episodes: dict[int, dict[str, Any]] = {}
    good: list[bytes] = []
    bad = 0
    for chunk in raw.split(b"\n"):
        if not chunk.strip():
            continue
        try:
            line = json.loads(chunk)
            index = int(line["index"])
        except (ValueError, KeyError, TypeError, RecursionError, OverflowError):
            bad += 1
            continue
        if index not in episodes:
            episodes[index] = line
            good.append(chunk)
    if repair and (bad or (raw and not raw.endswith(b"\n"))):
        tmp = path.with_suffix(".jsonl.tmp")
        tmp.write_bytes(b"".join(c + b"\n" for c in good))
        os.replace(tmp, path)
    return episodes


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from ``path``; ``BenchmarkError`` names the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise BenchmarkError(f"{path}: missing or not a regular file")
    try:
        data = json.loads(path.read_bytes())
    except (ValueError, RecursionError) as exc:
        raise BenchmarkError(f"{path}: not valid JSON ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise BenchmarkError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def run_config(run: CheckedRun, provenance: dict[str, Any],
               command: str = "run") -> dict[str, Any]:
    """``config.json`` of one run: the spec plus where and with what it was made."""
    spec = run.spec
    uses_reference = any(e.startswith(REFERENCE_PREFIXES) for e in run.entries)
    return {
        "command": command,
        **spec.to_dict(),
        "agents": run.assignment,
        "policy_options": policy_options(run.entries),
        "env_kwargs": spec.env_kwargs(),
        "episode_seeds": "int(numpy.random.SeedSequence(seed, spawn_key=(index,))"
                         ".generate_state(1)[0])",
        "yield_definition": YIELD_DEFINITION,
        **provenance,
        "primitive_library": primitive_library_info() if uses_reference else None,
    }


def policy_options(entries) -> dict[str, dict[str, Any]]:
    """Each distinct SPEC entry -> the keyword arguments its policy is built with (an infinite
    value as the text ``inf``, which JSON cannot hold as a number)."""
    from policies.registry import entry_options

    def plain(value):
        return str(value) if isinstance(value, float) and not math.isfinite(value) else value

    return {entry: {k: plain(v) for k, v in entry_options(entry).items()}
            for entry in dict.fromkeys(entries)}


def primitive_library_info() -> dict[str, Any]:
    """Checksum and size of the shipped primitive library, which the reference policies use."""
    try:
        from policies.primitives import load_default_library

        library = load_default_library()
        return {"checksum": getattr(library, "checksum", None),
                "size": _safe_len(library)}
    except Exception as exc:  # the library is optional for runs of baselines only
        return {"checksum": None, "note": f"library not loaded: {one_line(exc)[:200]}"}


def _safe_len(obj) -> int | None:
    try:
        return len(obj)
    except TypeError:
        return None
