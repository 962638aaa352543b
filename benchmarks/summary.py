"""Summaries of finished runs: ``summary.json``, ``timing.json`` and the markdown tables.

Every summary is computed from the episodes sorted by index, so the numbers never depend on
the backend or the number of workers.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from .intervals import binary_summary
from .metrics import (
    BINARY_METRICS,
    METRIC_DEFINITIONS,
    OBSTACLE_METRICS,
    SCALAR_METRICS,
    aggregate,
    interval_kind,
)
from .runspec import RunSpec
from .seed_blocks import block_of
from .tables import format_table
from .yielding import (
    SEQUENCE_DEFINITION,
    YIELD_DEFINITION,
    estimate_leads,
    paper_sequence,
    yield_pattern,
)

N_BOOT = 1000
SUMMARY_METRICS: tuple[str, ...] = SCALAR_METRICS + ("level_estimation_accuracy",)
TABLE_METRICS: tuple[str, ...] = ("collision", "error", "success", "timeout", "time_to_goal",
                                  "path_length_ratio", "min_distance",
                                  "personal_space_intrusion", "level_estimation_accuracy")
PER_WALKER_RATES: tuple[str, ...] = ("yielded", "collided", "reached_goal")


def table_metrics(summaries: Sequence[dict[str, Any]]) -> tuple[str, ...]:
    """:data:`TABLE_METRICS`, with the obstacle metrics after ``collision`` when one of the
    ``metrics`` blocks of ``summaries`` gives them a value (a world with obstacles or doors)."""
    extra = tuple(m for m in OBSTACLE_METRICS if any(s.get(m) for s in summaries))
    return TABLE_METRICS[:1] + extra + TABLE_METRICS[1:]


def rate_interval(values: Sequence[float]) -> dict[str, Any] | None:
    """Mean and 95 % Wilson interval of a per-walker rate (yielded, collided, reached the
    goal), each 0 or 1 in an episode."""
    return binary_summary(values)


def interval_note(metrics: Sequence[str]) -> str:
    """The footnote of a table of ``metrics``: which interval each cell carries."""
    wilson = [m for m in metrics if m in BINARY_METRICS]
    rest = [m for m in metrics if m not in BINARY_METRICS]
    parts = []
    if wilson:
        parts.append(f"Wilson score interval for {', '.join(wilson)} (0 or 1 per episode)")
    if rest:
        parts.append("percentile bootstrap over episodes for "
                     + ("the others" if wilson else ", ".join(rest)))
    return "Cells read mean [95 % interval]: " + "; ".join(parts) + "."


def seed_text(seed: int) -> str:
    """``seed 1000003 (reporting block)``: a table header's seed and its block."""
    return f"seed {seed} ({block_of(int(seed))} block)"


