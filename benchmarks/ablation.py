"""Ablations: the default reference agents, each of this project's additions to the paper
switched off alone, and the paper's method as published, on the same seeds.

An ablation of a SPEC is one configuration per row: ``default`` (the SPEC as given), ``-ADDITION``
(every reference entry of the SPEC with that addition's options), and ``paper`` (every reference
entry as its ``paper:`` form). Entries that do not reason (``level:0``, baselines) are left as
they are. A row whose options no entry of the SPEC takes (``remembered responses`` for fixed
levels) is left out for that SPEC.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from policies.registry import PAPER_PREFIX
from policies.spec import OPTION_SEPARATOR, split_entry

from .runspec import parse_only

# Each addition of this project to the paper's process, and the options that switch it off
# (docs/design.md explains each). The trunk partner frame cannot be switched back this way: the
# reference agents need a library built in the reference frame (docs/method.md, section 2).
ADDITIONS: dict[str, dict[str, str]] = {
    "response check": {"candidates": "1"},
    "commitment": {"commitment": "0"},
    "crossing reconsider time": {"crossing_reconsider_time": "none"},
    "give-way rule": {"give_way_rule": "false"},
    "give-way patience": {"give_way_patience": "0"},
    "partner mid-maneuver model": {"maneuver_deviation": "none"},
    "remembered responses": {"remember_responses": "false"},
    "recognition dims": {"recognition_dims": "all"},
    "scoring variance floor": {"variance_floor": "0"},
    "expected-duration synthesis": {"synthesis": "sample"},
}
ESTIMATING_ONLY = {"remember_responses"}

# The scenes the docs report, every walker estimating unless a SPEC is given: (scenario, SPEC,
# scenario arguments).
DEFAULT_GROUPS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("head_on", "level:1,level:0", {}),
    ("head_on", "level:2,level:1", {}),
    ("head_on", "level:1,level:1", {}),
    ("crossing", "estimating", {}),
    ("paper_case1", "estimating", {}),
    ("six_agents", "estimating", {}),
    ("circle", "estimating", {"n_agents": 10}),
    ("random", "estimating", {"n_agents": 20}),
)


def group_key(scenario: str, spec: str, scenario_args: dict[str, Any]) -> str:
    """A short name of a scenario group: ``head_on_1_0``, ``crossing``, ``circle_10``."""
    entries = [split_entry(e)[0] for e in spec.split(",")]
    parts = [scenario]
    if all(e.startswith("level:") for e in entries) and len(entries) > 1:
        parts += [e.split(":", 1)[1] for e in entries]
    elif spec != "estimating":
        parts.append("".join(c if c.isalnum() else "_" for c in spec)[:40])
    if "n_agents" in scenario_args:
        parts.append(str(scenario_args["n_agents"]))
    return "_".join(parts)


DEFAULT_GROUP_KEYS: tuple[str, ...] = tuple(group_key(*g) for g in DEFAULT_GROUPS)


def default_groups(only: str | None) -> list[tuple[str, str, dict[str, Any]]]:
    """The default groups named in ``only`` (comma-separated keys), or all of them; a
    ``BenchmarkError`` names an unknown key and the known ones."""
    wanted = parse_only(only, DEFAULT_GROUP_KEYS)
    return [g for g in DEFAULT_GROUPS if group_key(*g) in wanted]


@dataclass(frozen=True)
class Configuration:
    """One row of an ablation: its label and the SPEC it runs."""

    label: str
    spec: str


def reasons(name: str, paper: bool = False) -> bool:
    """Whether the entry is a reference policy that reasons (level >= 1 or estimating); a
    ``paper:`` entry counts only with ``paper``."""
    if name.startswith(PAPER_PREFIX):
        if not paper:
            return False
        name = name[len(PAPER_PREFIX):]
    if name.startswith("level:"):
        return name != "level:0"
    return name.startswith("estimating")


def _with_options(entry: str, options: dict[str, str]) -> str:
    name, existing = split_entry(entry)
    extra = "&".join(f"{k}={v}" for k, v in options.items() if k not in existing)
    if not extra:
        return entry
    sep = "&" if OPTION_SEPARATOR in entry else OPTION_SEPARATOR
    return f"{entry.strip()}{sep}{extra}"


def _paper(entry: str) -> str:
    name, options = split_entry(entry)
    if not reasons(name):
        return entry
    base = "estimating" if name.startswith("estimating") else name
    return PAPER_PREFIX + base + entry.strip()[len(name):]


def paper_spec(spec: str) -> str:
    """``spec`` with every reference entry that reasons in its ``paper:`` form."""
    return ",".join(_paper(e) for e in spec.split(","))


def configurations(spec: str) -> list[Configuration]:
    """The rows of the ablation of ``spec`` (comma-separated entries, as ``--policies``)."""
    entries = [e.strip() for e in spec.split(",")]
    reasoning = [e for e in entries if reasons(split_entry(e)[0])]
    if not reasoning:
        raise ValueError(f"SPEC {spec!r} has no reference entry that reasons (level:1..4 or "
                         "estimating); there is nothing to ablate")
    rows = [Configuration("default", spec)]
    for addition, options in ADDITIONS.items():
        applies = [e for e in reasoning if not (set(options) & ESTIMATING_ONLY)
                   or split_entry(e)[0].startswith("estimating")]
        if not applies:
            continue
        changed = [_with_options(e, options) if e in applies else e for e in entries]
        rows.append(Configuration(f"-{addition}", ",".join(changed)))
    rows.append(Configuration("paper", paper_spec(spec)))
    return rows
