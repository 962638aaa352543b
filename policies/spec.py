"""Options of one SPEC entry: ``NAME?key=value&key=value``.

``level:2?candidates=1&commitment=0`` is the policy ``level:2`` built with
``candidates=1, commitment=0``. Values are read as ``int``, ``float`` (``inf`` and ``-inf``
included), ``bool`` (``true``/``false``), ``None`` (``none``) or, failing those, a string.
Keys are checked against the signature of what builds the policy, so that a typo fails before
any work with the list of the keys that exist.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Iterable
from typing import Any

OPTION_SEPARATOR = "?"


def parse_value(text: str) -> Any:
    """``"3"`` -> 3, ``"0.5"`` -> 0.5, ``"true"`` -> True, ``"none"`` -> None, else the text."""
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    if lowered == "none":
        return None
    try:
        return int(lowered)
    except ValueError:
        pass
    try:
        value = float(lowered)
    except ValueError:
        return text.strip()
    if math.isnan(value):
        raise ValueError(f"option value {text!r} is not a number")
    return value


def split_entry(entry: str) -> tuple[str, dict[str, Any]]:
    """``"level:2?candidates=1"`` -> ``("level:2", {"candidates": 1})``."""
    name, sep, query = entry.strip().partition(OPTION_SEPARATOR)
    name = name.strip()
    options: dict[str, Any] = {}
    if not sep:
        return name, options
    if not query.strip():
        raise ValueError(f"policy {entry!r}: nothing after {OPTION_SEPARATOR!r}; write "
                         f"{name}{OPTION_SEPARATOR}key=value&key=value")
    for item in query.split("&"):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key.isidentifier():
            raise ValueError(f"policy {entry!r}: option {item!r} is not of the form key=value")
        if key in options:
            raise ValueError(f"policy {entry!r}: option {key!r} given twice")
        try:
            options[key] = parse_value(value)
        except ValueError as exc:
            raise ValueError(f"policy {entry!r}: {exc}") from None
    return name, options


def accepted_keys(targets: Iterable[Callable[..., Any]]) -> tuple[set[str], bool]:
    """The keyword arguments the first target takes, following ``**kwargs`` through the rest
    (a subclass passing them on to its base, in that order); and whether anything goes (a
    ``**kwargs`` at the end of the chain)."""
    keys: set[str] = set()
    for target in targets:
        params = inspect.signature(target).parameters.values()
        keys |= {p.name for p in params
                 if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            return keys, False
    return keys, True


def check_keys(entry: str, options: dict[str, Any], targets: Iterable[Callable[..., Any]],
               reserved: Iterable[str] = ()) -> None:
    """Refuse options the policy does not take, naming the ones it does."""
    keys, open_ended = accepted_keys(targets)
    keys -= set(reserved)
    unknown = [k for k in options if k in set(reserved) or (k not in keys and not open_ended)]
    if unknown:
        raise ValueError(f"policy {entry!r}: unknown option(s) {unknown}; valid keys: "
                         f"{sorted(keys)}")
