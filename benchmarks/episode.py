"""One episode of a run, as a worker plays it: policies checked, metrics, a compact record.

:func:`play_episode` builds its own environment and policies from plain data, so any process
(local, forked, spawned or a Ray task) can call it and return one JSON line.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
import traceback
from collections.abc import Sequence
from typing import Any

import numpy as np

from .explanations import explanation_problem
from .metrics import episode_metrics
from .runspec import CheckedRun, episode_seed
from .yielding import yield_analysis

RECORD_STRIDE = 10  # compact records keep every 10th row: 0.1 s at 100 Hz
LATENCY_SAMPLE = 200


class _CheckedPolicy:
    """Names a policy by its SPEC entry and turns whatever the policy does wrong into an
    exception raised where ``run_episode(catch_errors=True)`` keeps the record of the episode so
    far: an action the environment would reject, an explanation the benchmark cannot read
    (:func:`~benchmarks.explanations.explanation_problem`), a ``sys.exit``.

    The entry (``level:2``, not the class's own name) is what tables group by.
    """

    def __init__(self, policy, entry: str):
        self._policy = policy
        self.name = entry
        self._readable = None  # the latest explanation that passed the check

    @property
    def explanation(self):
        with _exits_as_errors(self.name, "explanation"):
            explanation = getattr(self._policy, "explanation", None)
        # Policies republish the same object until they decide again: check each one once.
        if explanation is not None and explanation is not self._readable:
            problem = explanation_problem(explanation)
            if problem is not None:
                raise ValueError(f"policy {self.name!r} published an explanation the benchmark "
                                 f"cannot read: {problem}")
            self._readable = explanation
        return explanation

    def reset(self, seed: int | None = None) -> None:
        self._readable = None
        with _exits_as_errors(self.name, "reset"):
            self._policy.reset(seed)

    def act(self, observation, info):
        with _exits_as_errors(self.name, "act"):
            action = self._policy.act(observation, info)
        try:
            arr = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"policy {self.name!r} returned a non-numeric action "
                             f"{action!r}") from None
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"policy {self.name!r} returned {arr.tolist()!r}; expected 3 "
                             "finite numbers (forward m/s, lateral m/s, yaw rate rad/s)")
        # float32 as the action space says; a finite action beyond float32's range would
        # become infinite there, and the environment clips it to its bounds anyway.
        return np.clip(arr, -FLOAT32_MAX, FLOAT32_MAX).astype(np.float32)


FLOAT32_MAX = float(np.finfo(np.float32).max)


@contextlib.contextmanager
def _exits_as_errors(name: str, where: str):
    """``sys.exit`` in a policy ends its episode, not the process that plays it."""
    try:
        yield
    except SystemExit as exc:
        raise RuntimeError(f"policy {name!r} called sys.exit({exc.code!r}) in {where}") from None


def play_episode(job: dict[str, Any], index: int) -> dict[str, Any]:
    """Play episode ``index`` of a run (a :meth:`CheckedRun.to_job`): one JSON line.

    An exception in a policy (or anywhere in the episode) is returned as the episode's
    ``error`` traceback.
    """
    from policies.registry import make_policy
    from policies.rollout import run_episode
    from recursive_crowd_env import parallel_env

    checked = CheckedRun.from_job(job)
    run = checked.spec
    seed = episode_seed(run.seed, index)
    started = time.perf_counter()
    out: dict[str, Any] = {"index": int(index), "seed": seed}
    try:
        env = parallel_env(**run.env_kwargs())
        policies = {a: _CheckedPolicy(make_policy(e), e)
                    for a, e in zip(env.possible_agents, checked.entries, strict=True)}
        record = run_episode(env, policies, seed=seed, scenario_name=run.scenario,
                             catch_errors=True)
        env.close()
    except (Exception, SystemExit):
        out.update(error=traceback.format_exc(), metrics={"error": 1.0}, agents={},
                   record=None, steps=0, wall_s=round(time.perf_counter() - started, 4))
        return out
    try:
        metrics = json_clean(episode_metrics(record))
        metrics["latency_ms"] = {k: _latency_sample(v)
                                 for k, v in metrics.get("latency_ms", {}).items()}
        out.update(error=record.error, metrics=metrics,
                   agents=json_clean(yield_analysis(record)), record=compact_record(record),
                   steps=record.steps, wall_s=round(time.perf_counter() - started, 4))
        json.dumps(out, allow_nan=False)  # what the run will write must be writable
    except Exception:
        # Something the checks above did not foresee: the episode's error, not the run's.
        error = "".join(filter(None, [record.error, traceback.format_exc()]))
        out.update(error=error, metrics={"error": 1.0}, agents={}, record=None,
                   steps=record.steps, wall_s=round(time.perf_counter() - started, 4))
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


def json_clean(value):
    """``value`` with numpy types as Python ones and non-finite floats as None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {str(k): json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_clean(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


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
    partner_view: dict[str, Any] | None = None
    for agent, items in record.decisions.items():
        kept, last, seen = [], None, set()
        for d in items:
            view = _partner_view(agent, d, index)
            if view is not None and (partner_view is None or
                                     len(view["partners"]) > len(partner_view["partners"])):
                partner_view = view
            small = {k: v for k, v in d.items() if _small(v)}
            key = {k: v for k, v in small.items() if k != "step"}
            if key != last:
                kept.append(json_clean(small))
                last = key
            path, target = d.get("predicted_path"), d.get("target")
            if path is not None and target in index and target not in seen:
                arr = np.asarray(path, dtype=float)
                if arr.ndim == 2 and arr.shape[1] >= 2 and len(arr):
                    seen.add(target)
                    predicted.append({"agent": agent, "target": target, "step": d.get("step"),
                                      "path": np.round(arr[:, :2], 3).tolist()})
        decisions[agent] = kept
    out = {
        "stride": stride,
        "rows": rows,
        "dt": float(record.dt),
        "agents": list(record.agents),
        "policy_names": dict(record.policy_names),
        "positions": json_clean(np.round(positions[rows], 3)),
        "active": np.asarray(record.active, dtype=bool)[rows].astype(int).tolist(),
        "starts": json_clean(np.round(np.asarray(record.starts, float), 3)),
        "goals": json_clean(np.round(np.asarray(record.goals, float), 3)),
        "goal_radius": float(record.goal_radius),
        "collisions": collisions,
        "goal_steps": dict(record.goal_steps),
        "truncated": bool(record.truncated),
        "decisions": decisions,
        "predicted": predicted,
        "partner_view": partner_view,
    }
    if record.obstacles or record.doors:
        out["obstacles"] = record.obstacles
        out["doors"] = record.doors
        out["obstacle_contacts"] = [
            [int(step), a, *np.round(positions[step + 1, index[a]], 3).tolist()]
            for step, a in record.obstacle_contacts]
    return out


def _partner_view(agent: str, decision: dict[str, Any],
                  index: dict[str, int]) -> dict[str, Any] | None:
    """The partners a decision weighed (``attention="all"`` explanations list them), with
    their predicted levels and paths; None if it lists none readable. A policy's
    ``partners`` field is free-form, so entries that are not a known walker with a finite
    path are left out rather than trusted."""
    partners = decision.get("partners")
    if not isinstance(partners, (list, tuple)) or not partners:
        return None
    kept = []
    for p in partners:
        if not isinstance(p, dict) or p.get("name") not in index:
            continue
        try:
            path = np.asarray(p.get("path"), dtype=float)
        except (TypeError, ValueError, OverflowError):
            continue
        if path.ndim != 2 or path.shape[1] < 2 or not len(path) or \
                not np.all(np.isfinite(path)):
            continue
        level = p.get("level")
        kept.append({"name": p["name"], "level": level if isinstance(level, int) else None,
                     "path": np.round(path[:, :2], 3).tolist()})
    if not kept:
        return None
    return {"agent": agent, "step": decision.get("step"), "partners": kept}


def _small(value) -> bool:
    if value is None or isinstance(value, (str, bool, int, float, np.integer, np.floating)):
        return True
    if isinstance(value, (list, tuple)) and len(value) <= 4:
        return all(isinstance(v, (int, float, np.integer, np.floating)) for v in value)
    return False
