"""The benchmark harness in-process: seeds, who yielded, records, summaries, the paper's plan."""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

from benchmarks import paper
from benchmarks.episode import compact_record
from benchmarks.paper_report import report as paper_report
from benchmarks.rundir import load_episodes, prepare
from benchmarks.runspec import BenchmarkError, CheckedRun, RunSpec, check_run, episode_seed
from benchmarks.summary import summarize, summary_markdown
from benchmarks.yielding import paper_sequence, yield_analysis
from policies.base import BasePolicy, goal_velocity
from policies.rollout import EpisodeRecord

# -- policies the subprocess tests load with ``module:callable`` ------------------------------


class _Exploding(BasePolicy):
    """Walks to its goal, but raises on its 20th step in episodes whose reset seed is odd."""

    name = "exploding"

    def reset(self, seed=None):
        super().reset(seed)
        self.odd = seed is not None and seed % 2 == 1
        self.calls = 0

    def act(self, observation, info):
        self.calls += 1
        if self.odd and self.calls == 20:
            raise RuntimeError("boom: the exploding test policy")
        return goal_velocity(info)


def exploding_policy():
    return _Exploding()


class _NaN(BasePolicy):
    name = "nan"

    def act(self, observation, info):
        return np.array([np.nan, 0.0, 0.0], dtype=np.float32)


def nan_policy():
    return _NaN()


class _Killer(BasePolicy):
    """Kills its own process on episode 1's first step: a worker that dies mid-episode."""

    name = "killer"

    def reset(self, seed=None):
        super().reset(seed)
        self.seed = seed

    def act(self, observation, info):
        if self.seed == _KILL_SEED:
            os.kill(os.getpid(), signal.SIGKILL)
        return goal_velocity(info)


# The reset seed of walker_0 in episode 1 of a run with seed 0 (run_episode derives it).
_KILL_SEED = int(np.random.SeedSequence(episode_seed(0, 1)).spawn(2)[0].generate_state(1)[0])


def killer_policy():
    return _Killer()


# -- hand-built records -----------------------------------------------------------------------

def make_record(tracks, *, dt=0.1, speeds=None, collisions=(), goal_steps=None, decisions=None,
                velocities=None, active=None, goals=None):
    positions = np.stack([np.asarray(t, float) for t in tracks], axis=1)
    rows, n, _ = positions.shape
    agents = [f"walker_{i}" for i in range(n)]
    if velocities is None:
        velocities = np.zeros_like(positions)
        velocities[1:] = np.diff(positions, axis=0) / dt
        velocities[0] = velocities[1]
    return EpisodeRecord(
        scenario="hand", seed=0, agents=agents, dt=dt, policy_names={a: "p" for a in agents},
        positions=positions, headings=np.zeros((rows, n)), velocities=np.asarray(velocities),
        active=np.ones((rows, n), bool) if active is None else np.asarray(active, bool),
        actions=np.zeros((rows - 1, n, 3)), starts=positions[0].copy(),
        goals=positions[-1].copy() if goals is None else np.asarray(goals, float),
        preferred_speeds=np.ones(n) if speeds is None
        else np.asarray(speeds, float), goal_radius=0.0, collisions=list(collisions),
        goal_steps=goal_steps or {a: None for a in agents},
        decisions=decisions or {a: [] for a in agents},
        latencies_ms={a: [] for a in agents})


def line(x0, x1, y=0.0, rows=11):
    return [(x, y) for x in np.linspace(x0, x1, rows)]


def test_episode_seed_is_the_spawned_child_whatever_the_episode_count():
    for n in (3, 10):
        children = np.random.SeedSequence(5).spawn(n)
        assert [episode_seed(5, i) for i in range(3)] == \
            [int(c.generate_state(1)[0]) for c in children[:3]]
    assert len({episode_seed(0, i) for i in range(100)}) == 100


def test_straight_walkers_keep_straight():
    rec = make_record([line(0, 1), line(2, 1.1)])
    out = yield_analysis(rec)
    assert out["walker_0"]["maneuver"] == "straight" and not out["walker_0"]["yielded"]
    assert out["walker_0"]["closest_approach"]["partner"] == "walker_1"


