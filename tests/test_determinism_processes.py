"""Determinism across processes: the same episode played in this process, in a fresh worker
process (multiprocessing ``spawn``, so nothing is inherited but the arguments) and in a Ray
worker (a local Ray started as the benchmark's Ray backend starts it) gives the same
``EpisodeRecord``, for reference-policy SPECs.

The record's JSON is compared whole except ``latencies_ms``: those are wall-clock decision
times, which differ between any two runs, even in one process. Their count (one per decision)
must still agree. The comparison is exact: the JSON text, whose floats are the shortest repr
that round-trips, so equal text means bit-for-bit equal positions, headings, velocities,
actions, collisions, goal steps and decisions (predicted paths included).
"""

from __future__ import annotations

import json
import multiprocessing
import os
from pathlib import Path

import pytest

from policies.registry import make_policy, parse_spec
from policies.rollout import run_episode
from recursive_crowd_env import parallel_env

CASES = [
    # scenario, scenario_kwargs, SPEC, seed, max_cycles
    ("head_on", None, "level:2,level:1", 11, 400),
    ("six_agents", None, "estimating,estimating:bayes,level:1,orca,social_force,straight", 3,
     250),
]


def play(scenario, scenario_kwargs, spec, seed, max_cycles) -> str:
    """One episode from nothing but its description; returns ``EpisodeRecord.to_json()``."""
    env = parallel_env(scenario=scenario, scenario_kwargs=scenario_kwargs,
                       max_cycles=max_cycles)
    entries = parse_spec(spec, len(env.possible_agents))
    policies = {a: make_policy(e) for a, e in zip(env.possible_agents, entries, strict=True)}
    record = run_episode(env, policies, seed=seed, scenario_name=scenario)
    env.close()
    return record.to_json()


def _comparable(text: str) -> tuple[dict, dict]:
    data = json.loads(text)
    latencies = data.pop("latencies_ms")
    return data, {a: len(v) for a, v in latencies.items()}


def _canonical(record: dict) -> str:
    """The record as JSON text with sorted keys: equal text is equal bits (repr of floats)."""
    return json.dumps(record, sort_keys=True, separators=(",", ":"))


def _assert_identical(here: str, there: str, where: str) -> None:
    mine, my_counts = _comparable(here)
    theirs, their_counts = _comparable(there)
    assert mine["error"] is None
    assert len(mine["actions"]) > 50  # a real episode, not an early stop
    assert any(mine["decisions"].values()), "the reference agents decided nothing"
    assert sorted(mine) == sorted(theirs)
    for key in mine:
        assert mine[key] == theirs[key], f"{key} differs between this process and {where}"
    assert _canonical(mine) == _canonical(theirs), f"the records differ in bits ({where})"
    assert my_counts == their_counts


@pytest.fixture(scope="module")
def worker_results():
    """The worker plays every case while this process plays its own copies."""
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:
        pending = pool.starmap_async(play, CASES)
        results: list[str] = []

        def get(k: int) -> str:
            if not results:
                results.extend(pending.get(timeout=600))
            return results[k]

        yield get


@pytest.mark.parametrize("k", range(len(CASES)), ids=[c[2] for c in CASES])
def test_main_process_and_spawned_worker_give_identical_records(worker_results, k):
    _assert_identical(play(*CASES[k]), worker_results(k), "a spawned worker")


@pytest.fixture(scope="module")
def ray_results():
    """A local Ray (one CPU) plays every case while this process plays its own copies.

    Started as ``benchmarks.backends`` starts it for ``--backend ray`` without ``--address``:
    one BLAS thread and the project on the workers' PYTHONPATH; ``address="local"`` so that a
    cluster someone else started on the machine with ``ray start`` is never joined.
    """
    ray = pytest.importorskip("ray")
    root = str(Path(__file__).resolve().parents[1])
    env_vars = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH"))
                                              if p)}
    started = not ray.is_initialized()
    if started:
        ray.init(address="local", num_cpus=1, include_dashboard=False, log_to_driver=False,
                 logging_level="WARNING", runtime_env={"env_vars": env_vars})
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(play)
        refs = [remote.remote(*case) for case in CASES]
        results: list[str] = []

        def get(k: int) -> str:
            if not results:
                results.extend(ray.get(refs, timeout=600))
            return results[k]

        yield get
    finally:
        if started:
            ray.shutdown()


@pytest.mark.parametrize("k", range(len(CASES)), ids=[c[2] for c in CASES])
def test_main_process_and_ray_worker_give_identical_records(ray_results, k):
    _assert_identical(play(*CASES[k]), ray_results(k), "a Ray worker")