def summarize(spec: RunSpec, episodes: dict[int, dict[str, Any]],
              entries: Sequence[str]) -> dict[str, Any]:
    """``summary.json`` of a run from its finished episodes (sorted by index).

    An episode ended by an exception counts in ``error`` and in no other metric, per-walker
    rate or yield pattern: what it did before it failed is no outcome of the policy.
    """
    ordered = [episodes[i] for i in sorted(episodes)]
    agg = aggregate([{"error": 1.0} if ep.get("error")
                     else {**(ep.get("metrics") or {}), "error": 0.0} for ep in ordered],
                    seed=spec.seed, n_boot=N_BOOT)
    metrics = {name: agg.get(name) for name in SUMMARY_METRICS}
    failed = [ep for ep in ordered if ep.get("error")]
    completed = [ep for ep in ordered if not ep.get("error")]
    agents = [a for ep in completed for a in (ep.get("agents") or {})]
    agents = list(dict.fromkeys(agents)) or [f"walker_{i}" for i in range(len(entries))]
    per_agent: dict[str, Any] = {}
    for k, agent in enumerate(agents):
        rows = [ep["agents"][agent] for ep in completed if agent in (ep.get("agents") or {})]
        counts = Counter(r["maneuver"] for r in rows)
        per_agent[agent] = {
            "policy": entries[k] if k < len(entries) else None,
            "yielded": rate_interval([float(r["yielded"]) for r in rows]),
            "maneuvers": {m: counts.get(m, 0) for m in
                          ("straight", "swerve_left", "swerve_right", "slow")},
            "collided": rate_interval([float(r["collided"]) for r in rows]),
            "reached_goal": rate_interval([float(r["reached_goal"]) for r in rows]),
        }
    patterns = Counter(yield_pattern(ep) for ep in completed if ep.get("agents"))
    sequences = [ep for ep in completed if ep.get("agents") and paper_sequence(ep)]
    outcomes = Counter((yield_pattern(ep), bool((ep.get("metrics") or {}).get("collision")))
                       for ep in completed if ep.get("agents"))
    errors = [{"index": ep["index"], "seed": ep["seed"],
               "message": _last_line(ep["error"])} for ep in failed]
    missing = [i for i in range(spec.episodes) if i not in episodes]
    return {
        "scenario": spec.scenario,
        "scenario_args": dict(spec.scenario_args),
        "policies": spec.policies,
        "label": spec.label,
        "agents": dict(zip(agents, entries, strict=False)),
        "episodes": len(ordered),
        "episodes_planned": int(spec.episodes),
        "missing": missing,
        "seed": int(spec.seed),
        "seed_block": block_of(int(spec.seed)),
        "max_cycles": spec.max_cycles,
        "metrics": metrics,
        "intervals": {**{name: interval_kind(name) for name in SUMMARY_METRICS},
                      **{f"per_agent/{rate}": "wilson" for rate in PER_WALKER_RATES},
                      "per_policy/success": "bootstrap",
                      "per_policy/collisions_per_agent": "bootstrap"},
        "per_policy": agg.get("per_policy", {}),
        "per_agent": per_agent,
        "yield_patterns": dict(sorted(patterns.items())),
        "yield_pattern_collisions": {
            p: {"episodes": patterns[p], "collisions": outcomes.get((p, True), 0)}
            for p in sorted(patterns)},
        "paper_sequence": {
            "episodes": len(sequences),
            "collisions": sum(bool((ep.get("metrics") or {}).get("collision"))
                              for ep in sequences)},
        "level_confusion": agg.get("level_confusion"),
        "estimate_lead": estimate_leads(completed),
        "errors": errors,
    }


def _last_line(text: str | None) -> str:
    lines = [ln for ln in (text or "").strip().splitlines() if ln.strip()]
    return lines[-1].strip() if lines else ""


