"""Speed benchmarks: ``recursive-crowd-bench perf`` and its sections, one module each.

The names below are loaded on first use, so that ``python -m benchmarks.perf.kernel`` can set
its BLAS threads before numpy is imported.
"""

from __future__ import annotations

import importlib
from typing import Any

_NAMES = {
    "HmmlearnScoring": "hmmlearn_scoring", "scoring_with": "hmmlearn_scoring",
    "DecisionProbe": "decision", "run_decisions": "decision", "warm_kernels": "decision",
    "level_policies": "decision", "sized_library": "scaling",
    "SECTIONS": "command", "run": "command", "add_arguments": "command",
    "main_from_args": "command", "main": "command", "machine": "command",
    "targets": "report", "format_report": "report", "plot": "report",
}
__all__ = sorted(n for n in _NAMES if not n.startswith("_"))


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
