"""Benchmark metrics on hand-built episodes whose answers are worked out by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from benchmarks import metrics
from benchmarks.intervals import wilson_interval
from benchmarks.metrics import (
    METRIC_DEFINITIONS,
    SCALAR_METRICS,
    aggregate,
    episode_metrics,
    interval_kind,
)
from benchmarks.tables import format_table
from policies.rollout import EpisodeRecord


def make_record(positions, active=None, *, agents=None, goals=None, starts=None, dt=0.1,
                goal_radius=0.0, collisions=(), goal_steps=None, truncated=False,
                decisions=None, latencies=None, policy_names=None, error=None):
    positions = np.asarray(positions, dtype=float)
    rows, n, _ = positions.shape
    agents = agents or [f"w{i}" for i in range(n)]
    active = np.ones((rows, n), bool) if active is None else np.asarray(active, bool)
    return EpisodeRecord(
        scenario="hand", seed=0, agents=agents, dt=dt,
        policy_names=policy_names or {a: "level0" for a in agents},
        positions=positions, headings=np.zeros((rows, n)), velocities=np.zeros((rows, n, 2)),
        active=active, actions=np.zeros((rows - 1, n, 3)),
        starts=positions[0].copy() if starts is None else np.asarray(starts, float),
        goals=positions[-1].copy() if goals is None else np.asarray(goals, float),
        preferred_speeds=np.ones(n), goal_radius=goal_radius,
        collisions=list(collisions),
        goal_steps=goal_steps or {a: None for a in agents},
        truncated=truncated, decisions=decisions or {a: [] for a in agents},
        latencies_ms=latencies or {a: [] for a in agents}, error=error,
    )


def walk(*tracks):
    """(T+1, N, 2) positions from one list of (x, y) per walker."""
    return np.stack([np.asarray(t, float) for t in tracks], axis=1)


def test_two_walkers_colliding():
    # Head-on along y = 0; centre distances per row 2, 1.5, 1.0, 0.5, 0.4.
    a = [(0, 0), (0.25, 0), (0.5, 0), (0.75, 0), (0.8, 0)]
    b = [(2, 0), (1.75, 0), (1.5, 0), (1.25, 0), (1.2, 0)]
    rec = make_record(walk(a, b), agents=["a", "b"], goals=[(4, 0), (-2, 0)],
                      collisions=[(3, "a", "b")], truncated=True)
    m = episode_metrics(rec)
    assert m["collision"] == 1.0
    assert m["collisions_per_agent"] == 0.5
    assert m["success"] == 0.0
    assert m["timeout"] == 1.0
    assert math.isnan(m["time_to_goal"]) and math.isnan(m["path_length_ratio"])
    assert m["min_distance"] == pytest.approx(0.4)
    # Gaps after steps 1..4: 1.0, 0.5, 0.0, -0.1 -> under 0.2 m at the last two of four steps.
    assert m["personal_space_intrusion"] == pytest.approx(0.5)
    assert m["per_policy"] == {"level0": {"success": 0.0, "collisions_per_agent": 0.5,
                                          "n_agents": 2}}
    assert m["error"] == 0.0


def passing_record():
    # Opposite directions on lanes 0.6 m apart; both arrive at step 4 (row 4, inactive there).
    a = [(0, 0), (0.5, 0), (1, 0), (1.5, 0), (2, 0)]
    b = [(2, 0.6), (1.5, 0.6), (1, 0.6), (0.5, 0.6), (0, 0.6)]
    active = np.ones((5, 2), bool)
    active[4] = False
    return make_record(walk(a, b), active, agents=["a", "b"], goal_steps={"a": 4, "b": 4})


def test_passing_at_0_6_m_counts_intrusion_not_collision():
    m = episode_metrics(passing_record())
    assert m["collision"] == 0.0 and m["collisions_per_agent"] == 0.0
    assert m["success"] == 1.0 and m["timeout"] == 0.0
    assert m["time_to_goal"] == pytest.approx(0.4)
    assert m["path_length_ratio"] == pytest.approx(1.0)
    assert m["min_distance"] == pytest.approx(0.6)
    # Gap 0.6 - 0.5 = 0.1 m < 0.2 m at step 2 only (rows 1, 3 are 1.17 m apart, row 4 inactive).
    assert m["personal_space_intrusion"] == pytest.approx(0.25)
    assert episode_metrics(passing_record(), intrusion_gap=0.05)["personal_space_intrusion"] == 0


def one_home_one_walking(**kw):
    a = [(0, 0), (1, 0), (2, 0), (2, 0), (2, 0)]
    b = [(0, 5), (1, 5), (2, 5), (3, 5), (4, 5)]
    active = np.ones((5, 2), bool)
    active[2:, 0] = False
    return make_record(walk(a, b), active, agents=["a", "b"], goals=[(2, 0), (10, 5)],
                       goal_steps={"a": 2, "b": None}, **kw)


def test_one_reaches_goal_in_truncated_episode():
    m = episode_metrics(one_home_one_walking(truncated=True))
    assert m["success"] == 0.5
    assert m["timeout"] == 0.5
    assert m["time_to_goal"] == pytest.approx(0.2)
    assert m["path_length_ratio"] == pytest.approx(1.0)
    # Only rows 0 and 1 have both walkers active; they are 5 m apart there.
    assert m["min_distance"] == pytest.approx(5.0)
    assert m["personal_space_intrusion"] == 0.0


def test_step_limit_counts_as_timeout_but_an_error_does_not():
    assert episode_metrics(one_home_one_walking(truncated=False))["timeout"] == 0.5
    m = episode_metrics(one_home_one_walking(error="Traceback ..."))
    assert m["timeout"] == 0.0 and m["error"] == 1.0 and m["success"] == 0.5


def test_walkers_the_environment_truncates_count_as_timed_out():
    # The environment removes every walker when it truncates, so the record's last row has
    # none active; the walkers still on their way are what the metric must count.
    import recursive_crowd_env
    from policies.registry import make_policy
    from policies.rollout import run_episode

    env = recursive_crowd_env.parallel_env(scenario="head_on", max_cycles=50)
    record = run_episode(env, {a: make_policy("straight") for a in env.possible_agents}, seed=0)
    assert record.truncated and not record.active[-1].any()
    m = episode_metrics(record)
    assert m["timeout"] == 1.0 and m["success"] == 0.0


def test_detour_path_length_ratio():
    # Out and back over (2, 1.5): four legs of 1.25 m = 5 m for a 4 m straight line.
    a = [(0, 0), (1, 0.75), (2, 1.5), (3, 0.75), (4, 0)]
    active = np.ones((5, 1), bool)
    active[4] = False
    rec = make_record(walk(a), active, goal_steps={"w0": 4})
    m = episode_metrics(rec)
    assert m["path_length_ratio"] == pytest.approx(1.25)
    assert m["time_to_goal"] == pytest.approx(0.4)
    assert math.isnan(m["min_distance"]) and math.isnan(m["personal_space_intrusion"])


def test_path_ratio_is_one_for_a_straight_walk_into_the_goal_region():
    # Goal (4, 0) with radius 0.5 is reached at x = 3.5 after walking 3.5 m.
    a = [(0, 0), (1, 0), (2, 0), (3, 0), (3.5, 0)]
    b = [(0, 9), (1, 9), (2, 9), (3, 9), (4, 9)]
    active = np.ones((5, 2), bool)
    active[4, 0] = False
    rec = make_record(walk(a, b), active, goals=[(4, 0), (20, 9)], goal_radius=0.5,
                      goal_steps={"w0": 4, "w1": None}, truncated=True)
    assert episode_metrics(rec)["path_length_ratio"] == pytest.approx(1.0)


def test_mixed_crowd_reports_per_policy():
    agents = ["r0"] + [f"o{i}" for i in range(1, 10)]
    positions = np.zeros((11, 10, 2))
    positions[:, :, 0] = np.arange(10) * 3.0
    names = {a: ("recursive" if a == "r0" else "orca") for a in agents}
    goal_steps = {a: (10 if a in ("r0", "o1") or int(a[1:]) >= 4 else None) for a in agents}
    rec = make_record(positions, agents=agents, policy_names=names, goal_steps=goal_steps,
                      collisions=[(5, "r0", "o1"), (7, "o2", "o3")], truncated=True)
    m = episode_metrics(rec)
    assert m["collisions_per_agent"] == pytest.approx(0.2)
    # r0 and o1 reached their goals but collided; o4..o9 succeeded.
    assert m["success"] == pytest.approx(0.6)
    assert m["per_policy"]["recursive"] == {"success": 0.0, "collisions_per_agent": 1.0,
                                            "n_agents": 1}
    orca = m["per_policy"]["orca"]
    assert orca["success"] == pytest.approx(6 / 9)
    assert orca["collisions_per_agent"] == pytest.approx(2 / 9)
    assert orca["n_agents"] == 9


def level_record():
    agents = ["e", "k", "s", "o"]
    decisions = {
        # Fixed level 1.
        "k": [{"step": 0, "level": 1, "target": None}],
        # Estimating walker: walks as level 0, responds at 1 at step 30, at 2 from step 80.
        "s": [
            {"step": 0, "level": 0, "target": None, "estimated_level": None},
            {"step": 30, "level": 1, "target": "e", "estimated_level": 0,
             "estimate_window": [0, 30]},
            {"step": 80, "level": 2, "target": "e", "estimated_level": 1,
             "estimate_window": [50, 80]},
        ],
        # ORCA publishes no level.
        "o": [{"step": 0, "target": None, "level": None}],
        "e": [
            {"step": 0, "level": 0, "target": None},
            {"step": 50, "level": 2, "target": "k", "estimated_level": 1,
             "estimate_window": [20, 50]},
            # Same estimate republished with a new maneuver: scored once.
            {"step": 60, "level": 2, "target": "k", "estimated_level": 1,
             "estimate_window": [20, 50], "maneuver": "straight"},
            {"step": 70, "level": 1, "target": "s", "estimated_level": 0,
             "estimate_window": [10, 40]},
            {"step": 75, "level": 1, "target": "s", "estimated_level": 0,
             "estimate_window": [0, 25]},
            {"step": 90, "level": 2, "target": "s", "estimated_level": 1,
             "estimate_window": [60, 80]},
            {"step": 95, "level": 1, "target": "o", "estimated_level": 0,
             "estimate_window": [60, 90]},
        ],
    }
    positions = np.zeros((101, 4, 2))
    positions[:, :, 0] = np.arange(4) * 10.0
    names = {"e": "recursive", "k": "level1", "s": "recursive", "o": "orca"}
    return make_record(positions, agents=agents, decisions=decisions, policy_names=names,
                       truncated=True)


def test_level_estimation_truth():
    m = episode_metrics(level_record())
    assert m["level_estimation"] == [
        (1, 1),  # e on fixed k
        (0, 0),  # e on s over [10, 40): s walked as level 0 for 20 steps, at level 1 for 10
        (0, 0),  # e on s over [0, 25): s still walked as level 0
        (1, 1),  # e on s over [60, 80): s switched to level 2 at step 80, after the window
        (0, 0),  # s on e over [0, 30): e was at level 0 until step 50
        (1, 2),  # s on e over [50, 80): e at level 2 for 20 steps, at level 1 from step 70
    ]
    assert m["level_estimation_unscored"] == 1.0  # e on ORCA


def test_level_over_a_window_ties_go_to_the_later_level():
    from benchmarks.metrics import _level_over
    timeline = ([0, 20, 40], [0, 1, 2])
    assert _level_over(timeline, 0, 40) == 1  # 20 steps each: the later
    assert _level_over(timeline, 10, 60) == 2  # 10 at 0, 20 at 1, 20 at 2
    assert _level_over(timeline, 0, 50) == 1  # 20 / 20 / 10
    assert _level_over(([30], [1]), 0, 30) is None  # nothing published before the window end
    assert _level_over(([30], [1]), 0, 40) == 1  # only the published part counts


def test_target_without_level_before_window_end_is_not_scored():
    rec = level_record()
    rec.decisions["k"] = [{"step": 100, "level": 1, "target": None}]
    m = episode_metrics(rec)
    assert len(m["level_estimation"]) == 5
    assert m["level_estimation_unscored"] == 2.0


def test_latency_grouped_by_policy():
    rec = level_record()
    rec.latencies_ms = {"e": [1.0, 2.0], "k": [0.5], "s": [3.0], "o": [0.1, 0.2]}
    m = episode_metrics(rec)
    assert m["latency_ms"] == {"recursive": [1.0, 2.0, 3.0], "level1": [0.5], "orca": [0.1, 0.2]}


def test_metrics_survive_record_json_round_trip():
    for rec in (level_record(), passing_record(), one_home_one_walking(truncated=True)):
        again = EpisodeRecord.from_json(rec.to_json())
        a, b = episode_metrics(rec), episode_metrics(again)
        assert a.keys() == b.keys()
        for key in a:
            if isinstance(a[key], float) and math.isnan(a[key]):
                assert math.isnan(b[key])
            elif key == "level_estimation":
                assert [tuple(p) for p in b[key]] == a[key]
            else:
                assert a[key] == b[key], key


@pytest.mark.parametrize("chunk", [7, 2_000_000])
def test_proximity_matches_a_loop_over_steps(monkeypatch, chunk):
    monkeypatch.setattr(metrics, "_CHUNK_ELEMENTS", chunk)
    rng = np.random.default_rng(3)
    rows, n = 201, 6
    positions = rng.uniform(0, 3, size=(rows, n, 2))
    active = rng.random((rows, n)) < 0.7
    m = episode_metrics(make_record(positions, active, truncated=True))
    best, intruded = math.inf, 0
    for t in range(rows):
        close = False
        for i in range(n):
            for j in range(i + 1, n):
                if active[t, i] and active[t, j]:
                    d = float(np.linalg.norm(positions[t, i] - positions[t, j]))
                    best = min(best, d)
                    close |= d - 0.5 < 0.2
        intruded += bool(close and t > 0)
    assert m["min_distance"] == pytest.approx(best)
    assert m["personal_space_intrusion"] == pytest.approx(intruded / (rows - 1))


def fake_episodes():
    return [
        {"collision": 1.0, "time_to_goal": 10.0, "min_distance": None,
         "level_estimation": [(1, 1), (0, 1)], "latency_ms": {"orca": [1.0, 2.0, 3.0]},
         "per_policy": {"orca": {"success": 0.5, "collisions_per_agent": 0.1, "n_agents": 9}}},
        {"collision": 0.0, "time_to_goal": math.nan, "min_distance": None,
         "level_estimation": [(0, 0)], "latency_ms": {"orca": [4.0], "rec": [10.0, 20.0]},
         "per_policy": {"orca": {"success": 1.0, "collisions_per_agent": 0.0, "n_agents": 9},
                        "rec": {"success": 1.0, "collisions_per_agent": 0.0, "n_agents": 1}}},
        {"collision": 1.0, "time_to_goal": 12.0, "min_distance": None,
         "level_estimation": [], "latency_ms": {},
         "per_policy": {"orca": {"success": 0.0, "collisions_per_agent": 0.2, "n_agents": 9}}},
        {"collision": 0.0, "time_to_goal": 14.0, "min_distance": None},
        {"collision": 1.0, "time_to_goal": 11.0, "min_distance": None},
    ]


def test_aggregate_means_ci_and_missing_values():
    agg = aggregate(fake_episodes(), seed=0, n_boot=2000)
    col = agg["collision"]
    assert col["mean"] == pytest.approx(0.6) and col["n"] == 5
    lo, hi = col["ci95"]
    assert 0.0 <= lo <= col["mean"] <= hi <= 1.0 and lo < hi
    # The NaN episode is ignored.
    assert agg["time_to_goal"]["mean"] == pytest.approx(11.75) and agg["time_to_goal"]["n"] == 4
    assert agg["time_to_goal"]["ci95"][0] <= 11.75 <= agg["time_to_goal"]["ci95"][1]
    assert agg["min_distance"] is None
    assert agg["success"] is None  # no episode carries it
    assert agg["n_episodes"] == 5


def test_bootstrap_is_seeded():
    episodes = [{"success": float(x)} for x in np.random.default_rng(1).random(30)]
    a = aggregate(episodes, seed=7)["success"]["ci95"]
    assert a == aggregate(episodes, seed=7)["success"]["ci95"]
    assert a != aggregate(episodes, seed=8)["success"]["ci95"]


def test_binary_metrics_get_wilson_intervals_and_the_others_the_bootstrap():
    episodes = [{"collision": float(x), "error": 0.0, "success": float(x), "timeout": 0.5}
                for x in np.random.default_rng(1).random(30) < 0.3]
    agg = aggregate(episodes, seed=7)
    k = sum(ep["collision"] for ep in episodes)
    assert agg["collision"]["ci95"] == list(wilson_interval(int(k), 30))
    assert aggregate(episodes, seed=8)["collision"] == agg["collision"]  # no resampling
    assert {m: agg[m]["interval"] for m in ("collision", "error", "success", "timeout")} == \
        {"collision": "wilson", "error": "wilson", "success": "bootstrap",
         "timeout": "bootstrap"}
    assert interval_kind("collision") == "wilson" and interval_kind("min_distance") == \
        "bootstrap"


def test_fifty_episodes_without_a_collision_are_not_certain():
    agg = aggregate([{"collision": 0.0}] * 50)
    assert agg["collision"]["mean"] == 0.0
    assert agg["collision"]["ci95"] == [0.0, pytest.approx(0.0713, abs=5e-4)]


def test_aggregate_level_estimation_latency_and_per_policy():
    agg = aggregate(fake_episodes())
    acc = agg["level_estimation_accuracy"]
    assert acc["mean"] == pytest.approx(2 / 3) and acc["n"] == 3 and acc["n_episodes"] == 2
    assert acc["ci95"][0] <= acc["mean"] <= acc["ci95"][1]
    conf = agg["level_confusion"]
    assert conf["labels"] == [0, 1]
    assert conf["matrix"] == [[1, 0], [1, 1]]  # rows true level, columns estimated
    lat = agg["decision_latency_ms"]
    assert lat["orca"] == {"median": 2.5, "p95": pytest.approx(3.85), "n": 4}
    assert lat["rec"]["median"] == 15.0 and lat["rec"]["n"] == 2
    orca = agg["per_policy"]["orca"]
    assert orca["success"]["mean"] == pytest.approx(0.5)
    assert orca["n_agents"] == 27 and orca["n_episodes"] == 3
    assert agg["per_policy"]["rec"]["collisions_per_agent"]["mean"] == 0.0


def test_no_estimating_policy_gives_none():
    agg = aggregate([episode_metrics(passing_record()), episode_metrics(passing_record())])
    assert agg["level_estimation_accuracy"] is None
    assert agg["level_confusion"] is None


def test_aggregate_of_real_episodes_is_json_serialisable():
    eps = [episode_metrics(r) for r in (level_record(), passing_record(),
                                        one_home_one_walking(truncated=True))]
    agg = aggregate(eps)
    text = json.dumps(agg, allow_nan=False)
    assert json.loads(text) == agg
    assert set(SCALAR_METRICS) <= set(agg)
    assert agg["success"]["mean"] == pytest.approx((0.0 + 1.0 + 0.5) / 3)
    # Per-episode dicts, once NaN is written as null, aggregate to the same summary.
    cleaned = json.loads(json.dumps(eps).replace("NaN", "null"))
    assert aggregate(cleaned) == agg


def test_every_summarised_metric_is_defined():
    for name in (*SCALAR_METRICS, "level_estimation_accuracy", "level_confusion",
                 "decision_latency_ms"):
        assert METRIC_DEFINITIONS[name].endswith(")."), name


def test_format_table():
    rows = [
        ("orca", {"success": {"mean": 0.6, "ci95": [0.2, 1.0]},
                  "time_to_goal": {"mean": 12.345, "ci95": [10.0, 14.5]},
                  "level_estimation_accuracy": None,
                  "decision_latency_ms": {"orca": {"median": 0.25, "p95": 0.5, "n": 3}}}),
        ("recursive", {"success": {"mean": 1.0, "ci95": [1.0, 1.0]},
                       "time_to_goal": None,
                       "level_estimation_accuracy": {"mean": 0.82, "ci95": [0.7, 0.9]}}),
    ]
    table = format_table(rows, ["success", "time_to_goal", "level_estimation_accuracy",
                                "decision_latency_ms/orca"])
    lines = table.splitlines()
    assert len(lines) == 4
    assert lines[0] == ("| | success | time_to_goal | level_estimation_accuracy "
                        "| decision_latency_ms/orca |")
    assert lines[1] == "|---|---|---|---|---|"
    assert lines[2] == "| orca | 0.60 [0.20, 1.00] | 12.3 [10.0, 14.5] | - | 0.25 (p95 0.50) |"
    assert lines[3] == "| recursive | 1.00 [1.00, 1.00] | - | 0.82 [0.70, 0.90] | - |"


def test_format_table_precision_follows_column_magnitude():
    rows = [("a", {"x": {"mean": 1100.4, "ci95": [900.0, 1300.0]},
                   "y": {"mean": 0.0123, "ci95": [0.0, 0.031]}})]
    assert format_table(rows, ["x", "y"]).splitlines()[2] == (
        "| a | 1100 [900, 1300] | 0.012 [0.000, 0.031] |")
