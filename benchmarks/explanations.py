"""What the benchmark reads of a policy's explanation, and the check that it can read it.

A policy's ``explanation`` (see :class:`policies.base.Policy`) is its own business, but the
fields below are read by the metrics, the yield analysis and the compact record. An explanation
that would break them is refused when the policy publishes it, so that it ends that policy's
episode (as any error of the policy does) and never the run.
"""

from __future__ import annotations

from collections.abc import Mapping
from numbers import Integral
from typing import Any

import numpy as np

INTEGER_FIELDS = ("step", "level", "estimated_level")
"""Fields that are None or an integer: the decision's step, the level the walker acted at and
the level it estimated for its target."""


def explanation_problem(explanation: Any) -> str | None:
    """What makes ``explanation`` unreadable to the benchmark, or None if nothing does.

    It must be a mapping with string keys; ``step``, ``level`` and ``estimated_level`` None or
    integers; ``target`` None or an agent's name; ``estimate_window`` None or two integers
    (steps ``[start, end)``); ``predicted_path`` None or finite numbers (a path of points).
    Every other field is free: the record keeps the scalar ones, non-finite floats as null.
    """
    if not isinstance(explanation, Mapping):
        return f"expected a dict, got {type(explanation).__name__}"
    for key in explanation:
        if not isinstance(key, str):
            return f"key {key!r} is not a string"
    for name in INTEGER_FIELDS:
        value = explanation.get(name)
        if value is not None and not isinstance(value, Integral):
            return f"{name!r} must be None or an integer, got {_shown(value)}"
    target = explanation.get("target")
    if target is not None and not isinstance(target, str):
        return f"'target' must be None or an agent's name, got {_shown(target)}"
    window = explanation.get("estimate_window")
    if window is not None and not (isinstance(window, (list, tuple, np.ndarray))
                                   and len(window) == 2
                                   and all(isinstance(w, Integral) for w in window)):
        return f"'estimate_window' must be None or two integers, got {_shown(window)}"
    path = explanation.get("predicted_path")
    if path is not None:
        try:
            points = np.asarray(path, dtype=float)
        except (TypeError, ValueError, OverflowError):
            return f"'predicted_path' must be None or numbers, got {_shown(path)}"
        if not np.all(np.isfinite(points)):
            return "'predicted_path' contains NaN or infinity"
    return None


def _shown(value: Any, width: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= width else text[:width - 3] + "..."
