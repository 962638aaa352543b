"""The experiments of the paper's section 5, as data, and their report beside the paper's outcomes.

Takano, Jodan and Nakamura (2015), "Recursive process of motion recognition and generation for
action-based interaction", section 5 (text at ``shared/paper/``), read with the project's spec
(``shared/spec/ALGORITHM.md`` sections 5-7, which stands where the two disagree):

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
from pathlib import Path
from typing import Any

import numpy as np

from .harness import (
    SEQUENCE_DEFINITION,
    SUMMARY_METRICS,
    YIELD_DEFINITION,
    BenchmarkError,
    RunSpec,
    load_episodes,
    read_json,
)

GROUPS: tuple[str, ...] = ("cases", "levels", "figure7", "estimation", "six")
LEVELS = range(5)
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


def run_key(scenario: str, policies: str, scenario_args: dict[str, Any]) -> str:
    """Directory name of a run; experiments that are the same run share it."""
    parts = [scenario, policies.replace(":", "").replace(",", "-")]
    for key, value in sorted(scenario_args.items()):
        parts.append(f"{key}={json.dumps(value, separators=(',', ''))}")
    text = "__".join(parts)
    return "".join(c if c.isalnum() or c in "-_=." else "_" for c in text)


# -- what the paper reports -------------------------------------------------------------------
# ``collision``: the outcome the paper reports (True/False) for its single run; ``yields``:
# what each walker did there, in the terms of harness.yield_analysis; ``text``: the paper's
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


# ALGORITHM.md section 5: collision rates a prototype of this project measured with 100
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
    return {"prototype_collision": rate, "text": note or "ALGORITHM.md section 5 prototype",
            "source": "ALGORITHM.md section 5"}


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
# The spec (section 7) asks for asymmetric encounters beside the exactly symmetric one; speeds
# are set around head_on's own default so that only the asymmetry changes.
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
                                                 "source": "ALGORITHM.md section 7"}))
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
                  "source": "ALGORITHM.md section 7"}),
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
    if not text:
        return list(GROUPS)
    groups = [g.strip() for g in text.split(",") if g.strip()]
    unknown = [g for g in groups if g not in GROUPS]
    if unknown or not groups:
        raise BenchmarkError(f"--only: unknown group(s) {unknown}; choose from "
                             f"{', '.join(GROUPS)}")
    return list(dict.fromkeys(groups))


def plan(episodes: int, seed: int = 0, max_cycles: int | None = None,
         groups: Sequence[str] = GROUPS) -> Plan:
    """The experiments of ``groups`` and the distinct runs they need (shared runs run once)."""
    chosen = [e for e in experiments() if e.group in groups]
    runs: dict[str, RunSpec] = {}
    for e in chosen:
        key = e.run_key()
        if key not in runs:
            runs[key] = RunSpec(scenario=e.scenario, policies=e.policies, episodes=episodes,
                                seed=seed, scenario_args=dict(e.scenario_args),
                                max_cycles=max_cycles, label=f"{e.section}: {e.title}")
    return Plan(chosen, runs, episodes, seed, max_cycles)


# -- the report -------------------------------------------------------------------------------

def _stat(summary: dict[str, Any] | None, metric: str) -> dict[str, Any] | None:
    return None if summary is None else summary["metrics"].get(metric)


def _pct(stat: dict[str, Any] | None, ci: bool = True) -> str:
    if not stat or stat.get("mean") is None:
        return "-"
    if not ci:
        return f"{stat['mean']:.0%}"
    lo, hi = stat["ci95"]
    return f"{stat['mean']:.0%} [{lo:.0%}, {hi:.0%}]"


def _avoidance(stat: dict[str, Any] | None) -> dict[str, Any] | None:
    if not stat or stat.get("mean") is None:
        return None
    lo, hi = stat["ci95"]
    return {"mean": 1.0 - stat["mean"], "ci95": [1.0 - hi, 1.0 - lo], "n": stat["n"]}


def _yield_rate(summary: dict[str, Any] | None, agent: str) -> dict[str, Any] | None:
    if summary is None or agent not in summary["per_agent"]:
        return None
    return summary["per_agent"][agent]["yielded"]


def _maneuvers(summary: dict[str, Any] | None, agent: str) -> str:
    if summary is None or agent not in summary["per_agent"]:
        return "-"
    m = summary["per_agent"][agent]["maneuvers"]
    return f"{m['straight']}/{m['swerve_left']}/{m['swerve_right']}/{m['slow']}"


def _patterns(summary: dict[str, Any] | None) -> str:
    if summary is None or not summary["yield_pattern_collisions"]:
        return "-"
    total = max(1, summary["episodes"])
    parts = []
    for pattern, row in sorted(summary["yield_pattern_collisions"].items(),
                               key=lambda kv: -kv[1]["episodes"]):
        name = "+".join(ROLES[int(a.split("_")[1])] if a.startswith("walker_") else a
                        for a in pattern.split("+")) if pattern != "none" else "none"
        parts.append(f"{name} {row['episodes'] / total:.0%} ({row['collisions']} coll.)")
    text = ", ".join(parts)
    sequence = summary.get("paper_sequence")
    # Only a walker that estimates levels can show the sequence (see harness).
    if sequence is not None and "estimating" in summary["policies"]:
        text += f"; the paper's sequence {sequence['episodes'] / total:.0%}"
    return text


def _paper_outcome(paper: dict[str, Any]) -> str:
    coll = paper.get("collision")
    head = "collision" if coll else "no collision" if coll is not None else ""
    return f"**{head}**: {paper['text']}" if head else paper["text"]


def report(plan: Plan, summaries: dict[str, dict[str, Any]]) -> tuple[str, dict[str, Any]]:
    """``paper.md`` and ``paper.json``: each experiment's measurements beside the paper's."""
    by_group: dict[str, list[Experiment]] = {}
    for e in plan.experiments:
        by_group.setdefault(e.group, []).append(e)
    lines = ["# The paper's section 5, measured",
             "",
             f"{plan.episodes} seeded episodes per run (seed {plan.seed}); rates are means over "
             "episodes with 95 % bootstrap intervals. Walkers A, B, ... are walker_0, "
             "walker_1, ...; the paper ran each situation once, so its outcome is one event "
             "beside our rate.", ""]
    data: dict[str, Any] = {"episodes": plan.episodes, "seed": plan.seed,
                            "max_cycles": plan.max_cycles, "experiments": []}

    def summary_of(e: Experiment):
        return summaries.get(e.run_key())

    for e in plan.experiments:
        s = summary_of(e)
        data["experiments"].append({
            "key": e.key, "group": e.group, "section": e.section, "title": e.title,
            "run": f"runs/{e.run_key()}", "scenario": e.scenario,
            "scenario_args": e.scenario_args, "policies": e.policies, "paper": e.paper,
            "spec": e.spec,
            "measured": None if s is None else {
                "collision": _stat(s, "collision"),
                "collision_avoidance": _avoidance(_stat(s, "collision")),
                "success": _stat(s, "success"),
                "level_estimation_accuracy": _stat(s, "level_estimation_accuracy"),
                "yielded": {a: row["yielded"] for a, row in s["per_agent"].items()},
                "maneuvers": {a: row["maneuvers"] for a, row in s["per_agent"].items()},
                "yield_patterns": s["yield_pattern_collisions"],
                "errors": len(s["errors"]),
            }})

    if "cases" in by_group:
        lines += ["## 5.1 Interaction synthesis (Figures 5 and 6)", "",
                  "| case | policies | collision | who yielded (share of episodes) | paper |",
                  "|---|---|---|---|---|"]
        for e in by_group["cases"]:
            s = summary_of(e)
            lines.append(f"| {e.section}: {e.title} | `{e.policies}` | "
                         f"{_pct(_stat(s, 'collision'))} | {_patterns(s)} | "
                         f"{_paper_outcome(e.paper)} |")
        lines.append("")

    if "levels" in by_group:
        table = level_table(plan, summaries)
        data["level_table"] = table
        lines += ["## 5.2 Level table, head-on (Table 1)", "",
                  "Measured collision rate, and how often A and B yielded, per pair of levels "
                  "(rows: A's level, columns: B's level):", "",
                  "| A \\ B | " + " | ".join(str(b) for b in LEVELS) + " |",
                  "|---|" + "---|" * len(LEVELS)]
        for a in LEVELS:
            cells = []
            for b in LEVELS:
                c, ya, yb = (table[k][a][b] for k in ("collision", "yield_A", "yield_B"))
                cells.append("-" if c is None else
                             f"{c:.0%} (A {ya:.0%}, B {yb:.0%})" if ya is not None
                             else f"{c:.0%}")
            lines.append(f"| **{a}** | " + " | ".join(cells) + " |")
        lines += ["", "The paper (Figure 7 for (0,0), (1,0), (1,1), (2,1); the odd/even rule "
                  "of Table 1 elsewhere), and the spec's prototype collision rate where "
                  "ALGORITHM.md gives one:", "",
                  "| A \\ B | " + " | ".join(str(b) for b in LEVELS) + " |",
                  "|---|" + "---|" * len(LEVELS)]
        for a in LEVELS:
            cells = []
            for b in LEVELS:
                p = paper_level_outcome(a, b)
                who = [r for r, agent in (("A", "walker_0"), ("B", "walker_1"))
                       if p["yields"][agent]]
                cell = ("collide" if p["collision"] else "pass") + \
                    f", yields: {'+'.join(who) or 'none'}"
                spec = spec_level_expectation(a, b)
                if spec and spec["prototype_collision"] is not None:
                    cell += f"; spec {spec['prototype_collision']:.0%}"
                cells.append(cell)
            lines.append(f"| **{a}** | " + " | ".join(cells) + " |")
        lines.append("")

    if "figure7" in by_group:
        lines += ["## 5.2 The four pairs of Figure 7", "",
                  "Maneuvers before the closest approach, counted over episodes as "
                  "straight/left/right/slow.", "",
                  "| pair | collision | A maneuvers | B maneuvers | paper | spec |",
                  "|---|---|---|---|---|---|"]
        for e in by_group["figure7"]:
            s = summary_of(e)
            spec = e.spec["text"] if e.spec else "-"
            if e.spec and e.spec.get("prototype_collision") is not None:
                spec = f"prototype {e.spec['prototype_collision']:.0%} collisions; " + spec
            lines.append(f"| {e.title} | {_pct(_stat(s, 'collision'))} | "
                         f"{_maneuvers(s, 'walker_0')} | {_maneuvers(s, 'walker_1')} | "
                         f"{_paper_outcome(e.paper)} | {spec} |")
        lines.append("")

    if "estimation" in by_group:
        lines += ["## 5.3 Two estimating walkers head-on (Figure 8)", "",
                  f"Paper: {_paper_outcome(PAPER_ESTIMATION)} ({PAPER_ESTIMATION['source']}).",
                  "", "| encounter | collision | estimation accuracy | who yielded (share, "
                  "collisions) |", "|---|---|---|---|"]
        for e in by_group["estimation"]:
            s = summary_of(e)
            lines.append(f"| {e.title} | {_pct(_stat(s, 'collision'))} | "
                         f"{_pct(_stat(s, 'level_estimation_accuracy'))} | {_patterns(s)} |")
        notes = [e.spec["text"] for e in by_group["estimation"] if e.spec]
        lines += [""] + [f"Note: {n}." for n in notes] + [""]

    if "six" in by_group:
        lines += ["## 5.3 Six walkers (Figures 9 and 10)", "",
                  "| case | policies | collision avoidance | success | estimation accuracy | "
                  "A / B maneuvers | paper |", "|---|---|---|---|---|---|---|"]
        for e in by_group["six"]:
            s = summary_of(e)
            paper = _paper_outcome(e.paper)
            if "estimation_accuracy" in e.paper:
                paper += (f" (avoidance {e.paper['collision_avoidance_rate']:.2f}, "
                          f"estimation {e.paper['estimation_accuracy']:.2f})")
            lines.append(f"| {e.section}: {e.title} | `{e.policies}` | "
                         f"{_pct(_avoidance(_stat(s, 'collision')))} | "
                         f"{_pct(_stat(s, 'success'))} | "
                         f"{_pct(_stat(s, 'level_estimation_accuracy'))} | "
                         f"{_maneuvers(s, 'walker_0')} / {_maneuvers(s, 'walker_1')} | "
                         f"{paper} |")
        lines.append("")

    errors = {k: len(s["errors"]) for k, s in summaries.items() if s and s["errors"]}
    if errors:
        lines += ["## Errors", "", "Episodes ended by an exception (tracebacks in each run's "
                  "episodes.jsonl): " + ", ".join(f"{k}: {n}" for k, n in errors.items()), ""]
    lines += ["## Definitions", "", f"- **yielded**: {YIELD_DEFINITION}",
              f"- **the paper's sequence**: {SEQUENCE_DEFINITION}",
              "- **collision avoidance**: 1 - collision rate (share of episodes without any "
              "collision), the paper's 'rate of the collision avoidance'."]
    from .metrics import METRIC_DEFINITIONS

    lines += [f"- **{name}**: {METRIC_DEFINITIONS[name]}" for name in SUMMARY_METRICS
              if name in METRIC_DEFINITIONS]
    lines += ["", "Each run's directory under runs/ holds its config.json, episodes.jsonl, "
              "summary.json and summary.md."]
    return "\n".join(lines), data


def level_table(plan: Plan, summaries: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """5 x 5 lists (None where not run) of collision and yield rates, and the paper's rule."""
    n = len(LEVELS)
    table: dict[str, Any] = {k: [[None] * n for _ in range(n)]
                             for k in ("collision", "yield_A", "yield_B")}
    table["paper_collision"] = [[paper_level_outcome(a, b)["collision"] for b in LEVELS]
                                for a in LEVELS]
    for a in LEVELS:
        for b in LEVELS:
            s = summaries.get(run_key("head_on", f"level:{a},level:{b}", {}))
            if s is None:
                continue
            c = _stat(s, "collision")
            table["collision"][a][b] = None if c is None else c["mean"]
            for name, agent in (("yield_A", "walker_0"), ("yield_B", "walker_1")):
                y = _yield_rate(s, agent)
                table[name][a][b] = None if y is None else y["mean"]
    return table


