"""The recursive level-k process of Takano, Jodan and Nakamura (2015), docs/method.md, sections 4-6.

- Level 0 keeps walking as it walks: straight to its goal at its preferred speed.
- Level 1 predicts its target as level 0, builds the sequence of the paper's eq. 2 (over the
  observed window all 26 dims: its own states and the target's observed positions; over the
  prediction horizon only the target's dims, its predicted path set against one's own
  straight-line extrapolation), recognises the primitive that best explains it, finds the
  current node by Viterbi, synthesises the following nodes and follows their self part.
- Level k >= 2 predicts its target as level k-1 by running the target's own level-(k-1)
  reasoning from the target's point of view (which models this agent at level k-2), then
  responds to that predicted path as level 1 does.

The partner dims use the ``reference`` frame (docs/method.md, section 2), anchored where each
walker was when the encounter began: the line from there towards the walker's goal.

This module holds the policy: when to decide, about which target (section 6) and at which
level. The reasoning itself is :mod:`policies.reasoner`, what recognition scores
:mod:`policies.scoring`; their public names are importable from here as well.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from recursive_crowd_env.constants import COLLISION_DISTANCE, DT

from .base import BasePolicy, goal_velocity
from .clock import WalkerClock
from .crossing_rules import CrossingRules
from .history import SELF, WorldMemory
from .levels import MAX_LEVEL
from .obstacle_constraints import obstacle_constraint
from .obstacle_steering import ObstacleSteering
from .partners import CrowdPlanner, _path_summary, decide_all
from .prediction import (
    ConstantVelocityPredictor,
    delayed_plan_clears,
    first_collision_times,
    integrate_plan,
    straight_line,
    straight_lines,
)
from .reasoner import RecursiveReasoner, Response, View, _common_frames  # noqa: F401 (re-exported)
from .scoring import RECOGNITION_DIMS, floor_variances, floored_library, scoring_floor

__all__ = [
    "RECOGNITION_DIMS", "SELF", "RecursiveLevelPolicy", "RecursiveReasoner", "Response", "View",
    "first_collision_times", "floor_variances", "scoring_floor",
]


class RecursiveLevelPolicy(CrossingRules, BasePolicy):
    """A walker that reasons at a fixed recursive level (0 ... ``MAX_LEVEL``) about one target
    at a time.

    Args:
        level: recursion level, 0 ... :data:`policies.levels.MAX_LEVEL`.
        library: primitive library (default: the shipped one).
        window: observation window W, frames (100 = 1 s).
        horizon: prediction horizon H, frames.
        decision_period: frames between decisions (10 = 0.1 s); between them the walker
            follows its last plan.
        predictor: level-0 predictor for target selection and level-0 models, either
            ``"constant_velocity"`` or ``"hmm"``.
        commitment: minimum time a chosen response is kept for the same target, s.
        recognition_dims: dims scored in recognition (see :data:`RECOGNITION_DIMS`).
        variance_floor: variances of the library are floored at this value (scalar or per
            dim) at scoring time; default :func:`scoring_floor`; ``0`` keeps them as trained.
        synthesis: ``"expected"`` or ``"sample"``.
        safety_distance: predicted paths closer than this (m) count as a collision in target
            selection.
        reconsider_time: a committed response is reconsidered when its own predicted path
            still meets the target's within this time, s (0: never).
        crossing_reconsider_time: the same in a crossing (paths 30-150 deg apart), s (None:
            ``reconsider_time``). Two walkers crossing that both pass behind each other turn
            towards each other's backs and converge; their plans still meeting a second ahead
            is when a commitment has failed, and 0.5 s is then too late to recover.
        candidates: best-scoring primitives a response may fall back on when the recognised
            one's plan does not clear the target's predicted path (1: the paper's argmax).
        clearance: centre-to-centre distance (m) a plan must keep from the target's predicted
            path to count as clear.

        give_way_rule: in a crossing, let a rise of the level to act at (an estimating walker
            that sees its target respond) end a commitment: at once when the target comes from
            the left, after ``give_way_patience`` s when from the right (see
            :meth:`_escalates`); this is how the paper's "A yields, B sees it and keeps
            straight" happens inside one encounter. A reconsidered response otherwise keeps
            its level.
        give_way_patience: s, see ``give_way_rule``; infinite (the default): a walker whose
            target comes from its right keeps giving way until its commitment ends (docs/design.md
            has the estimates and collisions behind this default).
        maneuver_deviation: m/s; at level >= 2, a partner (or, deeper in the recursion, this
            walker) whose velocity differs by more than this from straight at its goal at its
            preferred speed is modelled as keeping its maneuver (its level-0 prediction)
            rather than as deciding afresh at its level (None: always afresh, the paper's).
        attention: ``"target"`` (the paper's): respond to one target, the walker with the
            earliest predicted collision; ``"all"``: to every neighbour whose path comes
            within ``clearance`` over the horizon, each predicted at level k-1 from its own
            point of view, with one choice over every neighbour's path
            (:mod:`policies.partners`).
        rank_weight, progress_weight, side_weight, lookahead, detours: the cost terms, the
            clearance lookahead and the detour candidates of ``attention="all"``
            (:class:`policies.partners.CrowdPlanner`).
        clock: ``"global"`` (the default): every walker decides at the same steps (``step %
            decision_period == 0``) and may respond to a walker from the step it comes in
            sight. ``"own"``: the walker keeps its own time, drawn from its episode seed
            (:class:`policies.clock.WalkerClock`): a decision phase (uniform over the
            ``decision_period`` steps) and a reaction time (uniform in
            ``[reaction_time_min, reaction_time_max]`` s), the time a watching walker takes to
            act on an estimate (:class:`policies.estimating.LevelEstimatingPolicy`).
        reaction_time_min, reaction_time_max: s, the range of ``clock="own"``'s reaction times
            (default 0.1-0.5 s, :data:`policies.clock.REACTION_TIME_RANGE`).
    """

    ATTENTIONS = ("target", "all")

    def __init__(self, level: int = 1, library=None, window: int = 100, horizon: int = 150,
                 decision_period: int = 10, predictor: str = "constant_velocity",
                 commitment: float = 1.5, recognition_dims="velocity_partner",
                 variance_floor=None, synthesis: str = "expected",
                 safety_distance: float = COLLISION_DISTANCE, reconsider_time: float = 0.5,
                 candidates: int = 8, clearance: float = COLLISION_DISTANCE + 0.1,
                 give_way_rule: bool = True, give_way_patience: float = math.inf,
                 maneuver_deviation: float | None = 0.2,
                 crossing_reconsider_time: float | None = 1.0, attention: str = "target",
                 rank_weight: float = 0.1, progress_weight: float = 1.0,
                 side_weight: float = 0.5, lookahead: int = 150, detours: bool = True,
                 clock: str = "global", reaction_time_min: float = 0.1,
                 reaction_time_max: float = 0.5):
        super().__init__()
        self.clock = WalkerClock(clock, decision_period, (reaction_time_min, reaction_time_max))
        if attention not in self.ATTENTIONS:
            raise ValueError(f"attention must be one of {self.ATTENTIONS}, got {attention!r}")
        self.attention = attention
        self._planner_options = dict(candidates=candidates, rank_weight=rank_weight,
                                     progress_weight=progress_weight, side_weight=side_weight,
                                     lookahead=lookahead, clearance=clearance,
                                     safety_distance=safety_distance, detours=detours)
        if isinstance(level, bool) or int(level) != level or not 0 <= level <= MAX_LEVEL:
            raise ValueError(f"level must be an integer in 0..{MAX_LEVEL}, got {level!r}")
        for name, value in (("window", window), ("horizon", horizon),
                            ("decision_period", decision_period)):
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if commitment < 0:
            raise ValueError(f"commitment must be >= 0 s, got {commitment!r}")
        self.level = int(level)
        self.name = f"level:{self.level}"
        self.window = int(window)
        self.horizon = int(horizon)
        self.decision_period = int(decision_period)
        self.commitment = float(commitment)
        self.safety_distance = float(safety_distance)
        self.reconsider_time = float(reconsider_time)
        self.crossing_reconsider_time = self.reconsider_time if crossing_reconsider_time is None \
            else float(crossing_reconsider_time)
        self.give_way_rule = bool(give_way_rule)
        if not give_way_patience >= 0:
            raise ValueError(f"give_way_patience must be >= 0 s, got {give_way_patience!r}")
        self.give_way_patience = float(give_way_patience)
        self._options = dict(predictor=predictor, recognition_dims=recognition_dims,
                             synthesis=synthesis, candidates=candidates, clearance=clearance,
                             maneuver_deviation=maneuver_deviation)
        self._library = library
        self._variance_floor = variance_floor
        self.reasoner: RecursiveReasoner | None = None
        self.planner: CrowdPlanner | None = None
        self.reset(None)

    # -- set-up --------------------------------------------------------------------------
    def _make_reasoner(self) -> RecursiveReasoner:
        library = self._library
        if library is None:
            from .primitives import load_default_library
            library = load_default_library()
        floor = scoring_floor() if self._variance_floor is None else self._variance_floor
        if np.any(np.asarray(floor) > 0):
            library = floored_library(library, np.asarray(floor, dtype=float))
        return RecursiveReasoner(library, horizon=self.horizon, rng=self.rng, **self._options)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.clock.reset(seed)
        if self.level > 0:
            if self.reasoner is None:
                self.reasoner = self._make_reasoner()
                if self.attention == "all":
                    self.planner = CrowdPlanner(self.reasoner, **self._planner_options)
            self.reasoner.rng = self.rng
        self.memory = WorldMemory(self.window)
        self.obstacles, self.steering = None, ObstacleSteering()
        self.plan: np.ndarray | None = None
        self.plan_side = 0
        self.plan_step = 0
        self.target: str | None = None
        self.anchors: dict[str, np.ndarray] = {}
        self.committed_until = -1
        self.acting_level = self.level
        self._raised_since: int | None = None
        # attention="all": per partner, where this walker and it were when their encounter
        # began, and the level each was last predicted at
        self.pair_anchors: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.partner_levels: dict[str, int] = {}
        self.waiting_since: int | None = None

    # -- acting --------------------------------------------------------------------------
    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        self.memory.update(SELF, info)
        step = int(info["step"])
        self.obstacles = obstacle_constraint(info)
        if self.reasoner is not None:
            self.reasoner.obstacles = self.obstacles
        if self.explanation is None:
            self.explanation = {"level": self.acting_level, "target": None}
        if self.level > 0 and self.clock.decides(step):
            self.decide(info, step)
        return self.command(info, step)

    def command(self, info, step) -> np.ndarray:
        """The plan's command at ``step`` (the goal-seeking one once it has ended), kept off
        sensed obstacles (:class:`policies.obstacle_steering.ObstacleSteering`)."""
        if self.plan is not None and not 0 <= step - self.plan_step < len(self.plan):
            self.plan = None
        command = None if self.plan is None else self.plan[step - self.plan_step].astype(
            np.float32)
        if self.obstacles is not None:
            return self.steering.command(info, self.obstacles, command)
        return goal_velocity(info) if command is None else command

    def level_for(self, target: str, info: dict) -> int:
        """The level to act at against ``target`` (fixed here; estimated by a subclass)."""
        return self.level

    def view(self, name: str) -> View:
        track = self.memory.tracks[name]
        anchor = self.anchors.get(name)
        if anchor is None:
            anchor = track.positions[track.count - 1].copy()
        return View(track.window(self.window), anchor, np.asarray(track.goal, float),
                    track.preferred_speed)

    def intended_path(self, info) -> np.ndarray:
        """Own positions (H, 2) over the horizon if no new decision is taken: the rest of the
        current plan, then straight at the goal at the preferred speed.

        The paper extrapolates the current velocity, which is the same thing for a walker
        walking straight; in the middle of a maneuver it is not, and a walker slowed down to
        pass behind would see no collision ahead just before its plan ends and it walks on
        into the partner it is waiting for.
        """
        position = np.asarray(info["position"], float)
        heading = float(info["heading"])
        k = int(info["step"]) - self.plan_step
        if self.plan is None or not 0 <= k < len(self.plan):
            remaining = np.zeros((0, 3))
        else:
            remaining = self.plan[k:k + self.horizon]
        if len(remaining):
            path, headings = integrate_plan(position, heading, remaining)
            position = path[-1]
        else:
            path = np.zeros((0, 2))
        rest = self.horizon - len(path)
        if rest > 0:
            delta = np.asarray(info["goal"], float) - position
            norm = float(np.hypot(*delta))
            direction = delta / norm if norm > 1e-9 else np.zeros(2)
            path = np.concatenate(
                [path, straight_line(position, direction * float(info["preferred_speed"]), rest)])
        return path

    def select_target(self, info):
        """The visible walker with the earliest predicted collision (paper 4.2), or None;
        its predicted collision time (s) and every visible walker's predicted path (H, 2)."""
        names = list(info.get("neighbours", {}))
        if not names:
            return None, np.inf, {}
        own = self.intended_path(info)
        tracks = [self.memory.tracks[name] for name in names]
        if self.level == 0 or isinstance(self.reasoner.predictor, ConstantVelocityPredictor):
            # One array operation for all of them (the same numbers as one straight_line each):
            # in a crowd this runs for every walker in range at every decision.
            paths = straight_lines(np.array([t.positions[t.count - 1] for t in tracks]),
                                   np.array([t.velocities[t.count - 1] for t in tracks]),
                                   self.horizon)
        else:
            paths = np.stack([self.reasoner.predictor.predict(t.window(self.window),
                                                              self.horizon)[0]
                              for t in tracks])
        times = first_collision_times(own, paths, self.safety_distance)
        k = int(np.argmin(times))  # the first of equal times, as walkers are listed
        best, best_time = (names[k], float(times[k])) if times[k] < np.inf else (None, np.inf)
        return best, best_time, dict(zip(names, paths, strict=True))

    def decide(self, info, step) -> None:
        if self.attention == "all":
            decide_all(self, info, step, SELF)
            return
        target, t_hit, paths = self.select_target(info)
        if target is None and self.target is not None and step < self.committed_until \
                and self.memory.visible(self.target):
            # A committed maneuver keeps its partner in attention even once it has removed
            # the predicted collision.
            target = self.target
        if target is None:
            # No predicted collision: keep the current plan (or walk on to the goal).
            self.target = None
            self.explanation = {"level": self.acting_level, "target": None,
                                "estimated_level": None}
            return
        committed = target == self.target and step < self.committed_until
        escalates = committed and self._escalates(target, info, step)
        if committed and not t_hit < self._reconsider_time(target) and not escalates:
            # The plan is kept, but what the walker now thinks of its target is still news.
            fields = self._estimate_fields(target)
            if self.explanation is not None and any(
                    self.explanation.get(k) != v for k, v in fields.items()):
                self.explanation = {**self.explanation, **fields}
            return
        if target != self.target:
            # A new encounter: anchor both reference lines where the two walkers are now.
            me = self.memory.tracks[SELF]
            other = self.memory.tracks[target]
            self.anchors = {SELF: me.positions[me.count - 1].copy(),
                            target: other.positions[other.count - 1].copy()}
        # A response reconsidered before its commitment ends keeps its level: two estimating
        # walkers that each see the other yield would otherwise both turn straight at once.
        self.target = target
        level = self.acting_level if committed and not escalates \
            else self.level_for(target, info)
        self._raised_since = None
        self.acting_level = level
        if level == 0:
            self.plan = None
            self.explanation = {"level": 0, "target": target, "collision_time": round(t_hit, 3),
                                **self._estimate_fields(target)}
            return
        # A response under way keeps stepping to the side it chose, so that two walkers that
        # chose their sides do not both switch and meet again. (This holds as well when the
        # new decision is about another walker than the plan's: ``self.target`` is already
        # the new one here.)
        side = None
        if self.plan is not None:
            side = self.plan_side or None
        known = self._known_partner(target, level)
        extra = {} if known is None else {"partner": known}  # the plain call when unknown
        response = self.reasoner.respond(self.view(SELF), self.view(target), level, side=side,
                                         **extra)
        if not committed and target in paths and self._watches(target) and \
                self._can_wait(response.plan, paths[target], info):
            # Still watching: walk on as before, at level 0, until the next decision.
            self.acting_level = 0
            self.explanation = {"level": 0, "target": target, "collision_time": round(t_hit, 3),
                                "watching": True, **self._estimate_fields(target)}
            return
        self.plan, self.plan_side = response.plan, response.side
        self.plan_step = step
        self.committed_until = step + int(round(self.commitment / DT))
        labels = self.reasoner.library.labels
        self.explanation = {
            "level": level,
            "target": target,
            "collision_time": round(t_hit, 3),
            "primitive": response.primitive,
            "primitive_label": labels[response.primitive],
            "predicted_primitive": response.partner_primitive,
            "predicted_path": _path_summary(response.partner_path),
            **self._estimate_fields(target),
        }

    def _known_partner(self, target: str, level: int):
        """``target``'s predicted path if the walker knows more of it than a prediction at
        ``level - 1`` from now gives (see :meth:`RecursiveReasoner.respond`); None here."""
        return None

    def _watches(self, target: str) -> bool:
        """Whether the walker would rather watch ``target`` before committing to a response
        (never at a fixed level; an estimating walker without an estimate may)."""
        return False

    def _can_wait(self, plan: np.ndarray, partner_path: np.ndarray, info) -> bool:
        """Whether ``plan`` started one decision period from now still keeps
        :meth:`deadline_clearance` from the partner's predicted path: the response's deadline
        has not come."""
        return delayed_plan_clears(plan, partner_path, info, self.decision_period,
                                   self.deadline_clearance())

    def deadline_clearance(self) -> float:
        """Centre distance (m) a delayed response must keep for the walker to wait: contact
        distance (a subclass that allows for perception noise adds a margin)."""
        return COLLISION_DISTANCE

    def _estimate_fields(self, target) -> dict[str, Any]:
        """What the explanation says of the target's level (nothing at a fixed level)."""
        return {"estimated_level": None}
