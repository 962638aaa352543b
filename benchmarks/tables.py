"""Markdown tables of metric summaries, the cells every report of the benchmark prints.

A cell reads ``mean [lo, hi]`` (the 95 % interval :func:`benchmarks.metrics.aggregate` gives)
or ``median (p95 x)`` for latencies, with one number of decimals per column.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any


def format_table(rows: Sequence[tuple[str, dict[str, Any]]], metrics: Sequence[str]) -> str:
    """Markdown table, one row per ``(label, aggregate summary)``, one column per metric.

    A metric is a key of the summary or a ``/``-separated path into it (e.g.
    ``per_policy/orca/success`` or ``decision_latency_ms/recursive``). Cells read
    ``mean [lo, hi]``, or ``median (p95 x)`` for latencies; missing values print as ``-``.
    Each column uses one number of decimals, chosen from its largest magnitude.
    """
    cells = [[_lookup(summary, m) for m in metrics] for _, summary in rows]
    header = "| | " + " | ".join(metrics) + " |"
    lines = [header, "|---|" + "---|" * len(metrics)]
    decimals = [_decimals([_numbers(row[c]) for row in cells]) for c in range(len(metrics))]
    for (label, _), row in zip(rows, cells, strict=True):
        text = [_cell(value, decimals[c]) for c, value in enumerate(row)]
        lines.append(f"| {label} | " + " | ".join(text) + " |")
    return "\n".join(lines)


def _lookup(summary: dict[str, Any], metric: str):
    if metric in summary:
        return summary[metric]
    value: Any = summary
    for part in metric.split("/"):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def _numbers(value) -> list[float]:
    if isinstance(value, dict):
        found = [value.get("mean"), value.get("median"), value.get("p95")]
        found += list(value.get("ci95") or ())
    else:
        found = [value]
    return [float(x) for x in found
            if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)]


def _decimals(columns: list[list[float]]) -> int:
    magnitude = max((abs(x) for col in columns for x in col), default=0.0)
    if magnitude == 0.0:
        return 2
    # Three significant figures on the column's largest value, two below 1 (fractions read
    # better as 0.82 than 0.820), between 0 and 4 decimals.
    figures = 3 if magnitude >= 1.0 else 2
    return int(min(4, max(0, figures - 1 - math.floor(math.log10(magnitude)))))


def _cell(value, decimals: int) -> str:
    def fmt(x) -> str:
        if x is None or (isinstance(x, float) and not math.isfinite(x)):
            return "-"
        return f"{float(x):.{decimals}f}"

    if value is None:
        return "-"
    if isinstance(value, dict):
        if "mean" in value:
            ci = value.get("ci95")
            if ci is None:
                return fmt(value["mean"])
            return f"{fmt(value['mean'])} [{fmt(ci[0])}, {fmt(ci[1])}]"
        if "median" in value:
            return f"{fmt(value['median'])} (p95 {fmt(value.get('p95'))})"
        return "-"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return fmt(value)
    return str(value)