# -- plots ------------------------------------------------------------------------------------

def _representative(episodes: dict[int, dict[str, Any]]) -> int | None:
    """The first episode with the run's most common collision outcome."""
    order = [i for i in sorted(episodes) if episodes[i].get("record")]
    if not order:
        return None
    hits = [bool((episodes[i].get("metrics") or {}).get("collision")) for i in order]
    common = sum(hits) * 2 >= len(hits)
    return next(i for i, h in zip(order, hits, strict=True) if h == common)


def plot_paper(directory: Path, n_episodes: int = 2) -> list[Path]:
    """The paper's figures from a ``paper`` directory: trajectories of a representative
    episode of each experiment (Figures 6-10 style) and the level-table heat map."""
    from .plots import episode_title, level_heatmap, trajectory_png, wrap_title

    directory = Path(directory)
    config = read_json(directory / "config.json")
    the_plan = plan(episodes=config["episodes"], seed=config["seed"],
                    max_cycles=config.get("max_cycles"), groups=config["groups"])
    summaries = {}
    for key in the_plan.runs:
        path = directory / "runs" / key / "summary.json"
        if path.exists():
            summaries[key] = read_json(path)
    out: list[Path] = []
    plots = directory / "plots"
    if "levels" in config["groups"]:
        table = level_table(the_plan, summaries)

        def grid(name):
            return np.array([[np.nan if v is None else v for v in row] for row in table[name]],
                            dtype=float)

        if np.isfinite(grid("collision")).any():
            out.append(level_heatmap(grid("collision"), plots / "level_table.png",
                                     grid("yield_A"), grid("yield_B"),
                                     paper_collision=np.array(table["paper_collision"]),
                                     title=f"head-on collision rate, {the_plan.episodes} "
                                           "episodes per cell"))
    figure = {"cases": "figure6", "figure7": "figure7", "estimation": "figure8",
              "six": "figure9-10"}
    for e in the_plan.experiments:
        if e.group not in figure:
            continue
        run = directory / "runs" / e.run_key()
        episodes = load_episodes(run / "episodes.jsonl")
        index = _representative(episodes)
        if index is None:
            continue
        ep = episodes[index]
        summary = summaries.get(e.run_key()) or {"label": e.title, "scenario": e.scenario,
                                                 "policies": e.policies}
        agents = ep["record"]["agents"]
        names = ep["record"].get("policy_names", {})
        roles = {a: ROLES[k] if k < len(ROLES) else a for k, a in enumerate(agents)}
        labels = [f"{roles[a]} ({names.get(a, '?')})" for a in agents]
        paper = "paper: " + ("collision" if e.paper.get("collision") else "no collision")
        title = episode_title({**summary, "label": f"{e.section}: {e.title}"}, ep, roles)
        title = title.replace("\n", f" [{paper}]\n", 1)
        name = e.key if e.key.startswith(figure[e.group]) else f"{figure[e.group]}_{e.key}"
        out.append(trajectory_png(ep, plots / f"{name}.png",
                                  title=wrap_title(title), labels=labels))
    return out
