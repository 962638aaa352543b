"""``paper.md`` and ``paper.json``: each experiment of section 5 measured, beside the paper."""

from __future__ import annotations

from typing import Any

from .ablation import paper_spec
from .metrics import METRIC_DEFINITIONS
from .paper import (
    LEVELS,
    PAPER_ESTIMATION,
    ROLES,
    Experiment,
    Plan,
    paper_level_outcome,
    run_key,
    spec_level_expectation,
)
from .summary import SUMMARY_METRICS, interval_note, seed_text
from .yielding import SEQUENCE_DEFINITION, YIELD_DEFINITION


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
    # Only a walker that estimates levels can show the sequence (see yielding).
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
             f"{plan.episodes} seeded episodes per run, {seed_text(plan.seed)}; rates are means "
             "over episodes with 95 % intervals (Wilson for collision, bootstrap for the "
             "others). Walkers A, B, ... are walker_0, walker_1, ...; the paper ran each "
             "situation once, so its outcome is one event beside our rate. Each experiment "
             "runs twice: with this project's reference agents (the default) and with the "
             "method as the paper publishes it (`paper:` entries, docs/method.md), on the same "
             "seeds.", ""]
    data: dict[str, Any] = {"episodes": plan.episodes, "seed": plan.seed,
                            "max_cycles": plan.max_cycles, "experiments": []}

    def summary_of(e: Experiment):
        return summaries.get(e.run_key())

    def paper_summary_of(e: Experiment):
        return summaries.get(e.paper_run_key())

    for e in plan.experiments:
        data["experiments"].append({
            "key": e.key, "group": e.group, "section": e.section, "title": e.title,
            "run": f"runs/{e.run_key()}", "scenario": e.scenario,
            "scenario_args": e.scenario_args, "policies": e.policies, "paper": e.paper,
            "spec": e.spec, "measured": _measured(summary_of(e)),
            "paper_run": f"runs/{e.paper_run_key()}", "paper_policies": e.paper_policies,
            "measured_paper": _measured(paper_summary_of(e))})

    if "cases" in by_group:
        lines += ["## 5.1 Interaction synthesis (Figures 5 and 6)", "",
                  "| case | policies | collision | who yielded (share of episodes) | paper |",
                  "|---|---|---|---|---|"]
        for e in by_group["cases"]:
            for policies, s in ((e.policies, summary_of(e)),
                                (e.paper_policies, paper_summary_of(e))):
                lines.append(f"| {e.section}: {e.title} | `{policies}` | "
                             f"{_pct(_stat(s, 'collision'))} | {_patterns(s)} | "
                             f"{_paper_outcome(e.paper)} |")
        lines.append("")

    if "levels" in by_group:
        table = level_table(plan, summaries)
        paper_table = level_table(plan, summaries, paper=True)
        data["level_table"], data["level_table_paper"] = table, paper_table
        lines += ["## 5.2 Level table, head-on (Table 1)", ""]
        for heading, t in (("the reference agents (default)", table),
                           ("the paper's method (`paper:level:K` entries)", paper_table)):
            lines += [f"Measured collision rate, and how often A and B yielded, per pair of "
                      f"levels (rows: A's level, columns: B's level), {heading}:", ""]
            lines += _level_rows(t) + [""]
        lines += ["The paper (Figure 7 for (0,0), (1,0), (1,1), (2,1); the odd/even rule "
                  "of Table 1 elsewhere), and the spec's prototype collision rate where "
                  "docs/method.md gives one:", "",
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
                  "| pair | agents | collision | A maneuvers | B maneuvers | paper | spec |",
                  "|---|---|---|---|---|---|---|"]
        for e in by_group["figure7"]:
            spec = e.spec["text"] if e.spec else "-"
            if e.spec and e.spec.get("prototype_collision") is not None:
                spec = f"prototype {e.spec['prototype_collision']:.0%} collisions; " + spec
            for agents, s in (("default", summary_of(e)), ("`paper:`", paper_summary_of(e))):
                lines.append(f"| {e.title} | {agents} | {_pct(_stat(s, 'collision'))} | "
                             f"{_maneuvers(s, 'walker_0')} | {_maneuvers(s, 'walker_1')} | "
                             f"{_paper_outcome(e.paper)} | {spec} |")
        lines.append("")

    if "estimation" in by_group:
        lines += ["## 5.3 Two estimating walkers head-on (Figure 8)", "",
                  f"Paper: {_paper_outcome(PAPER_ESTIMATION)} ({PAPER_ESTIMATION['source']}).",
                  "", "| encounter | agents | collision | estimation accuracy | who yielded "
                  "(share, collisions) | first estimate before the closest approach "
                  "(lead time s, median [5 %, 95 %]) |", "|---|---|---|---|---|---|"]
        for e in by_group["estimation"]:
            for agents, s in (("default", summary_of(e)), ("`paper:`", paper_summary_of(e))):
                lines.append(f"| {e.title} | {agents} | {_pct(_stat(s, 'collision'))} | "
                             f"{_pct(_stat(s, 'level_estimation_accuracy'))} | "
                             f"{_patterns(s)} | {estimate_lead_text(s)} |")
        notes = [e.spec["text"] for e in by_group["estimation"] if e.spec]
        lines += [""] + [f"Note: {n}." for n in notes] + [""]

    if "six" in by_group:
        lines += ["## 5.3 Six walkers (Figures 9 and 10)", "",
                  "| case | policies | collision avoidance | success | estimation accuracy | "
                  "A / B maneuvers | paper |", "|---|---|---|---|---|---|---|"]
        for e in by_group["six"]:
            paper = _paper_outcome(e.paper)
            if "estimation_accuracy" in e.paper:
                paper += (f" (avoidance {e.paper['collision_avoidance_rate']:.2f}, "
                          f"estimation {e.paper['estimation_accuracy']:.2f})")
            for policies, s in ((e.policies, summary_of(e)),
                                (e.paper_policies, paper_summary_of(e))):
                lines.append(f"| {e.section}: {e.title} | `{policies}` | "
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
    lines += [f"- **{name}**: {METRIC_DEFINITIONS[name]}" for name in SUMMARY_METRICS
              if name in METRIC_DEFINITIONS]
    lines += ["", interval_note(("collision", "success", "level_estimation_accuracy")),
              "", "Each run's directory under runs/ holds its config.json, episodes.jsonl, "
              "summary.json and summary.md."]
    return "\n".join(lines), data


def estimate_lead_text(summary: dict[str, Any] | None) -> str:
    """``"100 % (0.44 [0.37, 0.54])"``: the share of encounters whose first estimate came
    before the closest approach, and the lead time's median and 5-95 % range; "-" without."""
    lead = (summary or {}).get("estimate_lead") or {}
    if not lead.get("encounters"):
        return "-"
    q = lead.get("quantiles_s")
    spread = f" ({q['p50']:g} [{q['p05']:g}, {q['p95']:g}])" if q else ""
    return f"{lead['before_approach']:.0%}{spread}"


def _measured(s: dict[str, Any] | None) -> dict[str, Any] | None:
    if s is None:
        return None
    return {
        "collision": _stat(s, "collision"),
        "collision_avoidance": _avoidance(_stat(s, "collision")),
        "success": _stat(s, "success"),
        "error": _stat(s, "error"),
        "level_estimation_accuracy": _stat(s, "level_estimation_accuracy"),
        "estimate_lead": s.get("estimate_lead"),
        "yielded": {a: row["yielded"] for a, row in s["per_agent"].items()},
        "maneuvers": {a: row["maneuvers"] for a, row in s["per_agent"].items()},
        "yield_patterns": s["yield_pattern_collisions"],
        "errors": len(s["errors"]),
    }


def _level_rows(table: dict[str, Any]) -> list[str]:
    lines = ["| A \\ B | " + " | ".join(str(b) for b in LEVELS) + " |",
             "|---|" + "---|" * len(LEVELS)]
    for a in LEVELS:
        cells = []
        for b in LEVELS:
            c, ya, yb = (table[k][a][b] for k in ("collision", "yield_A", "yield_B"))
            cells.append("-" if c is None else
                         f"{c:.0%} (A {ya:.0%}, B {yb:.0%})" if ya is not None
                         else f"{c:.0%}")
        lines.append(f"| **{a}** | " + " | ".join(cells) + " |")
    return lines


def level_table(plan: Plan, summaries: dict[str, dict[str, Any]],
                paper: bool = False) -> dict[str, Any]:
    """5 x 5 lists (None where not run) of collision and yield rates, and the paper's rule;
    with ``paper``, of the ``paper:level:K`` runs."""
    n = len(LEVELS)
    table: dict[str, Any] = {k: [[None] * n for _ in range(n)]
                             for k in ("collision", "yield_A", "yield_B")}
    table["paper_collision"] = [[paper_level_outcome(a, b)["collision"] for b in LEVELS]
                                for a in LEVELS]
    for a in LEVELS:
        for b in LEVELS:
            policies = f"level:{a},level:{b}"
            s = summaries.get(run_key("head_on", paper_spec(policies) if paper else policies, {}))
            if s is None:
                continue
            c = _stat(s, "collision")
            table["collision"][a][b] = None if c is None else c["mean"]
            for name, agent in (("yield_A", "walker_0"), ("yield_B", "walker_1")):
                y = _yield_rate(s, agent)
                table[name][a][b] = None if y is None else y["mean"]
    return table
