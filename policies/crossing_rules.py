"""In a crossing, which of two walkers goes on: the give-way rule and the reconsider time of
:class:`policies.recursive.RecursiveLevelPolicy` (docs/method.md, section 8)."""

from __future__ import annotations

import math

import numpy as np

from recursive_crowd_env.constants import DT
from recursive_crowd_env.state_vector import reference_line, wrap_angle

from .history import SELF


def _crossing(angle: float) -> bool:
    """Whether two walkers whose directions to their goals are ``angle`` (rad) apart cross
    (30-150 deg), where the give-way rule and the crossing reconsider time apply."""
    return bool(np.deg2rad(30) < abs(angle) < np.deg2rad(150))



class CrossingRules:
    """The crossing rules of a reference policy; it holds ``memory``, ``give_way_rule``,
    ``give_way_patience``, ``acting_level``, ``reconsider_time`` and
    ``crossing_reconsider_time``, and says its ``level_for`` a target."""

    def _crossing_angle(self, target: str) -> float:
        """Angle (rad, in (-pi, pi]) from this walker's direction to its goal to ``target``'s.

        Directions towards the goals, not headings: by the time a tie shows, two walkers
        stepping behind each other have turned towards each other."""
        me, other = self.memory.tracks[SELF], self.memory.tracks[target]
        _, mine = reference_line(me.positions[me.count - 1], me.goal)
        _, theirs = reference_line(other.positions[other.count - 1], other.goal)
        return float(wrap_angle(float(theirs) - float(mine)))

    def _escalates(self, target: str, info: dict, step: int) -> bool:
        """Whether a committed response to ``target`` gives way to a new decision at a higher
        level, with ``give_way_rule``: in a crossing (paths 30-150 deg apart), once the level
        to act at has risen (an estimating walker that sees its target respond), at once if
        the target comes from the left and after ``give_way_patience`` s of the target still
        responding if it comes from the right.

        Two walkers crossing that each see the other give way at the same moment would both
        go on, or both keep giving way, and meet; giving way to the right breaks the tie (the
        rule is antisymmetric in a crossing), and the patience lets a walker go on past one
        that keeps giving way whatever it sees. Head-on, where the rule says nothing, the
        commitment holds.
        """
        if not self.give_way_rule or self.level_for(target, info) <= self.acting_level:
            self._raised_since = None
            return False
        angle = self._crossing_angle(target)
        if not _crossing(angle):
            return False
        if self._raised_since is None:
            self._raised_since = step
        return angle < 0 or (math.isfinite(self.give_way_patience) and
                             step - self._raised_since >= round(self.give_way_patience / DT))

    def _reconsider_time(self, target: str) -> float:
        """How close (s) a predicted collision with ``target`` must be to reconsider a
        committed response: ``crossing_reconsider_time`` in a crossing (paths 30-150 deg
        apart), else ``reconsider_time``."""
        if self.crossing_reconsider_time == self.reconsider_time:
            return self.reconsider_time
        crossing = _crossing(self._crossing_angle(target))
        return self.crossing_reconsider_time if crossing else self.reconsider_time
