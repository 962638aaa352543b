"""attention="all": every neighbour that matters is a partner (policies.partners)."""

import numpy as np
import pytest

import recursive_crowd_env
from benchmarks.episode import compact_record
from benchmarks.plots import trajectory_png
from policies.partners import extend, fixed_plan, latest_contact, select_partners
from policies.prediction import integrate_plan, straight_line
from policies.recursive import RecursiveLevelPolicy
from policies.registry import make_policy, parse_spec
from policies.rollout import run_episode


def test_attention_must_be_known():
    with pytest.raises(ValueError, match="attention"):
        RecursiveLevelPolicy(level=1, attention="some")


def test_partners_are_the_neighbours_that_come_within_the_clearance_earliest_first():
    own = straight_line([0.0, 0.0], [1.0, 0.0], 150)
    paths = np.stack([
        straight_line([3.0, 2.0], [0.0, 0.0], 150),     # 2 m off the path: not a partner
        straight_line([3.0, 0.3], [-1.0, 0.0], 150),    # head-on, meets at 1.5 s
        straight_line([1.0, 0.0], [0.5, 0.0], 150),     # ahead and slower: meets first
    ])
    found = select_partners(own, ["far", "head_on", "ahead"], paths, clearance=0.6)
    assert [name for name, _ in found] == ["ahead", "head_on"]
    assert found[0][1] < found[1][1]
    assert select_partners(own, [], None, 0.6) == []


def test_fixed_plans_turn_towards_the_goal_and_walk_at_the_speed():
    plan = fixed_plan(heading=0.0, bearing=np.pi / 2, speed=1.0, horizon=300)
    path, headings = integrate_plan(np.zeros(2), 0.0, plan)
    assert headings[-1] == pytest.approx(np.pi / 2, abs=0.15)  # the yaw rate is clipped
    assert path[-1, 1] > 1.5
    stop = fixed_plan(heading=0.0, bearing=0.3, speed=0.0, horizon=50)
    np.testing.assert_array_equal(integrate_plan(np.zeros(2), 0.0, stop)[0][-1], [0.0, 0.0])


def test_extend_continues_a_path_at_its_last_velocity():
    path = straight_line([0.0, 0.0], [1.0, 0.0], 10)
    longer = extend(path[None], 5)[0]
    np.testing.assert_allclose(longer, straight_line([0.0, 0.0], [1.0, 0.0], 15))


def _episode(scenario, spec, seed, **kwargs):
    env = recursive_crowd_env.parallel_env(scenario=scenario, **kwargs)
    entries = parse_spec(spec, len(env.possible_agents))
    policies = {a: make_policy(e) for a, e in zip(env.possible_agents, entries, strict=True)}
    return run_episode(env, policies, seed=seed)


def test_with_no_candidate_out_of_contact_the_latest_first_contact_is_chosen():
    # Candidate 0 keeps farther apart overall but touches at frame 2; candidate 1 comes
    # closer, later; candidate 2 touches latest but is not allowed (a wait past patience).
    dist = np.full((3, 10), 0.8)
    dist[0, 2], dist[1, 7:], dist[2, 9] = 0.45, 0.3, 0.4
    gaps = dist.min(axis=1)
    waiting = np.array([False, False, True])
    allowed = np.array([True, True, False])
    assert latest_contact(dist, 10, waiting, gaps, allowed) == 1
    assert latest_contact(dist, 10, waiting, gaps, np.ones(3, bool)) == 2
    # Past the horizon only waiting candidates are judged: candidate 1's contact at frame 7
    # is beyond a horizon of 5, so it has none.
    assert latest_contact(dist, 5, waiting, gaps, allowed) == 1
    dist[1, 3] = 0.45
    assert latest_contact(dist, 5, waiting, gaps, allowed) == 1  # frame 3 after frame 2


def test_all_attention_keeps_the_paper_head_on_yield():
    record = _episode("head_on", "level:1?attention=all,level:0", 0)
    assert not record.collisions
    decisions = [d for d in record.decisions["walker_0"] if d.get("target")]
    assert decisions and all(d["partners"][0]["name"] == "walker_1" for d in decisions)


def test_explanation_lists_every_partner_with_its_level_and_path():
    record = _episode("circle", "level:2?attention=all", 0, max_cycles=500,
                      scenario_kwargs={"n_agents": 6})
    explained = [d for ds in record.decisions.values() for d in ds if d.get("partners")]
    assert explained
    assert max(len(d["partners"]) for d in explained) >= 2
    for d in explained:
        assert d["target"] == d["partners"][0]["name"]
        for partner in d["partners"]:
            assert partner["level"] in (0, 1)
            assert len(partner["path"]) == 15 and len(partner["path"][0]) == 2
            assert partner["responds_to"] is None or isinstance(partner["responds_to"], str)


def test_episode_plot_draws_the_partners_of_the_decision_that_weighed_most(tmp_path):
    record = _episode("circle", "level:2?attention=all", 0, max_cycles=500,
                      scenario_kwargs={"n_agents": 6})
    most = max(len(d.get("partners") or ()) for ds in record.decisions.values() for d in ds)
    compact = compact_record(record)
    view = compact["partner_view"]
    assert most >= 2 and len(view["partners"]) == most
    assert view["agent"] in record.agents and isinstance(view["step"], int)
    assert all(p["name"] in record.agents and len(p["path"]) == 15 for p in view["partners"])
    png = trajectory_png({"record": compact}, tmp_path / "episode.png", title="circle")
    assert png.stat().st_size > 0
    # a policy's free-form partners field with unusable entries is left out, never trusted
    record.decisions["walker_0"].append({"step": 1, "partners": [
        {"name": "nobody", "path": [[0, 0]]}, {"name": "walker_1", "path": [[float("nan"), 0]]},
        "junk"]})
    assert compact_record(record)["partner_view"] == view


def test_single_target_records_have_no_partner_view():
    record = _episode("head_on", "level:1,level:0", 0)
    assert compact_record(record)["partner_view"] is None


def _ringed_walker(bearings_deg, allow_waiting=False, radius=0.9):
    """A walker at the origin heading +x to a goal 5 m ahead, with neighbours standing
    ``radius`` m from it at the given bearings; no partner, so only the fixed responses count."""
    from types import SimpleNamespace

    from policies.partners import CrowdPlanner
    from policies.reasoner import View

    planner = CrowdPlanner(SimpleNamespace(horizon=150, obstacles=None))
    window = SimpleNamespace(positions=np.zeros((1, 2)), headings=np.zeros(1))
    views = {"me": View(window, np.zeros(2), np.array([5.0, 0.0]), 1.0)}
    straight = {"me": straight_line([0.0, 0.0], [0.0, 0.0], 150)}
    for k, b in enumerate(np.deg2rad(bearings_deg)):
        at = [radius * np.cos(b), radius * np.sin(b)]
        straight[f"n{k}"] = straight_line(at, [0.0, 0.0], 150)
    return planner.respond("me", {}, [], views, straight, np.array([5.0, 0.0]), 1.0,
                           allow_waiting=allow_waiting)


def test_a_walker_hemmed_in_ahead_steps_back_out_of_the_jam():
    # Every way forward meets someone standing; once the walker has waited its patience,
    # turning away (135 degrees from the goal's direction, at half speed) is the one move that
    # keeps the clearance.
    choice = _ringed_walker([0, 40, -40])
    assert choice.clear and choice.source in ("detour_left_135", "detour_right_135")
    # With a way ahead open, stepping back is never the cheapest clear move.
    assert _ringed_walker([90, -90, 180]).source == "straight"
