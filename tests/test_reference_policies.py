"""The reference policies: interface, recursion, estimation and the paper's Figure 7 cases."""

import numpy as np
import pytest

import recursive_crowd_env
from benchmarks.harness import yield_analysis
from policies.estimating import LevelEstimatingPolicy
from policies.primitives import load_default_library
from policies.recursive import RecursiveLevelPolicy
from policies.registry import make_policy
from policies.rollout import run_episode

SEEDS = (0, 1, 2)


def head_on(level_a, level_b, seed, **kwargs):
    env = recursive_crowd_env.parallel_env(scenario="head_on", max_cycles=1200)
    policies = {"walker_0": RecursiveLevelPolicy(level_a, **kwargs),
                "walker_1": RecursiveLevelPolicy(level_b, **kwargs)}
    record = run_episode(env, policies, seed=seed)
    return record, yield_analysis(record)


@pytest.mark.parametrize("seed", SEEDS)
def test_figure7_level0_pair_collides(seed):
    record, yields = head_on(0, 0, seed)
    assert record.collisions
    assert not yields["walker_0"]["yielded"] and not yields["walker_1"]["yielded"]


@pytest.mark.parametrize("seed", SEEDS)
def test_figure7_level1_yields_to_level0(seed):
    record, yields = head_on(1, 0, seed)
    assert not record.collisions
    assert yields["walker_0"]["yielded"] and not yields["walker_1"]["yielded"]


@pytest.mark.parametrize("seed", SEEDS)
def test_figure7_two_level1_walkers_both_yield(seed):
    _, yields = head_on(1, 1, seed)
    assert yields["walker_0"]["yielded"] and yields["walker_1"]["yielded"]


@pytest.mark.parametrize("seed", SEEDS)
def test_figure7_level2_keeps_straight_level1_yields(seed):
    record, yields = head_on(2, 1, seed)
    assert not record.collisions
    assert not yields["walker_0"]["yielded"] and yields["walker_1"]["yielded"]


def test_recursion_to_level4_explains_itself():
    record, _ = head_on(4, 3, 0)
    decisions = [d for d in record.decisions["walker_0"] if d.get("primitive") is not None]
    assert decisions, "a level-4 walker facing a head-on partner decides something"
    d = decisions[0]
    for key in ("level", "target", "primitive", "primitive_label", "predicted_primitive",
                "predicted_path", "collision_time"):
        assert key in d
    assert d["level"] == 4 and d["target"] == "walker_1"
    assert d["predicted_primitive"] is not None  # it modelled its partner at level 3
    assert np.asarray(d["predicted_path"]).shape[1] == 2


def test_hmm_level0_predictor_runs():
    record, yields = head_on(1, 0, 0, predictor="hmm")
    assert any(d.get("primitive") is not None for d in record.decisions["walker_0"])


def test_level_zero_walks_to_its_goal_without_deciding():
    env = recursive_crowd_env.parallel_env(
        scenario="custom", scenario_kwargs={"starts": [[0, 0], [0, 6]],
                                            "goals": [[4, 0], [4, 6]], "speeds": [1, 1]})
    record = run_episode(env, {a: RecursiveLevelPolicy(0) for a in env.possible_agents}, seed=0)
    assert all(step is not None for step in record.goal_steps.values())


@pytest.mark.parametrize("kwargs, message", [
    ({"level": 5}, "level"), ({"level": -1}, "level"), ({"level": 1.5}, "level"),
    ({"level": 1, "horizon": 0}, "horizon"), ({"level": 1, "commitment": -1.0}, "commitment"),
    ({"level": 1, "predictor": "oracle"}, "predictor"),
])
def test_bad_policy_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RecursiveLevelPolicy(**kwargs)


def test_estimator_arguments():
    with pytest.raises(ValueError, match="estimator"):
        LevelEstimatingPolicy(estimator="guess")
    with pytest.raises(ValueError, match="level"):
        LevelEstimatingPolicy(level=2)


def test_refuses_a_trunk_frame_library():
    lib = load_default_library()
    from policies.primitives.library import PrimitiveLibrary
    trunk = PrimitiveLibrary(lib.startprob, lib.transmat, lib.means, lib.variances,
                             labels=lib.labels, conditions=lib.conditions, seeds=lib.seeds,
                             frame="trunk", dt=lib.dt, variance_floor=lib.variance_floor)
    with pytest.raises(ValueError, match="reference"):
        RecursiveLevelPolicy(1, library=trunk)


