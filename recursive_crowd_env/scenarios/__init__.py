"""Scenarios, one module each (as VMAS lays them out). Each receives the environment's RNG."""

from __future__ import annotations

from .base import Layout, Param, Scenario
from .bottleneck import Bottleneck
from .circle import Circle
from .corridor import Corridor
from .crossing import Crossing
from .custom import Custom
from .doorway import Doorway
from .head_on import HeadOn
from .intersection import Intersection
from .paper_case1 import PaperCase1
from .random import RandomCrowd
from .six_agents import SixAgents

SCENARIOS: dict[str, type[Scenario]] = {
    cls.name: cls for cls in (HeadOn, Crossing, PaperCase1, SixAgents, Circle, RandomCrowd, Custom,
                              Corridor, Doorway, Bottleneck, Intersection)
}


def make_scenario(name: str, kwargs: dict | None = None) -> Scenario:
    """The scenario called ``name`` with its parameters checked; ``ValueError`` names problems."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {sorted(SCENARIOS)}")
    return SCENARIOS[name].from_kwargs(kwargs)


__all__ = ["SCENARIOS", "Layout", "Param", "Scenario", "make_scenario"]
