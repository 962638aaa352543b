"""The reference policies: interface, recursion, estimation and the paper's Figure 7 cases."""

import numpy as np
import pytest

import recursive_crowd_env
from benchmarks.yielding import yield_analysis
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
    ({"level": 1, "give_way_patience": -0.5}, "give_way_patience"),
    ({"level": 1, "give_way_patience": float("nan")}, "give_way_patience"),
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


def _returns_to_level0(record, observers) -> int:
    """How often an observer's estimate of a walker fell from level >= 1 back to 0."""
    count = 0
    for name in observers:
        last: dict[str, int] = {}
        for d in record.decisions[name]:
            target, estimate = d.get("target"), d.get("estimated_level")
            if target is None or estimate is None:
                continue
            count += last.get(target, 0) >= 1 and estimate == 0
            last[target] = estimate
    return count


@pytest.mark.parametrize("estimator", ["threshold", "bayes"])
def test_a_walker_seen_responding_is_not_taken_for_level0_again(estimator):
    # Six walkers, case 1 (two estimating, three at level 1, one at level 0), on a seed where
    # the memoryless estimators read a level-1 walker that had responded as level 0 again.
    def run(remember):
        env = recursive_crowd_env.parallel_env(scenario="six_agents")
        policies = {f"walker_{k}": LevelEstimatingPolicy(estimator=estimator,
                                                         remember_responses=remember)
                    for k in (0, 1)}
        policies.update({f"walker_{k}": make_policy("level:1") for k in (2, 3, 4)})
        policies["walker_5"] = make_policy("level:0")
        return run_episode(env, policies, seed=3043713942)

    assert _returns_to_level0(run(False), ("walker_0", "walker_1")) > 0
    remembered = run(True)
    assert _returns_to_level0(remembered, ("walker_0", "walker_1")) == 0
    assert any(d.get("estimated_level") == 0 for d in remembered.decisions["walker_1"]
               if d.get("target") == "walker_5"), "the level-0 walker is still read as level 0"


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
    # predicted path: whatever it picks for a new response keeps at least as far away as the
    # paper's argmax (reconsidering a response under way, it may prefer keeping its side).
    policy = RecursiveLevelPolicy(1)
    argmax = RecursiveLevelPolicy(1, candidates=1)
    argmax.reset(0)
    gaps = []
    respond = policy.reasoner.respond

    def checked(walker, other, level, side=None):
        chosen = respond(walker, other, level, side=side)
        if side is None:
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


def test_choose_keeps_the_side_and_passes_on_the_right():
    policy = RecursiveLevelPolicy(1)
    choose = policy.reasoner._choose
    clear = policy.reasoner.clearance
    # candidate 0 is the recognised plan (left, too close); 1 right and clear; 2 left, clear
    gaps, sides = np.array([0.3, clear + 0.5, clear]), np.array([1, -1, 1])
    assert choose(gaps, sides, None) == 2              # the most likely clear plan on its side
    # nothing clears on the left, but a left plan still avoids contact: keep the side
    gaps = np.array([0.3, clear + 0.5, 0.55])
    assert choose(gaps, sides, None) == 2
    # nothing on the left avoids contact: take the clear plan on the other side
    gaps = np.array([0.3, clear + 0.5, 0.4])
    assert choose(gaps, sides, None) == 1
    # reconsidering a step to the right: it is held even if only a left plan clears
    sides = np.array([-1, 1, -1])
    gaps = np.array([0.3, clear + 0.5, 0.45])
    assert choose(gaps, sides, -1) == 2
    # ... and a step to the left may switch
    assert choose(gaps, -sides, 1) == 1
    # no side at all (slowing down) counts as keeping the side
    assert choose(np.array([0.2, clear]), np.array([1, 0]), None) == 1


def test_level1_walker_gives_way_to_a_straight_crosser():
    clean = 0
    for seed in range(5):
        env = recursive_crowd_env.parallel_env(scenario="crossing")
        record = run_episode(env, {"walker_0": RecursiveLevelPolicy(1),
                                   "walker_1": make_policy("straight")}, seed=seed)
        clean += not record.collisions
    assert clean >= 4