def test_estimating_policy_reads_straight_walker_as_level0():
    env = recursive_crowd_env.parallel_env(scenario="head_on", max_cycles=1200)
    observer = LevelEstimatingPolicy()
    record = run_episode(env, {"walker_0": observer, "walker_1": make_policy("straight")},
                         seed=0)
    estimates = [d["estimated_level"] for d in record.decisions["walker_0"]
                 if d.get("target") == "walker_1" and d["estimated_level"] is not None]
    assert set(estimates) <= {0} and observer.estimates == {"walker_1": 0}
    assert observer.errors and max(e for _, _, e in observer.errors) < observer.threshold
    assert not record.collisions


def test_threshold_estimator_reads_a_yielding_walker_as_level1():
    env = recursive_crowd_env.parallel_env(scenario="head_on", max_cycles=1200)
    observer = LevelEstimatingPolicy()
    run_episode(env, {"walker_0": observer, "walker_1": make_policy("level:1")}, seed=1)
    assert observer.estimates.get("walker_1") == 1


def test_bayes_estimator_publishes_a_posterior():
    env = recursive_crowd_env.parallel_env(scenario="head_on", max_cycles=1200)
    policy = LevelEstimatingPolicy(estimator="bayes")
    record = run_episode(env, {"walker_0": policy, "walker_1": make_policy("level:1")}, seed=0)
    assert record.decisions["walker_0"]
    post = policy.posteriors["walker_1"]
    assert len(post) == policy.max_level + 1 and abs(sum(post) - 1) < 1e-9
    # While the level-1 walker swerved, level 0 stopped being the most probable explanation.
    published = [d["level_posterior"] for d in record.decisions["walker_0"]
                 if "level_posterior" in d]
    assert any(int(np.argmax(p)) >= 1 for p in published)


def test_same_seed_same_decisions():
    a, _ = head_on(2, 1, 5)
    b, _ = head_on(2, 1, 5)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.decisions == b.decisions


def _case1(seed, **kwargs):
    env = recursive_crowd_env.parallel_env(scenario="paper_case1")
    policies = {"walker_0": RecursiveLevelPolicy(1, **kwargs),
                "walker_1": make_policy("straight"), "walker_2": make_policy("straight")}
    return run_episode(env, policies, seed=seed)


def test_paper_case1_level1_walker_passes_behind_the_crosser_and_avoids_both():
    # The benchmark reports the rate over 50 seeds (README); here 8 seeds, of which the
    # reference walker must come through at least 7 without contact, passing behind B.
    clean = 0
    for seed in range(8):
        record = _case1(seed)
        if record.collisions:
            continue
        clean += 1
        # B crosses A's line (y = 0) from +y to -y at x = 3 m: passing behind its back, A
        # reaches x = 3 m only once B is on the far side of A.
        a, b = record.positions[:, 0], record.positions[:, 1]
        k = int(np.argmax(a[:, 0] >= 3.0))
        assert a[k, 0] >= 3.0 and b[k, 1] < a[k, 1], f"seed {seed}: A crossed in front of B"
    assert clean >= 7


def test_fallback_response_never_keeps_closer_than_the_recognised_primitive():
    # The reasoner falls back on the next-best primitives only to clear the partner's
    # predicted path: whatever it picks keeps at least as far away as the paper's argmax.
    policy = RecursiveLevelPolicy(1)
    argmax = RecursiveLevelPolicy(1, candidates=1)
    argmax.reset(0)
    gaps = []
    respond = policy.reasoner.respond

    def checked(walker, other, level):
        chosen = respond(walker, other, level)
        plain = argmax.reasoner.respond(walker, other, level)
        gap = policy.reasoner._gap(walker.window, chosen.plan, chosen.partner_path)
        plain_gap = argmax.reasoner._gap(walker.window, plain.plan, plain.partner_path)
        gaps.append((gap, plain_gap, chosen.primitive != plain.primitive))
        return chosen

    policy.reasoner.respond = checked
    for seed in range(4):
        env = recursive_crowd_env.parallel_env(scenario="paper_case1")
        run_episode(env, {"walker_0": policy, "walker_1": make_policy("straight"),
                          "walker_2": make_policy("straight")}, seed=seed)
    assert gaps
    assert all(gap >= plain - 1e-12 for gap, plain, _ in gaps)
    assert any(changed for _, _, changed in gaps), "crossings need a fallback now and then"