def test_swerve_sides_are_seen_by_the_walker():
    # walker_0 walks +x and bulges to +y (its left); walker_1 walks -x and bulges to +y,
    # which is its right.
    bump = 0.3 * np.sin(np.linspace(0, np.pi, 11))
    a = [(x, b) for x, b in zip(np.linspace(0, 2, 11), bump, strict=True)]
    b = [(x, b + 1.5) for x, b in zip(np.linspace(2, 0, 11), bump, strict=True)]
    out = yield_analysis(make_record([a, b]))
    assert out["walker_0"]["maneuver"] == "swerve_left"
    assert out["walker_1"]["maneuver"] == "swerve_right"
    assert out["walker_0"]["max_lateral_deviation"] == pytest.approx(0.3, abs=1e-6)


def test_small_deviation_is_not_a_yield_and_a_speed_drop_is():
    a = [(x, 0.1 * np.sin(x)) for x in np.linspace(0, 2, 11)]
    velocities = np.zeros((11, 2, 2))
    velocities[:, 0, 0] = 1.0
    velocities[:, 1, 0] = [-1.0] * 4 + [-0.5] * 3 + [-1.0] * 4
    rec = make_record([a, line(3, 1)], velocities=velocities)
    out = yield_analysis(rec)
    assert out["walker_0"]["maneuver"] == "straight"
    assert out["walker_1"]["maneuver"] == "slow"
    assert out["walker_1"]["min_speed_ratio"] == pytest.approx(0.5)


def test_only_what_happens_before_the_closest_approach_counts():
    # walker_0 steps aside after passing walker_1 (rows 6-10); the closest approach is row 5.
    goals = [(2.0, 0.0), (0.0, -1.0)]
    a = [(x, 0.0 if k <= 5 else 0.5) for k, x in enumerate(np.linspace(0, 2, 11))]
    b = [(x, -1.0) for x in np.linspace(2, 0, 11)]
    out = yield_analysis(make_record([a, b], goals=goals))
    assert out["walker_0"]["closest_approach"]["time"] == pytest.approx(0.5)
    assert out["walker_0"]["maneuver"] == "straight"
    # ... and nothing from the step of a first collision on (step 3 starts from row 3).
    a = [(x, 0.0 if k <= 3 else 0.5) for k, x in enumerate(np.linspace(0, 2, 11))]
    out = yield_analysis(make_record([a, b], goals=goals,
                                     collisions=[(3, "walker_0", "walker_1")]))
    assert out["walker_0"]["maneuver"] == "straight" and out["walker_0"]["collided"]


def test_the_papers_sequence_needs_the_straight_walker_to_have_seen_the_yield():
    # walker_0 swerves; walker_1 keeps straight. The sequence holds only if walker_1, before
    # the closest approach (row 5), decided about walker_0 at level 2 on an estimate of 1.
    bump = 0.3 * np.sin(np.linspace(0, np.pi, 11))
    a = [(x, b) for x, b in zip(np.linspace(0, 2, 11), bump, strict=True)]
    b = line(2, 0)

    def episode(decisions_1):
        rec = make_record([a, b], decisions={"walker_0": [], "walker_1": decisions_1})
        return {"agents": yield_analysis(rec)}

    saw = [{"step": 3, "level": 2, "target": "walker_0", "estimated_level": 1}]
    assert paper_sequence(episode(saw))
    assert episode(saw)["agents"]["walker_1"]["saw_partner_respond"]
    for decisions in ([],  # a walker that estimates nothing
                      [{"step": 3, "level": 1, "target": "walker_0", "estimated_level": 0}],
                      [{"step": 3, "level": 3, "target": "walker_0", "estimated_level": 2}],
                      [{"step": 8, "level": 2, "target": "walker_0", "estimated_level": 1}]):
        assert not paper_sequence(episode(decisions)), decisions


