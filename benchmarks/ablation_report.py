"""``ablation.md`` and ``ablation.json``: one row per configuration, one column group per scene.

Each scene group (a scenario, its SPEC and its arguments) reports collision, success, error,
level-estimation accuracy and the decision latency of its reasoning walkers; a configuration
that does not apply to a group (remembered responses for fixed levels) leaves its cells empty.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from policies.spec import split_entry

from .ablation import ADDITIONS, reasons
from .metrics import METRIC_DEFINITIONS
from .seed_blocks import block_of
from .summary import interval_note
from .tables import format_table

GROUP_METRICS: tuple[str, ...] = ("collision", "success", "error", "level_estimation_accuracy")
LATENCY = "decision_latency_ms"
LATENCY_DEFINITION = ("Wall-clock time of the act calls at which a reasoning walker (level >= 1 "
                      "or estimating) decided, median and 95th percentile over the sampled "
                      "decisions of all episodes (ms); it depends on the machine and its load.")


def reasoning_latency(episodes: dict[int, dict[str, Any]]) -> dict[str, Any] | None:
    """Median and 95th percentile of the sampled decision latencies of reasoning walkers."""
    pooled: list[float] = []
    for ep in episodes.values():
        if ep.get("error"):
            continue
        for name, values in ((ep.get("metrics") or {}).get("latency_ms") or {}).items():
            if reasons(split_entry(name)[0], paper=True):
                pooled.extend(v for v in values if v is not None)
    if not pooled:
        return None
    v = np.asarray(pooled, dtype=float)
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "n": int(v.size)}


def report(groups: Sequence[dict[str, Any]], episodes: int, seed: int) -> tuple[str, dict]:
    """The ablation table from finished runs.

    ``groups``: one dict per scene group with ``key``, ``scenario``, ``policies``,
    ``scenario_args`` and ``rows``, a list of ``{"label", "spec", "summary", "latency"}``.
    """
    order = ["default", *(f"-{a}" for a in ADDITIONS), "paper"]
    labels = sorted(dict.fromkeys(row["label"] for g in groups for row in g["rows"]),
                    key=lambda label: order.index(label) if label in order else len(order))
    columns = [f"{g['key']} {m}" for g in groups for m in (*GROUP_METRICS, LATENCY)]
    table_rows = []
    for label in labels:
        cells: dict[str, Any] = {}
        for g in groups:
            row = next((r for r in g["rows"] if r["label"] == label), None)
            if row is None:
                continue
            for m in GROUP_METRICS:
                cells[f"{g['key']} {m}"] = (row["summary"] or {}).get("metrics", {}).get(m)
            cells[f"{g['key']} {LATENCY}"] = row["latency"]
        table_rows.append((label, cells))
    lines = [f"# Ablation: {episodes} episodes per row and group, seed {seed} "
             f"({block_of(seed)} block)", "",
             "Rows: `default` is the reference agents as shipped; `-X` is the default with only "
             "the addition X switched off; `paper` is the method as the paper publishes it "
             "(`paper:` entries). Every row of a group plays the same seeds.", "",
             "## Groups", ""]
    for g in groups:
        args = g.get("scenario_args") or {}
        lines.append(f"- **{g['key']}**: scenario `{g['scenario']}`"
                     + (f" with `{args}`" if args else "") + f", default SPEC `{g['policies']}`")
    lines += ["", "## Table", "", format_table(table_rows, columns), "", "## Configurations", ""]
    for g in groups:
        lines += [f"### {g['key']}", ""]
        lines += [f"- `{r['label']}`: `{r['spec']}`" for r in g["rows"]]
        lines.append("")
    errors = [(g["key"], r["label"], r["summary"]["errors"]) for g in groups for r in g["rows"]
              if r["summary"] and r["summary"]["errors"]]
    if errors:
        lines += ["## Errors", ""]
        lines += [f"- {key} `{label}`: {len(errs)} episode(s), e.g. {errs[0]['message']}"
                  for key, label, errs in errors]
        lines.append("")
    lines += ["## Definitions", ""]
    lines += [f"- **{m}**: {METRIC_DEFINITIONS[m]}" for m in GROUP_METRICS]
    lines += [f"- **{LATENCY}**: {LATENCY_DEFINITION}", "", interval_note(GROUP_METRICS)]
    data = {"episodes": episodes, "seed": seed, "block": block_of(seed),
            "groups": [{k: g[k] for k in ("key", "scenario", "policies", "scenario_args")}
                       | {"rows": [{k: r[k] for k in ("label", "spec", "summary", "latency")}
                                   for r in g["rows"]]} for g in groups]}
    return "\n".join(lines), data
