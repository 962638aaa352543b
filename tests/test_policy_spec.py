"""SPEC entries with options (``NAME?key=value&...``) and the paper's configuration."""

import math

import numpy as np
import pytest

from policies.registry import (
    PAPER_ESTIMATING_OPTIONS,
    PAPER_LEVEL_OPTIONS,
    make_policy,
    parse_spec,
    policy_factory,
)
from policies.spec import parse_value, split_entry


@pytest.mark.parametrize("text, value", [
    ("3", 3), ("-2", -2), ("0.5", 0.5), ("1e-3", 1e-3), ("inf", math.inf), ("true", True),
    ("False", False), ("none", None), ("bayes", "bayes"),
])
def test_values_are_read_as_int_float_bool_none_or_string(text, value):
    got = parse_value(text)
    assert got == value and type(got) is type(value)


def test_split_entry_reads_every_option():
    assert split_entry("level:2?candidates=1&commitment=0.5") == \
        ("level:2", {"candidates": 1, "commitment": 0.5})
    assert split_entry(" orca ") == ("orca", {})


@pytest.mark.parametrize("entry, fragment", [
    ("level:2?", "nothing after"),
    ("level:2?candidates", "key=value"),
    ("level:2?candidates=1&candidates=2", "given twice"),
    ("level:2?horizon=nan", "not a number"),
])
def test_malformed_options_are_refused(entry, fragment):
    with pytest.raises(ValueError, match=fragment):
        policy_factory(entry)


def test_options_reach_the_constructor():
    policy = make_policy("level:2?candidates=1&commitment=0")
    assert policy.level == 2 and policy.commitment == 0.0
    assert policy.reasoner.candidates == 1
    assert policy.name == "level:2?candidates=1&commitment=0"
    estimating = make_policy("estimating?estimator=bayes&remember_responses=false")
    assert estimating.estimator == "bayes" and estimating.remember_responses is False


def test_an_unknown_key_names_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown option.*candidatez.*valid keys.*'candidates'"):
        policy_factory("level:2?candidatez=1")
    with pytest.raises(ValueError, match="unknown option"):
        policy_factory("estimating?level=3")  # an estimating policy chooses its own level


def test_a_bad_value_fails_when_the_entry_is_resolved():
    with pytest.raises(ValueError, match="commitment"):
        policy_factory("level:1?commitment=-1")
    with pytest.raises(ValueError, match="level:2"):
        parse_spec("orca,level:2?candidates=abc", 2)


def test_paper_entries_switch_every_addition_off():
    level = make_policy("paper:level:1")
    for key in ("commitment", "give_way_rule"):
        assert getattr(level, key) == PAPER_LEVEL_OPTIONS[key]
    assert level.reasoner.candidates == 1 and level.reasoner.maneuver_deviation is None
    assert level.reasoner.synthesis == "sample"
    assert len(level.reasoner.self_dims) == 23  # all 26 dims scored: 23 self + the partner's
    estimating = make_policy("paper:estimating")
    assert estimating.estimator == "threshold"
    assert estimating.remember_responses is PAPER_ESTIMATING_OPTIONS["remember_responses"]
    with pytest.raises(ValueError, match="unknown policy"):
        policy_factory("paper:orca")


def test_options_reach_a_single_robot_crowd():
    from policies.registry import crowd_from_spec
    from recursive_crowd_env import SingleRobotEnv

    env = SingleRobotEnv(crowd_policies=crowd_from_spec("paper:estimating?commitment=0.5"),
                         scenario="head_on")
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.float32))
    (walker,) = env.crowd_policies.values()
    assert walker.name == "paper:estimating?commitment=0.5" and walker.commitment == 0.5
    assert walker.remember_responses is False and walker.reasoner.candidates == 1
    with pytest.raises(ValueError, match="valid keys"):
        crowd_from_spec("estimating?comitment=0.5")
