"""The experiments of the paper's section 5, as data, and their report beside the paper's outcomes.

Takano, Jodan and Nakamura (2015), "Recursive process of motion recognition and generation for
action-based interaction", section 5, read with the project's method (docs/method.md, sections
5-7, which stands where the two disagree):

- 5.1 case 1: one primitive-driven walker (``level:1``) among two straight walkers
  (``paper_case1``); case 2: two primitive-driven walkers head-on.
- 5.2: the 5 x 5 table of recursion levels on ``head_on`` and the four pairs of Figure 7.
- 5.3: two level-estimating walkers head-on (Figure 8), exactly symmetric and with the
  asymmetries the spec asks for (speeds, lateral offsets, start offsets), and the two
  six-walker cases (Figures 9 and 10).

The paper ran each situation once; here each is a run of N seeded episodes, so a paper outcome
("they collide") is set beside a measured rate with its 95 % interval. Walker order is the
paper's lettering: ``walker_0`` = A, ``walker_1`` = B, ... ``walker_5`` = F.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from policies.registry import MAX_LEVEL

from .ablation import paper_spec
from .runspec import RunSpec, parse_only

GROUPS: tuple[str, ...] = ("cases", "levels", "figure7", "estimation", "six")
LEVELS = range(MAX_LEVEL + 1)
ROLES = "ABCDEF"
FIGURE7_PAIRS: tuple[tuple[int, int], ...] = ((0, 0), (1, 0), (1, 1), (2, 1))


@dataclass(frozen=True)
class Experiment:
    """One situation of the paper: where it is, what runs, and what the paper reports."""

    key: str
    group: str
    section: str
    title: str
    scenario: str
    policies: str
    paper: dict[str, Any]
    scenario_args: dict[str, Any] = field(default_factory=dict)
    spec: dict[str, Any] | None = None

    def run_key(self) -> str:
        return run_key(self.scenario, self.policies, self.scenario_args)

    @property
    def paper_policies(self) -> str:
        """The SPEC with every reasoning walker as the paper publishes it (``paper:``)."""
        return paper_spec(self.policies)

    def paper_run_key(self) -> str:
        """The run of :attr:`paper_policies` (the same run when nothing reasons)."""
        return run_key(self.scenario, self.paper_policies, self.scenario_args)


def run_key(scenario: str, policies: str, scenario_args: dict[str, Any]) -> str:
    """Directory name of a run; experiments that are the same run share it."""
    parts = [scenario, policies.replace(":", "").replace(",", "-")]
    for key, value in sorted(scenario_args.items()):
        parts.append(f"{key}={json.dumps(value, separators=(',', ''))}")
    text = "__".join(parts)
    return "".join(c if c.isalnum() or c in "-_=." else "_" for c in text)


# -- what the paper reports -------------------------------------------------------------------
# ``collision``: the outcome the paper reports (True/False) for its single run; ``yields``:
# what each walker did there, in the terms of yielding.yield_analysis; ``text``: the paper's
# words, condensed; ``source``: where. For the level table the paper's Table 1 gives, in the
# text we have, only the rule (cell indices are lost): odd levels swerve, even levels keep
# straight, so A and B collide when their levels have the same parity.

def paper_level_outcome(a: int, b: int) -> dict[str, Any]:
    explicit = {
        (0, 0): ("both move straight and collide", "swerves: neither"),
        (1, 0): ("A predicts B straight, swerves to the left (HMM 66); no collision", "A"),
        (1, 1): ("A swerves left, B swerves right (the same side of the corridor); they "
                 "collide", "both"),
        (2, 1): ("A predicts B will swerve and keeps straight, B swerves right; no collision",
                 "B"),
    }
    yields = {"walker_0": a % 2 == 1, "walker_1": b % 2 == 1}
    collision = a % 2 == b % 2
    if (a, b) in explicit:
        text, _ = explicit[(a, b)]
        source = "section 5.2, Figure 7"
    else:
        text = (f"odd/even rule: A {'swerves' if a % 2 else 'keeps straight'}, "
                f"B {'swerves' if b % 2 else 'keeps straight'}, "
                f"{'collision' if collision else 'no collision'}")
        source = "section 5.2, Table 1 (odd levels swerve, even levels keep straight)"
    return {"collision": collision, "yields": yields, "text": text, "source": source}


# docs/method.md, section 5: collision rates a prototype of this project measured with 100
# primitives (unordered pairs), and what the spec expects where it departs from the paper.
SPEC_PROTOTYPE_COLLISION: dict[tuple[int, int], float] = {
    (0, 0): 1.00, (1, 0): 0.03, (2, 1): 0.00, (3, 2): 0.00, (1, 1): 0.00, (3, 3): 0.00,
    (2, 2): 0.37, (2, 0): 0.97,
}
SPEC_LEVEL_NOTES: dict[tuple[int, int], str] = {
    (1, 1): "spec: both yield and pass when each swerves to its own same side (the paper "
            "reports a collision)",
    (2, 2): "spec: both expect the other to yield",
    (2, 0): "spec: level 2 expects a level-0 partner to yield, which it never does",
}


def spec_level_expectation(a: int, b: int) -> dict[str, Any] | None:
    pair = (a, b) if (a, b) in SPEC_PROTOTYPE_COLLISION else (b, a)
    rate = SPEC_PROTOTYPE_COLLISION.get(pair)
    note = SPEC_LEVEL_NOTES.get((a, b)) or SPEC_LEVEL_NOTES.get((b, a))
    if rate is None and note is None:
        return None
    return {"prototype_collision": rate, "text": note or "docs/method.md, section 5 prototype",
            "source": "docs/method.md, section 5"}


def _head_on_defaults() -> tuple[float, float, tuple[float, float]]:
    from recursive_crowd_env import SCENARIOS

    params = SCENARIOS["head_on"].params
    lo, hi = (float(v) for v in params["speed_range"].default)
    offset = tuple(float(v) for v in params["lateral_offset_range"].default)
    return lo, hi, offset


_LO, _HI, _OFFSET = _head_on_defaults()
_MID = round((_LO + _HI) / 2, 3)
_FAST = [round(_LO - 0.1, 3), round(_HI + 0.2, 3)]
HEAD_ON_EXACT = {"speed_range": [_MID, _MID], "lateral_offset_range": [0.0, 0.0]}
# The method (docs/method.md, section 7) asks for asymmetric encounters beside the exactly
# symmetric one; speeds are set around head_on's own default so that only the asymmetry changes.
ESTIMATION_ENCOUNTERS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("exact", f"exactly symmetric head-on (both {_MID} m/s, no offset)", HEAD_ON_EXACT),
    ("default", f"head_on defaults (speeds {_LO}-{_HI} m/s, offset {_OFFSET[0]} to "
                f"{_OFFSET[1]} m), the paper's case 2", {}),
    ("speeds", f"different speeds ({_FAST[0]}-{_FAST[1]} m/s each)",
     {"speed_range": _FAST, "lateral_offset_range": [0.0, 0.0]}),
    ("offsets", "lateral offset of B's line up to +-0.35 m",
     {"speed_range": [_MID, _MID], "lateral_offset_range": [-0.35, 0.35]}),
    ("start", "B starts 0-1.5 m further away",
     {"speed_range": [_MID, _MID], "lateral_offset_range": [0.0, 0.0],
      "start_offset_range": [0.0, 1.5]}),
    ("mixed", "speeds, offsets and start offsets together",
     {"speed_range": _FAST, "lateral_offset_range": [-0.35, 0.35],
      "start_offset_range": [0.0, 1.5]}),
)

PAPER_ESTIMATION = {
    "collision": False,
    "yields": {"walker_0": True, "walker_1": False},
    "estimates": {"walker_0": 0, "walker_1": 1},
    "text": "A estimates B as level 0 and swerves to the left; B then estimates A as level 1 "
            "and keeps straight; no collision",
    "source": "section 5.3, Figure 8",
}
SPEC_ESTIMATION = {
    "exact": "spec: meeting exactly head-on, both decide at the same moments; a prototype had "
             "both estimate level 0 and both yield (no collision, level 2 never used)",
}

SIX_CASE1 = "estimating,estimating,level:1,level:1,level:1,level:0"


def experiments() -> list[Experiment]:
    """Every experiment of section 5, in the order the report prints them."""
    out = [
        Experiment(
            key="case1", group="cases", section="5.1 case 1",
            title="one level:1 walker (A) among two straight walkers (B crossing, C head-on)",
            scenario="paper_case1", policies="level:1,straight,straight",
            paper={"collision": False,
                   "yields": {"walker_0": True, "walker_1": False, "walker_2": False},
                   "text": "A passes behind B's back, then swerves right for C; predicted "
                           "paths of B and C are accurate; no collision",
                   "source": "section 5.1, Figures 5-6 (left)"}),
        Experiment(
            key="case2", group="cases", section="5.1 case 2",
            title="two primitive-driven (level:1) walkers head-on",
            scenario="head_on", policies="level:1,level:1",
            paper={"collision": True, "yields": {"walker_0": True, "walker_1": True},
                   "text": "A swerves left, B swerves right (each predicts the other keeps "
                           "straight); they collide",
                   "source": "section 5.1, Figures 5-6 (right)"},
            spec=spec_level_expectation(1, 1)),
    ]
    for a in LEVELS:
        for b in LEVELS:
            out.append(Experiment(
                key=f"levels_{a}_{b}", group="levels", section="5.2 level table",
                title=f"A level {a}, B level {b}, head-on", scenario="head_on",
                policies=f"level:{a},level:{b}", paper=paper_level_outcome(a, b),
                spec=spec_level_expectation(a, b)))
    for a, b in FIGURE7_PAIRS:
        out.append(Experiment(
            key=f"figure7_{a}_{b}", group="figure7", section="5.2 Figure 7",
            title=f"({a}-{b}) head-on", scenario="head_on", policies=f"level:{a},level:{b}",
            paper=paper_level_outcome(a, b), spec=spec_level_expectation(a, b)))
    for name, description, args in ESTIMATION_ENCOUNTERS:
        spec_text = SPEC_ESTIMATION.get(name)
        out.append(Experiment(
            key=f"estimation_{name}", group="estimation", section="5.3 estimation pair",
            title=f"two estimating walkers: {description}", scenario="head_on",
            policies="estimating", scenario_args=dict(args), paper=PAPER_ESTIMATION,
            spec=None if spec_text is None else {"text": spec_text,
                                                 "source": "docs/method.md, section 7"}))
    out += [
        Experiment(
            key="six_case1", group="six", section="5.3 six walkers, case 1",
            title="A, B estimating; C, D, E level 1; F level 0", scenario="six_agents",
            policies=SIX_CASE1,
            paper={"collision": False,
                   "text": "B predicts F straight and swerves right; A predicts C straight "
                           "and keeps straight, then stops for D; E swerves right for B; B "
                           "estimates E as level 1 and acts at level 2; A and B estimate "
                           "their targets correctly; collision-free",
                   "source": "section 5.3, Figure 9"}),
        Experiment(
            key="six_case2", group="six", section="5.3 six walkers, case 2",
            title="all six walkers estimating", scenario="six_agents", policies="estimating",
            paper={"collision": False, "collision_avoidance_rate": 1.0,
                   "estimation_accuracy": 0.82,
                   "text": "collision avoidance rate 1.0 (one run); correct estimation rate "
                           "0.82 (B took E for level 0 and stopped for a moment)",
                   "source": "section 5.3, Figure 10"},
            spec={"text": "paper's figures to beat: avoidance 1.0, estimation 0.82; 1.1 s "
                          "per decision on a 2.0 GHz CPU",
                  "source": "docs/method.md, section 7"}),
    ]
    return out


# -- the plan ---------------------------------------------------------------------------------

@dataclass
class Plan:
    experiments: list[Experiment]
    runs: dict[str, RunSpec]
    episodes: int
    seed: int
    max_cycles: int | None


def parse_groups(text: str | None) -> list[str]:
    return parse_only(text, GROUPS)


def plan(episodes: int, seed: int = 0, max_cycles: int | None = None,
         groups: Sequence[str] = GROUPS) -> Plan:
    """The experiments of ``groups`` and the distinct runs they need (shared runs run once):
    each experiment as this project's reference agents play it, and as the paper's method
    (``paper:`` entries) does."""
    chosen = [e for e in experiments() if e.group in groups]
    runs: dict[str, RunSpec] = {}
    for e in chosen:
        for key, policies, tag in ((e.run_key(), e.policies, ""),
                                   (e.paper_run_key(), e.paper_policies, " (paper: entries)")):
            if key not in runs:
                runs[key] = RunSpec(scenario=e.scenario, policies=policies, episodes=episodes,
                                    seed=seed, scenario_args=dict(e.scenario_args),
                                    max_cycles=max_cycles, label=f"{e.section}: {e.title}{tag}")
    return Plan(chosen, runs, episodes, seed, max_cycles)