def test_compact_record_keeps_plots_needs_in_a_few_kilobytes():
    path = [[1.0, k / 10] for k in range(20)]
    decisions = {"walker_0": [{"step": 0, "level": 1, "target": "walker_1",
                               "predicted_path": path, "estimate_window": [0, 50]},
                              {"step": 10, "level": 1, "target": "walker_1",
                               "predicted_path": path, "estimate_window": [0, 50]},
                              {"step": 20, "level": 2, "target": "walker_1"}],
                 "walker_1": []}
    rows = 1001
    rec = make_record([line(0, 5, rows=rows), line(5, 0, 0.3, rows=rows)], dt=0.01,
                      decisions=decisions, collisions=[(500, "walker_0", "walker_1")])
    c = compact_record(rec)
    assert c["rows"][:3] == [0, 10, 20] and c["rows"][-1] == rows - 1
    assert len(c["positions"]) == len(c["rows"]) == 101
    assert [d["step"] for d in c["decisions"]["walker_0"]] == [0, 20]  # one entry per change
    assert "predicted_path" not in c["decisions"]["walker_0"][0]
    assert c["predicted"] == [{"agent": "walker_0", "target": "walker_1", "step": 0,
                               "path": path}]
    assert c["collisions"][0][:3] == [500, "walker_0", "walker_1"]
    assert len(json.dumps(c)) < 8000


def test_load_episodes_tolerates_a_truncated_last_line(tmp_path):
    path = tmp_path / "episodes.jsonl"
    good = [json.dumps({"index": i, "seed": episode_seed(0, i)}) for i in range(3)]
    path.write_text("\n".join(good) + "\n" + good[0][:7])
    assert sorted(load_episodes(path)) == [0, 1, 2]
    load_episodes(path, repair=True)
    assert path.read_text() == "\n".join(good) + "\n"
    with path.open("a") as f:
        f.write(json.dumps({"index": 3, "seed": 1}) + "\n")
    assert sorted(load_episodes(path)) == [0, 1, 2, 3]


def test_resume_refuses_episodes_of_another_run(tmp_path):
    spec = RunSpec(scenario="head_on", policies="straight", episodes=3, seed=0)
    (tmp_path / "episodes.jsonl").write_text(json.dumps({"index": 0, "seed": 1}) + "\n")
    with pytest.raises(BenchmarkError, match="belongs to another run"):
        prepare(CheckedRun(spec, ("walker_0", "walker_1"), ("straight", "straight")), tmp_path,
                resume=True)


def _episode(index, collision, yielded, error=None):
    return {"index": index, "seed": episode_seed(0, index), "error": error,
            "metrics": {"collision": float(collision), "success": 1.0 - collision,
                        "level_estimation": [], "per_policy": {}},
            "agents": {"walker_0": {"yielded": yielded, "maneuver": "swerve_left" if yielded
                                    else "straight", "collided": bool(collision),
                                    "reached_goal": not collision},
                       "walker_1": {"yielded": False, "maneuver": "straight",
                                    "collided": bool(collision),
                                    "reached_goal": not collision}}}


def test_summary_has_a_stable_shape_and_ignores_arrival_order():
    spec = RunSpec(scenario="head_on", policies="level:1,straight", episodes=4, seed=0)
    eps = {i: _episode(i, collision=i == 3, yielded=i != 3) for i in (3, 0, 2, 1)}
    eps[2]["error"] = "Traceback ...\nRuntimeError: boom"
    s = summarize(spec, eps, ["level:1", "straight"])
    again = summarize(spec, dict(sorted(eps.items())), ["level:1", "straight"])
    assert json.dumps(s) == json.dumps(again)
    assert {"scenario", "policies", "episodes", "metrics"} <= set(s)
    assert s["episodes"] == 4 and s["missing"] == []
    # The failed episode 2 counts in error only: collision and yields are over 0, 1 and 3.
    assert s["metrics"]["error"]["mean"] == 0.25 and s["metrics"]["error"]["n"] == 4
    assert s["metrics"]["collision"]["mean"] == pytest.approx(1 / 3)
    assert s["metrics"]["collision"]["n"] == 3
    assert len(s["metrics"]["collision"]["ci95"]) == 2
    assert s["metrics"]["level_estimation_accuracy"] is None
    assert s["per_agent"]["walker_0"]["yielded"]["mean"] == pytest.approx(2 / 3)
    assert s["per_agent"]["walker_0"]["policy"] == "level:1"
    assert s["yield_patterns"] == {"none": 1, "walker_0": 2}
    assert s["intervals"]["collision"] == "wilson" and s["intervals"]["success"] == "bootstrap"
    assert s["intervals"]["per_agent/yielded"] == "wilson"
    assert s["seed_block"] == "tuning"
    assert s["yield_pattern_collisions"]["none"] == {"episodes": 1, "collisions": 1}
    assert s["errors"] == [{"index": 2, "seed": episode_seed(0, 2),
                            "message": "RuntimeError: boom"}]
    del eps[1]
    assert summarize(spec, eps, ["level:1", "straight"])["missing"] == [1]
    md = summary_markdown(s)
    assert "| walker_0 | `level:1` |" in md and "## Definitions" in md


