"""The project's policies: the paper's reference agents, baselines and learned policies.

Kept light on import: the Gymnasium id ``recursive_crowd/SingleRobot-v0`` is registered by
:mod:`policies.gym_registration`.
"""

from __future__ import annotations

from .registry import crowd_from_spec, make_policy, parse_spec, policy_factory

__all__ = ["crowd_from_spec", "make_policy", "parse_spec", "policy_factory"]
