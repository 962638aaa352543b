"""Running benchmark episodes: seeds, workers, run directories, summaries, and who yielded.

A *run* is one scenario, one policy SPEC and N seeded episodes (:class:`RunSpec`). Episode ``i``
of a run with seed ``S`` always uses the environment seed :func:`episode_seed` ``(S, i)``,
whatever process or machine plays it, and every summary is computed from the episodes sorted by
index, so the numbers never depend on the backend or the number of workers.

Run directory (see :func:`execute`)::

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

Who yielded (:func:`yield_analysis`): a walker *yielded* in an episode if, between the start
and its closest approach to any other walker (or its first collision, if earlier), it moved
more than ``YIELD_LATERAL_M`` = 0.2 m sideways off the straight line from its start to its goal
(``swerve_left`` / ``swerve_right``, sides as seen by the walker) or its speed fell below
``1 - YIELD_SPEED_DROP`` = 70 % of its preferred speed (``slow``); otherwise it kept
``straight``. The definition is geometric, so it applies to every policy alike.

The paper's role sequence (section 5.3, "A yields, B sees it and keeps straight") is counted
per episode: some walker yielded, and the walker whose closest approach it was kept straight
after deciding, before that approach, about it at an even level >= 2 on an estimate of level
>= 1 (``saw_partner_respond``; only a walker that publishes level estimates can show it).
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import signal
import sys
import time
import traceback
from collections import Counter, deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

import numpy as np

from .metrics import (
    METRIC_DEFINITIONS,
    SCALAR_METRICS,
    aggregate,
    bootstrap_summary,
    episode_metrics,
    format_table,
)

YIELD_LATERAL_M = 0.2
YIELD_SPEED_DROP = 0.3
RECORD_STRIDE = 10  # compact records keep every 10th row: 0.1 s at 100 Hz
N_BOOT = 1000
LATENCY_SAMPLE = 200

YIELD_DEFINITION = (
    "A walker yielded if, before its closest approach to any other walker (or its first "
    f"collision, if earlier), it moved more than {YIELD_LATERAL_M} m sideways off the straight "
    "line from its start to its goal (swerve_left / swerve_right, as seen by the walker) or its "
    f"speed fell below {1 - YIELD_SPEED_DROP:.0%} of its preferred speed (slow); otherwise it "
    "kept straight.")
SEQUENCE_DEFINITION = (
    "One walker yielded, and the walker it came closest to kept straight "
    "having decided about it, before that approach, at an even level >= 2 on an estimate of "
    "level >= 1 (it saw its partner respond and went on).")

SUMMARY_METRICS: tuple[str, ...] = SCALAR_METRICS + ("level_estimation_accuracy",)
TABLE_METRICS: tuple[str, ...] = ("collision", "success", "timeout", "time_to_goal",
                                  "path_length_ratio", "min_distance",
                                  "personal_space_intrusion", "level_estimation_accuracy")
REFERENCE_PREFIXES = ("level:", "estimating")


class BenchmarkError(ValueError):
    """A bad argument or run directory, found before any episode runs."""


class Interrupted(Exception):
    """Raised by :func:`execute` on Ctrl-C once the workers are stopped."""

    def __init__(self, done: int, total: int, directories: Sequence[Path]):
        super().__init__(f"interrupted after {done} of {total} episodes")
        self.done, self.total, self.directories = done, total, list(directories)


# -- what one run is ---------------------------------------------------------------------------

@dataclass(frozen=True)
class RunSpec:
    """One scenario, one assignment of policies, ``episodes`` seeded episodes."""

    scenario: str
    policies: str
    episodes: int
    seed: int = 0
    scenario_args: dict[str, Any] = field(default_factory=dict)
    max_cycles: int | None = None
    label: str | None = None

    def env_kwargs(self) -> dict[str, Any]:
        kwargs: dict[str, Any] = {"scenario": self.scenario,
                                  "scenario_kwargs": dict(self.scenario_args) or None}
        if self.max_cycles is not None:
            kwargs["max_cycles"] = int(self.max_cycles)
        return kwargs

    def to_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "scenario_args": dict(self.scenario_args),
                "policies": self.policies, "episodes": int(self.episodes),
                "seed": int(self.seed), "max_cycles": self.max_cycles, "label": self.label}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        return cls(scenario=data["scenario"], policies=data["policies"],
                   episodes=int(data["episodes"]), seed=int(data["seed"]),
                   scenario_args=dict(data.get("scenario_args") or {}),
                   max_cycles=data.get("max_cycles"), label=data.get("label"))

    @property
    def name(self) -> str:
        return self.label or f"{self.scenario} {self.policies}"


def episode_seed(seed: int, index: int) -> int:
    """Environment seed of episode ``index``: ``SeedSequence(seed).spawn(n)[index]`` as an int.

    ``spawn(n)[i]`` is ``SeedSequence(seed, spawn_key=(i,))`` for any ``n``, so adding episodes
    to a run never changes the seeds of the ones it has.
    """
    return int(np.random.SeedSequence(int(seed), spawn_key=(int(index),)).generate_state(1)[0])


def check_run(spec: RunSpec) -> list[str]:
    """Validate a run before any work; return its SPEC entries, one per agent.

    Builds the environment once and one policy per distinct entry, so an unknown scenario,
    scenario argument, policy or a SPEC of the wrong length fails here, as
    :class:`BenchmarkError` with a one-line message.
    """
    from policies.registry import make_policy, parse_spec
    from recursive_crowd_env import SCENARIOS, parallel_env

    if spec.scenario not in SCENARIOS:
        raise BenchmarkError(f"unknown scenario {spec.scenario!r}; known: "
                             f"{', '.join(sorted(SCENARIOS))}")
    if isinstance(spec.episodes, bool) or int(spec.episodes) < 1:
        raise BenchmarkError(f"--episodes must be a positive integer, got {spec.episodes}")
    if spec.max_cycles is not None and int(spec.max_cycles) < 1:
        raise BenchmarkError(f"--max-cycles must be a positive integer, got {spec.max_cycles}")
    try:
        env = parallel_env(**spec.env_kwargs())
    except (ValueError, TypeError) as exc:
        raise BenchmarkError(_one_line(exc)) from None
    agents = list(env.possible_agents)
    env.close()
    try:
        entries = parse_spec(spec.policies, len(agents))
        for entry in dict.fromkeys(entries):
            make_policy(entry)
    except ImportError as exc:
        raise BenchmarkError(f"policies {spec.policies!r}: a policy is not available "
                             f"({_one_line(exc)})") from None
    except Exception as exc:  # a user's module:callable may raise anything
        raise BenchmarkError(_one_line(exc)) from None
    return entries


def _one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return " ".join(text.split())


# -- one episode (runs in a worker) -------------------------------------------------------------

class _CheckedPolicy:
    """Names a policy by its SPEC entry and turns a bad action into an exception in ``act``.

    The entry (``level:2``, not the class's own name) is what tables group by, and an action
    that the environment would reject is caught where ``run_episode(catch_errors=True)`` keeps
    the record of the episode so far.
    """

    def __init__(self, policy, entry: str):
        self._policy = policy
        self.name = entry

    @property
    def explanation(self):
        return getattr(self._policy, "explanation", None)

    def reset(self, seed: int | None = None) -> None:
        self._policy.reset(seed)

    def act(self, observation, info):
        action = self._policy.act(observation, info)
        try:
            arr = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"policy {self.name!r} returned a non-numeric action "
                             f"{action!r}") from None
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"policy {self.name!r} returned {arr.tolist()!r}; expected 3 "
                             "finite numbers (forward m/s, lateral m/s, yaw rate rad/s)")
        return arr.astype(np.float32)


def play_episode(spec: dict[str, Any], index: int) -> dict[str, Any]:
    """Play episode ``index`` of the run ``spec`` (a :meth:`RunSpec.to_dict`): one JSON line.

    Builds its own environment and policies, so any process can call it. An exception in a
    policy (or anywhere in the episode) is returned as the episode's ``error`` traceback.
    """
    from policies.registry import make_policy, parse_spec
    from policies.rollout import run_episode
    from recursive_crowd_env import parallel_env

    run = RunSpec.from_dict(spec)
    seed = episode_seed(run.seed, index)
    started = time.perf_counter()
    out: dict[str, Any] = {"index": int(index), "seed": seed}
    try:
        env = parallel_env(**run.env_kwargs())
        entries = parse_spec(run.policies, len(env.possible_agents))
        policies = {a: _CheckedPolicy(make_policy(e), e)
                    for a, e in zip(env.possible_agents, entries, strict=True)}
        record = run_episode(env, policies, seed=seed, scenario_name=run.scenario,
                             catch_errors=True)
        env.close()
    except Exception:
        out.update(error=traceback.format_exc(), metrics={"error": 1.0}, agents={},
                   record=None, steps=0, wall_s=round(time.perf_counter() - started, 4))
        return out
    metrics = _json_clean(episode_metrics(record))
    metrics["latency_ms"] = {k: _latency_sample(v)
                             for k, v in metrics.get("latency_ms", {}).items()}
    out.update(error=record.error, metrics=metrics, agents=_json_clean(yield_analysis(record)),
               record=compact_record(record), steps=record.steps,
               wall_s=round(time.perf_counter() - started, 4))
    return out


def _latency_sample(values: Sequence[float], size: int = LATENCY_SAMPLE) -> list[float]:
    """At most ``size`` latencies: evenly spaced order statistics of all of them.

    Policies that publish no explanation are timed at every step (thousands per episode);
    their quantiles survive this, and episodes.jsonl stays a few kB per episode.
    """
    v = np.sort(np.asarray([x for x in values if x is not None], dtype=float))
    if v.size > size:
        v = v[np.round(np.linspace(0, v.size - 1, size)).astype(int)]
    return [round(float(x), 4) for x in v]


def _json_clean(value):
    if isinstance(value, dict):
        return {str(k): _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_clean(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def yield_analysis(record, lateral: float = YIELD_LATERAL_M,
                   speed_drop: float = YIELD_SPEED_DROP) -> dict[str, dict[str, Any]]:
    """Per agent: did it yield before its closest approach, and how (see module docstring)."""
    positions = np.asarray(record.positions, dtype=float)
    velocities = np.asarray(record.velocities, dtype=float)
    active = np.asarray(record.active, dtype=bool)
    agents = list(record.agents)
    rows, n = active.shape
    index = {a: i for i, a in enumerate(agents)}
    # Row ``step`` is the state just before the step in which the contact began; anything
    # after it (a push, a stop) is the collision's doing, not the walker's.
    first_contact = np.full(n, rows, dtype=int)
    for step, a, b in record.collisions:
        for k in (index[a], index[b]):
            first_contact[k] = min(first_contact[k], int(step))
    starts = np.asarray(record.starts, dtype=float)
    goals = np.asarray(record.goals, dtype=float)
    speeds = np.asarray(record.preferred_speeds, dtype=float)
    out: dict[str, dict[str, Any]] = {}
    for i, agent in enumerate(agents):
        best, best_row, partner = math.inf, None, None
        for j in range(n):
            both = active[:, i] & active[:, j]
            if j == i or not both.any():
                continue
            d = np.where(both, np.linalg.norm(positions[:, i] - positions[:, j], axis=-1),
                         np.inf)
            r = int(np.argmin(d))
            if d[r] < best:
                best, best_row, partner = float(d[r]), r, agents[j]
        end = rows - 1 if best_row is None else best_row
        end = min(end, int(first_contact[i]))
        saw = any(d.get("target") == partner and (d.get("estimated_level") or 0) >= 1
                  and (d.get("level") or 0) >= 2 and d["level"] % 2 == 0
                  and int(d["step"]) <= end
                  for d in record.decisions.get(agent, ()))
        window = active[:, i] & (np.arange(rows) <= end)
        window[0] = True
        line = goals[i] - starts[i]
        length = float(np.linalg.norm(line))
        rel = positions[window, i] - starts[i]
        if length > 1e-9:
            u = line / length
            offset = u[0] * rel[:, 1] - u[1] * rel[:, 0]  # > 0: left of the start-goal line
        else:
            offset = np.zeros(len(rel))
        k = int(np.argmax(np.abs(offset)))
        deviation = float(abs(offset[k]))
        speed = np.linalg.norm(velocities[window, i], axis=-1)
        ratio = float(speed.min() / speeds[i]) if speeds[i] > 0 else math.nan
        if deviation > lateral:
            maneuver = "swerve_left" if offset[k] > 0 else "swerve_right"
        elif ratio < 1.0 - speed_drop:
            maneuver = "slow"
        else:
            maneuver = "straight"
        out[agent] = {
            "yielded": maneuver != "straight",
            "maneuver": maneuver,
            "max_lateral_deviation": round(deviation, 4),
            "min_speed_ratio": round(ratio, 4),
            "closest_approach": None if best_row is None else {
                "distance": round(best, 4), "time": round(best_row * float(record.dt), 3),
                "partner": partner},
            "collided": bool(first_contact[i] < rows),
            "reached_goal": record.goal_steps.get(agent) is not None,
            "saw_partner_respond": bool(saw),
        }
    return out


def compact_record(record, stride: int = RECORD_STRIDE) -> dict[str, Any]:
    """What plots need from an episode, in a few kB: rows every ``stride`` steps and the last.

    Decisions keep their scalar fields (level, target, estimated level, primitive, ...), one
    entry per change; each walker's first predicted path of each target it reasoned about is
    kept whole, as the paper's figures draw it.
    """
    positions = np.asarray(record.positions, dtype=float)
    rows = list(range(0, positions.shape[0], stride))
    if rows[-1] != positions.shape[0] - 1:
        rows.append(positions.shape[0] - 1)
    index = {a: i for i, a in enumerate(record.agents)}
    collisions = []
    for step, a, b in record.collisions:
        mid = (positions[step + 1, index[a]] + positions[step + 1, index[b]]) / 2
        collisions.append([int(step), a, b, round(float(mid[0]), 3), round(float(mid[1]), 3)])
    decisions: dict[str, list[dict[str, Any]]] = {}
    predicted: list[dict[str, Any]] = []
    for agent, items in record.decisions.items():
        kept, last, seen = [], None, set()
        for d in items:
            small = {k: v for k, v in d.items() if _small(v)}
            key = {k: v for k, v in small.items() if k != "step"}
            if key != last:
                kept.append(_json_clean(small))
                last = key
            path, target = d.get("predicted_path"), d.get("target")
            if path is not None and target in index and target not in seen:
                arr = np.asarray(path, dtype=float)
                if arr.ndim == 2 and arr.shape[1] >= 2 and len(arr):
                    seen.add(target)
                    predicted.append({"agent": agent, "target": target, "step": d.get("step"),
                                      "path": np.round(arr[:, :2], 3).tolist()})
        decisions[agent] = kept
    return {
        "stride": stride,
        "rows": rows,
        "dt": float(record.dt),
        "agents": list(record.agents),
        "policy_names": dict(record.policy_names),
        "positions": _json_clean(np.round(positions[rows], 3)),
        "active": np.asarray(record.active, dtype=bool)[rows].astype(int).tolist(),
        "starts": _json_clean(np.round(np.asarray(record.starts, float), 3)),
        "goals": _json_clean(np.round(np.asarray(record.goals, float), 3)),
        "goal_radius": float(record.goal_radius),
        "collisions": collisions,
        "goal_steps": dict(record.goal_steps),
        "truncated": bool(record.truncated),
        "decisions": decisions,
        "predicted": predicted,
    }


def _small(value) -> bool:
    if value is None or isinstance(value, (str, bool, int, float, np.integer, np.floating)):
        return True
    if isinstance(value, (list, tuple)) and len(value) <= 4:
        return all(isinstance(v, (int, float, np.integer, np.floating)) for v in value)
    return False


# -- backends: where episodes run ---------------------------------------------------------------

Job = tuple[int, dict[str, Any], int]  # (run number, RunSpec.to_dict(), episode index)
Outcome = tuple[Job, dict[str, Any] | None, str | None]  # (job, line, why it was lost)


def _serial(jobs: Sequence[Job]) -> Iterator[Outcome]:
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
        ctx.set_forkserver_preload(["benchmarks.harness", "recursive_crowd_env",
                                    "policies.registry", "policies.rollout"])
    return ctx


def _processes(jobs: Sequence[Job], workers: int) -> Iterator[Outcome]:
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


def _ray(jobs: Sequence[Job], workers: int | None, address: str | None) -> Iterator[Outcome]:
    import ray

    root = str(Path(__file__).resolve().parents[1])
    threads = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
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
                    yield job, None, f"the Ray task failed ({_one_line(exc)[:300]})"
    finally:
        for ref in running:
            ray.cancel(ref, force=True)
        ray.shutdown()


# -- run directories ----------------------------------------------------------------------------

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


def write_json(path: Path, data: Any) -> None:
    tmp = Path(path).with_suffix(Path(path).suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def run_config(spec: RunSpec, entries: Sequence[str], provenance: dict[str, Any],
               command: str = "run") -> dict[str, Any]:
    """``config.json`` of one run: the spec plus where and with what it was made."""
    from recursive_crowd_env import parallel_env

    agents = list(parallel_env(**spec.env_kwargs()).possible_agents)
    uses_reference = any(e.startswith(REFERENCE_PREFIXES) for e in entries)
    return {
        "command": command,
        **spec.to_dict(),
        "agents": dict(zip(agents, entries, strict=True)),
        "env_kwargs": spec.env_kwargs(),
        "episode_seeds": "int(numpy.random.SeedSequence(seed, spawn_key=(index,))"
                         ".generate_state(1)[0])",
        "yield_definition": YIELD_DEFINITION,
        **provenance,
        "primitive_library": primitive_library_info() if uses_reference else None,
    }


def provenance(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Versions, git commit and command line, for ``config.json``."""
    import platform
    import subprocess
    from importlib.metadata import version

    try:
        project = version("recursive-crowd")
    except Exception:
        import recursive_crowd_env
        project = recursive_crowd_env.__version__
    root = Path(__file__).resolve().parents[1]
    commit = dirty = None
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
        if commit:
            status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                    cwd=root, capture_output=True, text=True, timeout=10)
            dirty = bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    versions = {"python": platform.python_version(), "numpy": np.__version__}
    for module in ("pymunk", "pettingzoo", "hmmlearn"):
        try:
            versions[module] = version(module)
        except Exception:
            versions[module] = None
    return {"argv": list(sys.argv if argv is None else argv), "version": project,
            "git_commit": commit, "git_dirty": dirty, "versions": versions,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def primitive_library_info() -> dict[str, Any]:
    try:
        from policies.primitives import load_default_library

        library = load_default_library()
        return {"checksum": getattr(library, "checksum", None),
                "size": _safe_len(library)}
    except Exception as exc:  # the library is optional for runs of baselines only
        return {"checksum": None, "note": f"library not loaded: {_one_line(exc)[:200]}"}


def _safe_len(obj) -> int | None:
    try:
        return len(obj)
    except TypeError:
        return None


# -- summaries ----------------------------------------------------------------------------------

def _bootstrap(values: Sequence[float], seed: int, n_boot: int = N_BOOT) -> dict[str, Any] | None:
    return bootstrap_summary(values, seed, n_boot)


def summarize(spec: RunSpec, episodes: dict[int, dict[str, Any]],
              entries: Sequence[str]) -> dict[str, Any]:
    """``summary.json`` of a run from its finished episodes (sorted by index)."""
    ordered = [episodes[i] for i in sorted(episodes)]
    agg = aggregate([ep.get("metrics") or {"error": 1.0} for ep in ordered], seed=spec.seed,
                    n_boot=N_BOOT)
    metrics = {name: agg.get(name) for name in SUMMARY_METRICS}
    agents = [a for ep in ordered for a in (ep.get("agents") or {})]
    agents = list(dict.fromkeys(agents)) or [f"walker_{i}" for i in range(len(entries))]
    per_agent: dict[str, Any] = {}
    for k, agent in enumerate(agents):
        rows = [ep["agents"][agent] for ep in ordered if agent in (ep.get("agents") or {})]
        counts = Counter(r["maneuver"] for r in rows)
        per_agent[agent] = {
            "policy": entries[k] if k < len(entries) else None,
            "yielded": _bootstrap([float(r["yielded"]) for r in rows], spec.seed),
            "maneuvers": {m: counts.get(m, 0) for m in
                          ("straight", "swerve_left", "swerve_right", "slow")},
            "collided": _bootstrap([float(r["collided"]) for r in rows], spec.seed),
            "reached_goal": _bootstrap([float(r["reached_goal"]) for r in rows], spec.seed),
        }
    patterns = Counter(_pattern(ep) for ep in ordered if ep.get("agents"))
    sequences = [ep for ep in ordered if ep.get("agents") and _paper_sequence(ep)]
    outcomes = Counter((_pattern(ep), bool((ep.get("metrics") or {}).get("collision")))
                       for ep in ordered if ep.get("agents"))
    errors = [{"index": ep["index"], "seed": ep["seed"],
               "message": _last_line(ep["error"])} for ep in ordered if ep.get("error")]
    missing = [i for i in range(spec.episodes) if i not in episodes]
    return {
        "scenario": spec.scenario,
        "scenario_args": dict(spec.scenario_args),
        "policies": spec.policies,
        "label": spec.label,
        "agents": dict(zip(agents, entries, strict=False)),
        "episodes": len(ordered),
        "episodes_planned": int(spec.episodes),
        "missing": missing,
        "seed": int(spec.seed),
        "max_cycles": spec.max_cycles,
        "metrics": metrics,
        "per_policy": agg.get("per_policy", {}),
        "per_agent": per_agent,
        "yield_patterns": dict(sorted(patterns.items())),
        "yield_pattern_collisions": {
            p: {"episodes": patterns[p], "collisions": outcomes.get((p, True), 0)}
            for p in sorted(patterns)},
        "paper_sequence": {
            "episodes": len(sequences),
            "collisions": sum(bool((ep.get("metrics") or {}).get("collision"))
                              for ep in sequences)},
        "level_confusion": agg.get("level_confusion"),
        "errors": errors,
    }


def _pattern(ep: dict[str, Any]) -> str:
    """Who yielded in an episode: ``walker_0+walker_1``, ``walker_1``, or ``none``."""
    yielders = [a for a, row in ep["agents"].items() if row.get("yielded")]
    return "+".join(yielders) if yielders else "none"


def _paper_sequence(ep: dict[str, Any]) -> bool:
    """Whether some walker yielded and the walker it came closest to, seeing it respond, kept
    straight (see :data:`SEQUENCE_DEFINITION`)."""
    rows = ep["agents"]
    for agent, row in rows.items():
        partner = (row.get("closest_approach") or {}).get("partner")
        other = rows.get(partner)
        if row.get("yielded") and other is not None and not other.get("yielded") \
                and other.get("saw_partner_respond") \
                and (other.get("closest_approach") or {}).get("partner") == agent:
            return True
    return False


def _last_line(text: str | None) -> str:
    lines = [ln for ln in (text or "").strip().splitlines() if ln.strip()]
    return lines[-1].strip() if lines else ""


def timing(episodes: dict[int, dict[str, Any]], elapsed: float,
           extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """``timing.json``: the wall-clock side of a run, kept out of ``summary.json``."""
    ordered = [episodes[i] for i in sorted(episodes)]
    walls = np.asarray([ep.get("wall_s") or 0.0 for ep in ordered], dtype=float)
    agg = aggregate([ep.get("metrics") or {} for ep in ordered], n_boot=1)
    return {
        "session_wall_s": round(elapsed, 3),
        "episode_wall_s": {"mean": float(walls.mean()) if walls.size else None,
                           "max": float(walls.max()) if walls.size else None,
                           "total": float(walls.sum())},
        "steps": int(sum(ep.get("steps") or 0 for ep in ordered)),
        "decision_latency_ms": agg.get("decision_latency_ms", {}),
        **(extra or {}),
    }


def summary_markdown(summary: dict[str, Any]) -> str:
    """``summary.md``: the run's tables, with what every number means."""
    title = summary.get("label") or f"{summary['scenario']} - {summary['policies']}"
    args = summary.get("scenario_args") or {}
    lines = [f"# {title}", "",
             f"Scenario `{summary['scenario']}`" + (f" with `{json.dumps(args)}`" if args else "")
             + f", policies `{summary['policies']}`, {summary['episodes']} episodes"
             + (f" of {summary['episodes_planned']}" if summary["missing"] else "")
             + f", seed {summary['seed']}.", ""]
    lines += [format_table([(summary["policies"], summary["metrics"])], TABLE_METRICS), ""]
    lines += ["## Per walker", "", "| walker | policy | yielded | straight / left / right / "
              "slow | collided | reached goal |", "|---|---|---|---|---|---|"]
    for agent, row in summary["per_agent"].items():
        m = row["maneuvers"]
        lines.append(f"| {agent} | `{row['policy']}` | {_fmt(row['yielded'])} | "
                     f"{m['straight']} / {m['swerve_left']} / {m['swerve_right']} / "
                     f"{m['slow']} | {_fmt(row['collided'])} | {_fmt(row['reached_goal'])} |")
    lines += ["", "## Who yielded", "", "| yielded | episodes | of which collided |",
              "|---|---|---|"]
    for pattern, row in summary["yield_pattern_collisions"].items():
        lines.append(f"| {pattern} | {row['episodes']} | {row['collisions']} |")
    sequence = summary.get("paper_sequence")
    if sequence is not None:
        lines += ["", f"The paper's sequence (one yields; the other, seeing it, keeps straight):"
                      f" {sequence['episodes']} episodes, of which {sequence['collisions']} "
                      "collided."]
    if len(summary["per_policy"]) > 1:
        lines += ["", "## Per policy", "",
                  format_table([(name, row) for name, row in summary["per_policy"].items()],
                               ("success", "collisions_per_agent")), ""]
    if summary.get("level_confusion"):
        conf = summary["level_confusion"]
        lines += ["", "## Level estimates (rows: true level, columns: estimated)", "",
                  "| | " + " | ".join(str(x) for x in conf["labels"]) + " |",
                  "|---|" + "---|" * len(conf["labels"])]
        for label, row in zip(conf["labels"], conf["matrix"], strict=True):
            lines.append(f"| {label} | " + " | ".join(str(x) for x in row) + " |")
    if summary["errors"]:
        lines += ["", "## Errors", ""]
        lines += [f"- episode {e['index']} (seed {e['seed']}): {e['message']}"
                  for e in summary["errors"]]
    if summary["missing"]:
        lines += ["", f"Missing episodes (resume the run to play them): {summary['missing']}"]
    lines += ["", "## Definitions", "", f"- **yielded**: {YIELD_DEFINITION}"]
    lines += [f"- **{name}**: {METRIC_DEFINITIONS[name]}" for name in SUMMARY_METRICS
              if name in METRIC_DEFINITIONS]
    lines += ["", "Cells read mean [95 % bootstrap interval over episodes].", ""]
    return "\n".join(lines)


def _fmt(stat: dict[str, Any] | None) -> str:
    if not stat:
        return "-"
    lo, hi = stat["ci95"]
    return f"{stat['mean']:.2f} [{lo:.2f}, {hi:.2f}]"


# -- executing runs -----------------------------------------------------------------------------

@dataclass
class RunState:
    spec: RunSpec
    directory: Path
    entries: list[str]
    episodes: dict[int, dict[str, Any]] = field(default_factory=dict)
    lost: dict[int, str] = field(default_factory=dict)
    summary: dict[str, Any] | None = None


def check_fresh(directory: Path) -> None:
    """Refuse to start a new run where one already is."""
    directory = Path(directory)
    if (directory / "config.json").exists() or (directory / "episodes.jsonl").exists():
        raise BenchmarkError(f"{directory} already holds a run; finish it with --resume "
                             f"{directory} or choose another --out")


def prepare(spec: RunSpec, directory: Path, entries: list[str],
            config: dict[str, Any] | None = None, resume: bool = False) -> RunState:
    """Create (or, with ``resume``, reopen) a run directory; nothing is played yet.

    On resume, finished episodes are read back (a truncated last line is dropped from the
    file) and only the missing ones will be played.
    """
    directory = Path(directory)
    path = directory / "episodes.jsonl"
    directory.mkdir(parents=True, exist_ok=True)
    if config is not None:
        write_json(directory / "config.json", config)
    if not resume:
        path.write_text("")
        return RunState(spec, directory, list(entries), {})
    episodes = load_episodes(path, repair=True)
    for ep in episodes.values():
        if ep.get("seed") != episode_seed(spec.seed, ep["index"]):
            raise BenchmarkError(f"{path}: episode {ep['index']} has seed {ep.get('seed')}, "
                                 "not the one config.json gives; the file belongs to another "
                                 "run")
    # A run resumed with fewer --episodes keeps its extra lines on disk but not in the summary.
    episodes = {i: ep for i, ep in episodes.items() if i < spec.episodes}
    return RunState(spec, directory, list(entries), episodes)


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

    jobs: list[Job] = []
    for k, state in enumerate(states):
        spec = state.spec.to_dict()
        jobs += [(k, spec, i) for i in range(state.spec.episodes) if i not in state.episodes]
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
        outcomes = _ray(jobs, workers, address)
    elif workers <= 1 or len(jobs) <= 1:
        outcomes = _serial(jobs)
    else:
        outcomes = _processes(jobs, workers)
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
