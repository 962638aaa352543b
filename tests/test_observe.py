"""Observe, then act: own clocks, the sequential test, watching and committed predictions."""

import numpy as np
import pytest

import recursive_crowd_env
from benchmarks.runspec import RunSpec, episode_seed
from benchmarks.yielding import estimate_leads, paper_sequence, yield_analysis
from policies.clock import WalkerClock
from policies.history import Track
from policies.registry import make_policy
from policies.rollout import run_episode
from policies.sequential import DeviationTest, committed_path
from recursive_crowd_env.constants import DT, N_JOINTS

OBSERVE = "estimating?clock=own&watch=true&sequential=true&committed_prediction=true"


def _frame(position, velocity):
    return {"position": np.asarray(position, float), "heading": 0.0,
            "velocity": np.asarray(velocity, float), "trunk_velocity": np.zeros(3),
            "joints": np.zeros(N_JOINTS)}


def _walk(test, track, swerve_at=None, steps=300, accel=1.0, noise=0.0, seed=0):
    """Feed a walker at 1 m/s along x (swerving sideways at ``accel`` m/s^2 from step
    ``swerve_at``) to ``test`` every decision period; the step of its alarm, or None."""
    rng = np.random.default_rng(seed)
    for k in range(steps):
        t = k * DT
        lateral, vy = 0.0, 0.0
        if swerve_at is not None and k >= swerve_at:
            ts = (k - swerve_at) * DT
            lateral, vy = 0.5 * accel * ts ** 2, accel * ts
        position = np.array([t, lateral]) + rng.normal(0, noise, 2) * (noise > 0)
        track.push(k, _frame(position, [1.0, vy]))
        if k % 10 == 9:
            test.update(track)
            if test.alarm_step is not None:
                return test.alarm_step
    return None


def test_own_clocks_differ_between_walkers_and_repeat_with_the_seed():
    seeds = np.random.SeedSequence(123).spawn(6)
    draws = []
    for s in seeds:
        clock = WalkerClock("own", 10)
        clock.reset(int(s.generate_state(1)[0]))
        draws.append((clock.phase, clock.reaction_steps))
    assert len(set(draws)) > 1  # walkers keep different time
    assert all(0 <= p < 10 and 10 <= r <= 50 for p, r in draws)  # default 0.1-0.5 s
    again = WalkerClock("own", 10)
    again.reset(int(seeds[0].generate_state(1)[0]))
    assert (again.phase, again.reaction_steps) == draws[0]
    fixed = WalkerClock("global", 10)
    fixed.reset(5)
    assert (fixed.phase, fixed.reaction_steps) == (0, 0)
    assert [s for s in range(30) if fixed.decides(s)] == [0, 10, 20]


def test_bad_clock_options_are_refused():
    with pytest.raises(ValueError, match="clock"):
        make_policy("level:1?clock=mine")
    with pytest.raises(ValueError, match="reaction"):
        make_policy("level:1?clock=own&reaction_time_min=0.5&reaction_time_max=0.1")


def test_sequential_test_fires_on_a_swerve_well_before_a_fixed_window_would():
    # a partner that swerves 0.3 s after first sight, gently (1 m/s^2)
    alarm = _walk(DeviationTest(), Track(100), swerve_at=30)
    assert alarm is not None
    # the paper's estimator scores a window a whole second after its prediction
    assert alarm - 30 < 100 // 3
    with_noise = _walk(DeviationTest(0.02), Track(100), swerve_at=30, noise=0.02)
    assert with_noise is not None and with_noise - 30 < 100


@pytest.mark.parametrize("seed", range(5))
def test_sequential_test_accepts_a_straight_walker_even_with_noise(seed):
    test = DeviationTest(0.02)
    assert _walk(test, Track(100), noise=0.02, seed=seed) is None
    assert test.verdict == 0
    assert test.accept_step <= round(test.acceptance_time() / DT) + 10


def test_the_noise_level_sets_when_level_zero_is_accepted():
    assert DeviationTest(0.0).acceptance_time() < DeviationTest(0.02).acceptance_time()