def timing(episodes: dict[int, dict[str, Any]], elapsed: float,
           extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """``timing.json``: the wall-clock side of a run, kept out of ``summary.json``."""
    ordered = [episodes[i] for i in sorted(episodes)]
    walls = np.asarray([ep.get("wall_s") or 0.0 for ep in ordered], dtype=float)
    agg = aggregate([ep.get("metrics") or {} for ep in ordered], n_boot=1)
    return {
        "session_wall_s": round(elapsed, 3),
        "episode_wall_s": {"mean": float(walls.mean()) if walls.size else None,
                           "max": float(walls.max()) if walls.size else None,
                           "total": float(walls.sum())},
        "steps": int(sum(ep.get("steps") or 0 for ep in ordered)),
        "decision_latency_ms": agg.get("decision_latency_ms", {}),
        **(extra or {}),
    }


def summary_markdown(summary: dict[str, Any]) -> str:
    """``summary.md``: the run's tables, with what every number means."""
    title = summary.get("label") or f"{summary['scenario']} - {summary['policies']}"
    args = summary.get("scenario_args") or {}
    lines = [f"# {title}", "",
             f"Scenario `{summary['scenario']}`" + (f" with `{json.dumps(args)}`" if args else "")
             + f", policies `{summary['policies']}`, {summary['episodes']} episodes"
             + (f" of {summary['episodes_planned']}" if summary["missing"] else "")
             + f", {seed_text(summary['seed'])}.", ""]
    columns = table_metrics([summary["metrics"]])
    lines += [format_table([(summary["policies"], summary["metrics"])], columns), ""]
    lines += ["## Per walker", "", "| walker | policy | yielded | straight / left / right / "
              "slow | collided | reached goal |", "|---|---|---|---|---|---|"]
    for agent, row in summary["per_agent"].items():
        m = row["maneuvers"]
        lines.append(f"| {agent} | `{row['policy']}` | {_fmt(row['yielded'])} | "
                     f"{m['straight']} / {m['swerve_left']} / {m['swerve_right']} / "
                     f"{m['slow']} | {_fmt(row['collided'])} | {_fmt(row['reached_goal'])} |")
    lines += ["", "## Who yielded", "", "| yielded | episodes | of which collided |",
              "|---|---|---|"]
    for pattern, row in summary["yield_pattern_collisions"].items():
        lines.append(f"| {pattern} | {row['episodes']} | {row['collisions']} |")
    sequence = summary.get("paper_sequence")
    if sequence is not None:
        lines += ["", f"The paper's sequence (one yields; the other, seeing it, keeps straight):"
                      f" {sequence['episodes']} episodes, of which {sequence['collisions']} "
                      "collided."]
    lead = summary.get("estimate_lead") or {}
    if lead.get("encounters"):
        q = lead.get("quantiles_s") or {}
        lines += ["", f"First estimate of the closest-approach partner before that approach: "
                      f"{lead['before_approach']:.0%} of {lead['encounters']} encounters "
                      f"({lead['without_estimate']} without an estimate); lead time s, "
                      "5/25/50/75/95 %: " + " / ".join(f"{v:g}" for v in q.values())]
    if len(summary["per_policy"]) > 1:
        lines += ["", "## Per policy", "",
                  format_table([(name, row) for name, row in summary["per_policy"].items()],
                               ("success", "collisions_per_agent")), ""]
    if summary.get("level_confusion"):
        conf = summary["level_confusion"]
        lines += ["", "## Level estimates (rows: true level, columns: estimated)", "",
                  "| | " + " | ".join(str(x) for x in conf["labels"]) + " |",
                  "|---|" + "---|" * len(conf["labels"])]
        for label, row in zip(conf["labels"], conf["matrix"], strict=True):
            lines.append(f"| {label} | " + " | ".join(str(x) for x in row) + " |")
    if summary["errors"]:
        lines += ["", "## Errors", ""]
        lines += [f"- episode {e['index']} (seed {e['seed']}): {e['message']}"
                  for e in summary["errors"]]
    if summary["missing"]:
        lines += ["", f"Missing episodes (resume the run to play them): {summary['missing']}"]
    lines += ["", "## Definitions", "", f"- **yielded**: {YIELD_DEFINITION}"]
    lines += [f"- **{name}**: {METRIC_DEFINITIONS[name]}" for name in SUMMARY_METRICS
              if name in METRIC_DEFINITIONS]
    lines += ["", interval_note(columns) + " Per-walker rates: Wilson; per-policy "
              "rates: bootstrap.", ""]
    return "\n".join(lines)


def _fmt(stat: dict[str, Any] | None) -> str:
    if not stat:
        return "-"
    lo, hi = stat["ci95"]
    return f"{stat['mean']:.2f} [{lo:.2f}, {hi:.2f}]"


def compare_report(states) -> tuple[str, dict[str, Any]]:
    """The compare table (markdown) and ``compare.json`` from finished runs."""
    rows = [(s.spec.label or s.spec.name, s.summary["metrics"]) for s in states]
    first = states[0].summary
    columns = table_metrics([row for _, row in rows])
    lines = [f"# Compare: {first['episodes_planned']} episodes per row, "
             f"{seed_text(first['seed'])}",
             "", format_table(rows, columns)]
    mixed = [s for s in states if len(s.summary["per_policy"]) > 1]
    if mixed:
        per = [(f"{s.spec.label} · `{name}`", row) for s in mixed
               for name, row in s.summary["per_policy"].items()]
        lines += ["", "## Mixed crowds, per policy", "",
                  format_table(per, ("success", "collisions_per_agent"))]
    two = [s for s in states if len(s.summary["per_agent"]) == 2]
    if two:
        lines += ["", "## Who yielded (two-walker scenarios)", "",
                  "| | walker_0 yielded | walker_1 yielded | patterns | the paper's sequence |",
                  "|---|---|---|---|---|"]
        for s in two:
            cells = []
            for row in s.summary["per_agent"].values():
                y = row["yielded"]
                cells.append("-" if y is None else f"{y['mean']:.2f}")
            patterns = ", ".join(f"{p}: {n}" for p, n in s.summary["yield_patterns"].items())
            sequence = s.summary.get("paper_sequence")
            seq = "-" if sequence is None else str(sequence["episodes"])
            lines.append(f"| {s.spec.label} | {cells[0]} | {cells[1]} | {patterns} | {seq} |")
    lines += ["", "## Definitions", "", f"- **yielded**: {YIELD_DEFINITION}"]
    if two:
        lines += [f"- **the paper's sequence**: {SEQUENCE_DEFINITION}"]
    lines += [f"- **{name}**: {METRIC_DEFINITIONS[name]}" for name in SUMMARY_METRICS
              if name in METRIC_DEFINITIONS]
    lines += ["", interval_note(columns)]
    data = {"rows": [{"label": s.spec.label, "scenario": s.spec.scenario,
                      "policies": s.spec.policies, "directory": str(s.directory),
                      "summary": s.summary} for s in states]}
    return "\n".join(lines), data