def test_give_way_rule_is_antisymmetric_in_a_crossing():
    # Of two walkers crossing, exactly one sees the other come from its left (and may go on
    # when both see the other give way); head-on, neither does.
    for scenario, crossing in (("crossing", True), ("head_on", False)):
        env = recursive_crowd_env.parallel_env(scenario=scenario)
        policies = {a: RecursiveLevelPolicy(0) for a in env.possible_agents}
        observations, infos = env.reset(seed=0)
        for p in policies.values():
            p.reset(0)
        for _ in range(1000):
            actions = {a: policies[a].act(observations[a], infos[a]) for a in env.agents}
            if all(other in policies[a].memory.tracks for a in policies for other in policies
                   if other != a):
                break
            observations, _, _, _, infos = env.step(actions)
        else:
            raise AssertionError(f"{scenario}: the walkers never saw each other")
        a0 = policies["walker_0"]._crossing_angle("walker_1")
        a1 = policies["walker_1"]._crossing_angle("walker_0")
        in_crossing = [np.deg2rad(30) < abs(a) < np.deg2rad(150) for a in (a0, a1)]
        assert in_crossing == [crossing, crossing]
        if crossing:
            assert np.sign(a0) == -np.sign(a1)


def test_partner_seen_mid_maneuver_is_modelled_as_keeping_it():
    """A walker is "maneuvering" when its velocity is more than maneuver_deviation from
    straight at its goal at its preferred speed; the recursion's partner model then predicts
    it by its level-0 prediction (no recognition of its own response)."""
    from policies.history import Window
    from policies.recursive import View

    policy = RecursiveLevelPolicy(level=2)
    reasoner = policy.reasoner

    def view(velocity, speed=1.2):
        n = 100
        steps = np.arange(n)
        positions = np.column_stack([np.linspace(-3.0, -2.0, n), np.zeros(n)])
        window = Window(steps, positions, np.zeros(n), np.tile(velocity, (n, 1)),
                        np.tile([1.0, 0.0, 0.0], (n, 1)), np.zeros((n, 20)))
        return View(window, positions[0].copy(), np.array([5.0, 0.0]), speed)

    straight, slowed, sideways = view([1.2, 0.0]), view([0.5, 0.0]), view([1.1, 0.4])
    assert not reasoner.maneuvering(straight)
    assert reasoner.maneuvering(slowed) and reasoner.maneuvering(sideways)
    assert not reasoner.maneuvering(view([0.5, 0.0], speed=None))  # no preferred speed known
    other = view([-1.2, 0.0])
    before = reasoner.recognitions
    path, _, primitive = reasoner.predict(slowed, other, 1, keep_maneuver=True)
    assert primitive is None and reasoner.recognitions == before
    np.testing.assert_allclose(path, reasoner.predict(slowed, other, 0)[0])
    reasoner.predict(straight, other, 1, keep_maneuver=True)
    assert reasoner.recognitions == before + 1  # a walker walking straight decides afresh
    paper = RecursiveLevelPolicy(level=2, maneuver_deviation=None).reasoner
    assert not paper.maneuvering(slowed)


def test_levels_are_bounded_by_max_level():
    from policies import registry
    from policies.levels import MAX_LEVEL

    assert registry.MAX_LEVEL == MAX_LEVEL
    assert RecursiveLevelPolicy(level=MAX_LEVEL).level == MAX_LEVEL
    for level in (-1, MAX_LEVEL + 1, 1.5, True):
        with pytest.raises(ValueError, match="level must be an integer"):
            RecursiveLevelPolicy(level=level)
    with pytest.raises(ValueError, match="level must be"):
        make_policy(f"level:{MAX_LEVEL + 1}")
    # an estimating walker acts one level above its estimate, so it estimates below MAX_LEVEL
    assert LevelEstimatingPolicy(max_level=MAX_LEVEL - 1).max_level == MAX_LEVEL - 1
    with pytest.raises(ValueError, match="max_level"):
        LevelEstimatingPolicy(max_level=MAX_LEVEL)


def test_the_reasoner_and_scoring_names_import_from_policies_recursive():
    from policies import reasoner, recursive, scoring

    for name in ("RecursiveReasoner", "View", "Response", "_common_frames"):
        assert getattr(recursive, name) is getattr(reasoner, name)
    for name in ("RECOGNITION_DIMS", "scoring_floor", "floor_variances"):
        assert getattr(recursive, name) is getattr(scoring, name)