def test_check_run_names_the_problem_in_one_line():
    def problem(**kw):
        spec = RunSpec(**{"scenario": "head_on", "policies": "straight", "episodes": 1, **kw})
        with pytest.raises(BenchmarkError) as info:
            check_run(spec)
        assert "\n" not in str(info.value)
        return str(info.value)

    assert "unknown scenario 'nowhere'" in problem(scenario="nowhere")
    assert "unknown policy 'walk'" in problem(policies="walk")
    assert "3 entries for 2 agents" in problem(policies="straight,orca,orca")
    assert "unknown parameter(s) ['speed']" in problem(scenario_args={"speed": 1})
    assert "positive" in problem(episodes=0)
    checked = check_run(RunSpec("head_on", "orca,straight", 1))
    assert checked.entries == ("orca", "straight")
    assert checked.assignment == {"walker_0": "orca", "walker_1": "straight"}


def test_paper_plan_shares_runs_between_experiments():
    plan = paper.plan(episodes=3)
    keys = {e.key: e.run_key() for e in plan.experiments}
    assert keys["case2"] == keys["levels_1_1"] == keys["figure7_1_1"]
    assert keys["figure7_2_1"] == keys["levels_2_1"]
    default_runs = 1 + 25 + len(paper.ESTIMATION_ENCOUNTERS) + 2
    # Every run again with paper: entries, but for (0, 0), where nothing reasons.
    assert len(plan.runs) == 2 * default_runs - 1
    assert all(spec.episodes == 3 for spec in plan.runs.values())
    assert plan.runs[keys["six_case1"]].policies == \
        "estimating,estimating,level:1,level:1,level:1,level:0"
    six = next(e for e in plan.experiments if e.key == "six_case1")
    assert plan.runs[six.paper_run_key()].policies == \
        "paper:estimating,paper:estimating,paper:level:1,paper:level:1,paper:level:1,level:0"
    only = paper.plan(episodes=1, groups=["figure7"])
    assert len(only.runs) == 4 + 3
    with pytest.raises(BenchmarkError):
        paper.parse_groups("levels,everything")


def test_paper_outcomes_follow_the_odd_even_rule():
    assert paper.paper_level_outcome(0, 0)["collision"]
    assert not paper.paper_level_outcome(1, 0)["collision"]
    assert paper.paper_level_outcome(1, 1)["collision"]  # the paper; the spec disagrees
    assert not paper.paper_level_outcome(2, 1)["collision"]
    assert paper.paper_level_outcome(2, 1)["yields"] == {"walker_0": False, "walker_1": True}
    assert paper.paper_level_outcome(4, 2)["collision"]
    assert paper.spec_level_expectation(0, 1)["prototype_collision"] == 0.03
    assert paper.spec_level_expectation(4, 1) is None


def test_paper_report_from_summaries():
    plan = paper.plan(episodes=4)
    spec = RunSpec("head_on", "level:1,level:0", 4)
    summary = summarize(spec, {i: _episode(i, False, True) for i in range(4)},
                        ["level:1", "level:0"])
    collided = summarize(spec, {i: _episode(i, True, False) for i in range(4)},
                         ["paper:level:1", "level:0"])
    text, data = paper_report(plan, {
        paper.run_key("head_on", "level:1,level:0", {}): summary,
        paper.run_key("head_on", "paper:level:1,level:0", {}): collided})
    assert "## 5.2 Level table" in text and "## 5.3 Six walkers" in text
    assert "0% (A 100%, B 0%)" in text and "100% (A 0%, B 0%)" in text
    assert "seed 0 (tuning block)" in text
    table = data["level_table"]
    assert table["collision"][1][0] == 0.0 and table["collision"][0][1] is None
    assert table["yield_A"][1][0] == 1.0
    assert data["level_table_paper"]["collision"][1][0] == 1.0
    figure7 = next(e for e in data["experiments"] if e["key"] == "figure7_1_0")
    assert figure7["measured_paper"]["collision"]["mean"] == 1.0
    json.dumps(data, allow_nan=False)