def test_committed_path_follows_the_plan_then_walks_on():
    path = np.stack([np.arange(1, 151) * 0.01, np.zeros(150)], axis=1)
    out = committed_path(path, 100, np.array([101, 150, 260, 300]), commitment=1.5)
    np.testing.assert_allclose(out[:2, 0], [0.01, 0.50])
    np.testing.assert_allclose(out[2:, 0], [1.60, 2.00])  # straight on past its end


def _episode(spec_a, spec_b, index, scenario="head_on", **env):
    environment = recursive_crowd_env.parallel_env(scenario=scenario, **env)
    policies = dict(zip(environment.possible_agents,
                        [make_policy(spec_a), make_policy(spec_b)], strict=True))
    return run_episode(environment, policies, seed=episode_seed(0, index))


def test_a_watching_walker_walks_on_then_commits_before_the_closest_approach():
    record = _episode(OBSERVE, OBSERVE, 0)
    rows = yield_analysis(record)
    assert not record.collisions
    for agent, decisions in record.decisions.items():
        about = [d for d in decisions if d.get("target")]
        assert about[0].get("watching") and about[0]["level"] == 0
        committed = [d["step"] for d in about if d["level"] >= 1]
        approach = round(rows[agent]["closest_approach"]["time"] / DT)
        assert committed and committed[0] < approach - 30
        assert rows[agent]["estimate_lead_s"] > 0


def test_the_observing_walkers_show_the_papers_sequence():
    shown = []
    for index in (6, 7):  # tuning-block episodes
        record = _episode(OBSERVE, OBSERVE, index)
        assert not record.collisions
        shown.append(paper_sequence({"agents": yield_analysis(record)}))
    assert any(shown)


def test_the_bayesian_estimator_takes_a_level_one_walker_for_level_one():
    spec = "estimating:bayes?" + OBSERVE.split("?", 1)[1]
    record = _episode(spec, "level:1", 0)
    estimates = [d["estimated_level"] for d in record.decisions["walker_0"]
                 if d.get("target") == "walker_1" and d.get("estimated_level") is not None]
    assert estimates and estimates[-1] == 1


def test_the_default_estimating_walker_neither_watches_nor_keeps_its_own_time():
    policy = make_policy("estimating")
    assert policy.clock.clock == "global" and not policy.watch and not policy.sequential
    record = _episode("estimating", "estimating", 0)
    assert not any(d.get("watching") for ds in record.decisions.values() for d in ds)


def test_estimate_leads_counts_encounters_without_an_estimate():
    def ep(*leads):
        return {"agents": {f"w{k}": {"estimate_lead_s": v, "closest_approach": {"time": 3.0}}
                           for k, v in enumerate(leads)}}

    out = estimate_leads([ep(0.5, -0.2), ep(0.3, None)])
    assert out["encounters"] == 4 and out["without_estimate"] == 1
    assert out["before_approach"] == 0.5
    assert out["quantiles_s"]["p50"] == pytest.approx(0.3)


def test_env_args_reach_the_environment_and_only_then_the_config():
    spec = RunSpec("head_on", "level:1", 1, env_args={"observation_noise": [0.02, 0.02]})
    assert spec.env_kwargs()["observation_noise"] == [0.02, 0.02]
    assert RunSpec.from_dict(spec.to_dict()) == spec
    assert "env_args" not in RunSpec("head_on", "level:1", 1).to_dict()


def test_figure8_says_who_estimated_what_and_when_against_the_closest_approach(tmp_path):
    from benchmarks.episode import compact_record
    from benchmarks.paper_plots import estimate_timeline, estimate_timeline_png
    from benchmarks.paper_report import estimate_lead_text

    record = _episode(OBSERVE, OBSERVE, 6)
    ep = {"record": compact_record(record), "agents": yield_analysis(record)}
    timeline = estimate_timeline(ep, {"walker_0": "A", "walker_1": "B"})
    assert set(timeline) == {"A", "B"}
    for row in timeline.values():
        first = next(s for s, _, est in row["decisions"] if est is not None)
        assert first < row["closest_approach_step"]
    assert estimate_timeline_png(ep, tmp_path / "f8.png", {}).stat().st_size > 0
    summary = {"estimate_lead": estimate_leads([ep])}
    assert estimate_lead_text(summary).startswith("100% (")
    assert estimate_lead_text({}) == "-"
