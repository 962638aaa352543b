"""The recursive level-k process of Takano, Jodan and Nakamura (2015), ALGORITHM.md sections 4-6.

- Level 0 keeps walking as it walks: straight to its goal at its preferred speed.
- Level 1 predicts its target as level 0, builds the sequence of the paper's eq. 2 (over the
  observed window all 26 dims: its own states and the target's observed positions; over the
  prediction horizon only the target's dims, its predicted path set against one's own
  straight-line extrapolation), recognises the primitive that best explains it, finds the
  current node by Viterbi, synthesises the following nodes and follows their self part.
- Level k >= 2 predicts its target as level k-1 by running the target's own level-(k-1)
  reasoning from the target's point of view (which models this agent at level k-2), then
  responds to that predicted path as level 1 does.

The partner dims use the ``reference`` frame (ALGORITHM.md section 2), anchored where each
walker was when the encounter began: the line from there towards the walker's goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from recursive_crowd_env.constants import COLLISION_DISTANCE, DT, PARTNER_DIMS
from recursive_crowd_env.state_vector import partner_reference, reference_line, wrap_angle

from .base import BasePolicy, goal_velocity
from .history import Window, WorldMemory
from .prediction import (
    ConstantVelocityPredictor,
    integrate_plan,
    make_predictor,
    straight_line,
    straight_lines,
)

SELF = "__self__"

RECOGNITION_DIMS = {
    "all": np.arange(26),
    "motion": np.array([0, 1, 2, 3, 4, 23, 24, 25]),
    "velocity_partner": np.array([0, 1, 2, 23, 24, 25]),
}
"""Named subsets of the 26 dims scored in recognition. With diagonal Gaussians scoring a subset
is exact marginalisation. The gait-phase joints (legs, arms) carry no information about the
interaction and, learned from one sequence each, punish any phase mismatch; see the README for
the measured effect."""


def scoring_floor(velocity_sd: float = 0.15, partner_sd: float = 0.03,
                  joint_sd: float = 0.03) -> np.ndarray:
    """Per-dim variance floor (26,) applied when scoring: standard deviations of ``velocity_sd``
    (m/s, rad/s) on the trunk velocity, ``joint_sd`` (rad) on the joints and ``partner_sd``
    (m, rad) on the partner dims.

    A primitive learned from one demonstration has tiny variances, so without a floor
    recognition is a brittle nearest neighbour. A loose floor on the walker's own velocity
    (15 cm/s) lets speeds differ from every demonstration, while a tight one on the partner's
    geometry (3 cm) keeps the choice on the primitive whose partner offset fits: the replayed
    swerve is sized for that offset. The README reports the measured effect on ``head_on``.
    """
    floor = np.full(26, joint_sd ** 2)
    floor[0:3] = velocity_sd ** 2
    floor[PARTNER_DIMS] = partner_sd ** 2
    return floor


def floor_variances(library, floor):
    """``library`` with its variances floored at ``floor`` (scalar or (D,)), for scoring."""
    return library.with_variance_floor(floor)


@dataclass
class View:
    """One walker as seen in a pairwise encounter: its recent frames and its reference line."""

    window: Window
    anchor: np.ndarray
    goal: np.ndarray
    preferred_speed: float | None = None


@dataclass
class Response:
    """What a walker at some level decides to do about its partner."""

    plan: np.ndarray                 # (P, 3) trunk commands from the next step on
    primitive: int
    loglik: float                    # forward log-likelihood; Viterbi score for a fallback
    partner_path: np.ndarray         # (H, 2) the partner's path this walker expected
    partner_primitive: int | None    # the primitive it expected the partner to use
    side: int = 0                    # where the plan steps: +1 left, -1 right, 0 neither


class RecursiveReasoner:
    """Recognition, synthesis and recursion over one primitive library.

    Args:
        library: a :class:`policies.primitives.PrimitiveLibrary` built in the reference frame.
        horizon: prediction horizon H, frames (default 150 = 1.5 s).
        predictor: level-0 predictor, ``"constant_velocity"`` or ``"hmm"``.
        recognition_dims: a key of :data:`RECOGNITION_DIMS` or an array of dims.
        synthesis: ``"expected"`` (deterministic node durations) or ``"sample"`` (Monte Carlo).
        rng: the generator used by ``"sample"`` synthesis.
        candidates: how many of the best-scoring primitives a response may fall back on when
            the best one's plan does not clear the partner's predicted path (1: the paper's
            plain argmax).
        clearance: distance (m) a plan must keep from the partner's predicted path, centre to
            centre, to be taken as clear.
        scoring: what computes ``recognise``, ``viterbi_many`` (and, for the ``hmm``
            predictor, ``forward_loglik`` and ``viterbi``) with the signatures of
            :mod:`policies.primitives.kernels`; None: those kernels. Assigning
            :attr:`scoring` later takes effect at the next decision.
    """

    def __init__(self, library, horizon=150, predictor="constant_velocity",
                 recognition_dims="velocity_partner", synthesis="expected", rng=None,
                 candidates=8, clearance=COLLISION_DISTANCE + 0.1, maneuver_deviation=None,
                 scoring=None):
        if getattr(library, "frame", "reference") != "reference":
            raise ValueError(f"the reference policies need a library built in the 'reference' "
                             f"frame; this one was built in {library.frame!r}")
        self.library = library
        self.horizon = int(horizon)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.synthesis = synthesis
        dims = RECOGNITION_DIMS[recognition_dims] if isinstance(recognition_dims, str) \
            else np.asarray(recognition_dims)
        self.self_dims = dims[dims < PARTNER_DIMS.start]
        self.partner_scored = bool(np.any(dims >= PARTNER_DIMS.start))
        self.predictor = make_predictor(predictor, library=library)
        self.scoring = scoring
        self.candidates = max(1, int(candidates))
        self.clearance = float(clearance)
        self.maneuver_deviation = None if maneuver_deviation is None else float(maneuver_deviation)
        self.recognitions = 0
        self._plans = _plan_cache(library, self.horizon) if synthesis == "expected" else None

    @property
    def scoring(self):
        return self._scoring

    @scoring.setter
    def scoring(self, scoring) -> None:
        from .primitives import kernels

        self._scoring = kernels if scoring is None else scoring
        if hasattr(self.predictor, "scoring"):
            self.predictor.scoring = scoring

    # -- recursion -----------------------------------------------------------------------
    def maneuvering(self, walker: View) -> bool:
        """Whether ``walker`` is seen in the middle of a maneuver: its velocity differs from
        the one straight at its goal at its preferred speed by more than
        ``maneuver_deviation`` m/s (never when that is None or the speed is unknown)."""
        if self.maneuver_deviation is None or walker.preferred_speed is None:
            return False
        w = walker.window
        delta = walker.goal - w.positions[-1]
        norm = float(np.hypot(*delta))
        if norm < 1e-9:
            return False
        wanted = delta / norm * walker.preferred_speed
        return float(np.hypot(*(w.velocities[-1] - wanted))) > self.maneuver_deviation

    def predict(self, walker: View, other: View, level: int, keep_maneuver: bool = False):
        """The path (positions (H, 2), headings (H,)) ``walker`` takes at ``level`` when its
        partner is ``other``, and the primitive it would use (None at level 0).

        ``keep_maneuver`` (the recursion's models of a partner): a walker at level >= 1 seen
        in the middle of a maneuver (:meth:`maneuvering`) is predicted to keep it over the
        horizon, as a committed walker does, rather than to decide afresh; its level-0
        prediction (it keeps doing what it does)."""
        if level <= 0 or (keep_maneuver and self.maneuvering(walker)):
            positions, headings = self.predictor.predict(walker.window, self.horizon)
            return positions, headings, None
        response = self.respond(walker, other, level)
        w = walker.window
        positions, headings = integrate_plan(w.positions[-1], w.headings[-1],
                                             response.plan[:self.horizon])
        return positions, headings, response.primitive

    def respond(self, walker: View, other: View, level: int, side: int | None = None) -> Response:
        """What ``walker`` does at ``level`` >= 1 about ``other``; ``side`` (+1 left, -1
        right), the side a response already under way steps to, is kept where it can be."""
        from .primitives.kernels import emission_features

        partner_pos, partner_head, partner_primitive = self.predict(other, walker, level - 1,
                                                                    keep_maneuver=True)
        x, mask, n_observed = self.sequence(walker, other, partner_pos, partner_head)
        features = emission_features(self.library, x, mask)
        # = argmax of forward_loglik and viterbi of it, without the forward of every primitive
        found = self.scoring.recognise(self.library, features, start="uniform")
        self.recognitions += 1
        best, loglik = found.primitive, found.loglik
        plan, plan_side = self._plan(best, int(found.states[n_observed - 1]))
        gap = self._gap(walker.window, plan, partner_pos)
        turns = side is not None and plan_side not in (side, 0)
        if (gap < self.clearance or turns) and self.candidates > 1:
            # The recognised response does not clear the partner's predicted path (or steps to
            # the other side than the response under way): choose among it and the next best
            # primitives, by Viterbi score, which recognition has computed for every one. The
            # paper's argmax replays a primitive at the timing of its demonstration, which in
            # a crossing often means braking too late.
            scores = found.viterbi_scores
            ranked = [m for m in np.argsort(-scores, kind="stable")[:self.candidates].tolist()
                      if m != best]
            paths = self.scoring.viterbi_many(self.library, ranked, features, start="uniform")
            options = [(plan, plan_side)] + [self._plan(m, int(states[n_observed - 1]))
                                             for m, (_, states) in zip(ranked, paths,
                                                                       strict=True)]
            plans = np.stack([p for p, _ in options])
            gaps = self._gap(walker.window, plans, partner_pos)
            k = self._choose(gaps, np.array([s for _, s in options]), side)
            if k > 0:
                m = ranked[k - 1]
                best, loglik, plan, plan_side = m, float(scores[m]), plans[k], options[k][1]
        return Response(plan=plan, primitive=best, loglik=loglik, partner_path=partner_pos,
                        partner_primitive=partner_primitive, side=plan_side)

    def _plan(self, m: int, state: int) -> tuple[np.ndarray, int]:
        """Trunk commands (H, 3) primitive ``m`` generates from node ``state`` on (read-only),
        and their side (see :meth:`_side`)."""
        from .primitives.kernels import synthesize

        cache = self._plans
        hit = None if cache is None else cache.get((m, state))
        if hit is not None:
            return hit
        # synthesize's first output is already the node of the next frame.
        _, outputs = synthesize(self.library, m, state, self.horizon, rng=self.rng,
                                mode=self.synthesis)
        plan = outputs[:, 0:3].copy()
        plan.flags.writeable = False
        out = (plan, int(self._side(plan)))
        if cache is not None:
            if len(cache) >= _PLAN_CACHE_SIZE:
                cache.clear()
            cache[(m, state)] = out
        return out

    def _choose(self, gaps, sides, side) -> int:
        """Index of the plan to follow among candidates (index 0 the recognised one, then by
        rank) with predicted ``gaps`` (m) and ``sides``.

        The side chosen (``side``: the response under way's when reconsidering it, else the
        recognised plan's) is kept where a plan on it, or one that does not step aside, keeps
        clear, and even where it only avoids contact: two walkers that have each stepped to
        their own side pass, and one switching is how they meet again. Where nothing on that
        side avoids contact, a walker reconsidering a step to its right holds it and one
        stepping left may switch (passing on the right, the convention that breaks the tie of
        two walkers who stepped to the same side of the corridor); otherwise the most likely
        plan that clears, else the one that keeps farthest away.
        """
        reconsidering = side is not None
        if side is None:
            side = int(sides[0])
        same = (sides == side) | (sides == 0)
        ok = gaps >= self.clearance
        if np.any(ok & same):
            return int(np.argmax(ok & same))
        on_side = np.where(same, gaps, -np.inf)
        if np.any(same) and (on_side.max() >= COLLISION_DISTANCE
                             or (reconsidering and side < 0)):
            return int(np.argmax(on_side))
        if np.any(ok):
            return int(np.argmax(ok))
        return int(np.argmax(gaps))

    @staticmethod
    def _side(plan: np.ndarray, step_aside: float = 0.1):
        """+1 (left), -1 (right) or 0: where ``plan`` (H, 3) or plans (K, H, 3) take the
        walker sideways of its current heading by the plan's end (0 below ``step_aside`` m)."""
        own, _ = integrate_plan(np.zeros(2), 0.0, plan)
        lateral = own[..., -1, 1]
        return np.where(np.abs(lateral) < step_aside, 0, np.sign(lateral)).astype(int)

    @staticmethod
    def _gap(window: Window, plan: np.ndarray, partner_path: np.ndarray):
        """Smallest predicted distance (m) between a walker following ``plan`` (H, 3) and its
        partner on ``partner_path``; an array of them for a stack of plans (K, H, 3)."""
        own, _ = integrate_plan(window.positions[-1], window.headings[-1], plan)
        n = min(own.shape[-2], len(partner_path))
        if n == 0:
            return np.full(own.shape[:-2], np.inf) if own.ndim > 2 else np.inf
        d = own[..., :n, :] - partner_path[:n]
        # the distances np.linalg.norm(d, axis=-1) gives, bit for bit, in a third of the time
        gaps = np.min(np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]), axis=-1)
        return gaps if own.ndim > 2 else float(gaps)

    def sequence(self, walker: View, other: View, partner_pos, partner_head):
        """The (T, 26) sequence of eq. 2 and its observation mask, and the observed length."""
        w, o = walker.window, other.window
        n_obs, horizon = len(w), len(partner_pos)
        d = self.library.means.shape[2]
        x = np.zeros((n_obs + horizon, d))
        mask = np.zeros(x.shape, dtype=bool)
        x[:n_obs, 0:3] = w.trunk_velocities
        x[:n_obs, 3:23] = w.joints
        mask[:n_obs, self.self_dims] = True
        if self.partner_scored:
            iw, io = _common_frames(w.steps, o.steps)
            if iw.size:
                x[iw, 23:26] = partner_reference(walker.anchor, walker.goal, w.positions[iw],
                                                 o.positions[io], o.headings[io])
                mask[iw, 23:26] = True
            direction, _ = reference_line(walker.anchor, walker.goal)
            progress = float(np.dot(w.positions[-1] - walker.anchor, direction))
            along = float(np.dot(w.velocities[-1], direction))
            own = progress + along * DT * np.arange(1, horizon + 1)
            x[n_obs:, 23:26] = partner_reference(walker.anchor, walker.goal, None, partner_pos,
                                                 partner_head, own_progress=own)
            mask[n_obs:, 23:26] = True
        return x, mask, n_obs


def _crossing(angle: float) -> bool:
    """Whether two walkers whose directions to their goals are ``angle`` (rad) apart cross
    (30-150 deg), where the give-way rule and the crossing reconsider time apply."""
    return bool(np.deg2rad(30) < abs(angle) < np.deg2rad(150))


def _common_frames(a: np.ndarray, b: np.ndarray):
    """Indices into the (ascending, unique) step arrays ``a`` and ``b`` of the steps both hold,
    as ``np.intersect1d`` gives them; by arithmetic when both are unbroken runs of steps (a
    walker seen at every step), which they nearly always are."""
    if len(a) and len(b) and a[-1] - a[0] == len(a) - 1 and b[-1] - b[0] == len(b) - 1:
        lo, hi = max(a[0], b[0]), min(a[-1], b[-1]) + 1
        n = max(0, int(hi - lo))
        return np.arange(lo - a[0], lo - a[0] + n), np.arange(lo - b[0], lo - b[0] + n)
    _, ia, ib = np.intersect1d(a, b, assume_unique=True, return_indices=True)
    return ia, ib


_PLAN_CACHES: dict[tuple[int, int], tuple[object, dict]] = {}
_PLAN_CACHE_SIZE = 2048  # plans of 150 frames: 3.6 kB each, 7 MB in all


def _plan_cache(library, horizon: int) -> dict:
    """The (primitive, node) -> (plan, side) cache that every reasoner over ``library`` with
    ``horizon`` shares. Expected-mode synthesis is a function of the two alone, and the walkers
    of a crowd ask for the same few hundred plans again and again."""
    key = (id(library), horizon)
    hit = _PLAN_CACHES.get(key)
    if hit is None or hit[0] is not library:
        if len(_PLAN_CACHES) >= 8:
            _PLAN_CACHES.clear()
        hit = _PLAN_CACHES[key] = (library, {})
    return hit[1]


_FLOORED: dict[tuple[int, bytes], object] = {}


def _floored_cache(library, floor):
    # Every walker of a crowd shares one floored copy (and its precomputed scoring tables).
    key = (id(library), floor.tobytes())
    if key not in _FLOORED:
        _FLOORED.clear()
        _FLOORED[key] = (library, floor_variances(library, floor))
    return _FLOORED[key][1]


def first_collision_times(own_path, other_paths, distance=COLLISION_DISTANCE, dt=DT):
    """(N,) time (s) of the first frame at which ``own_path`` (H, 2) comes closer than
    ``distance`` to each of ``other_paths`` (N, H, 2), or ``inf``."""
    d = own_path - other_paths
    close = np.hypot(d[..., 0], d[..., 1]) < distance
    first = np.argmax(close, axis=-1)
    return np.where(close.any(axis=-1), (first + 1) * dt, np.inf)


def _path_summary(path, every=10):
    return np.round(np.asarray(path)[every - 1::every], 3).tolist()


class RecursiveLevelPolicy(BasePolicy):
    """A walker that reasons at a fixed recursive level (0 ... 4) about one target at a time.

    Args:
        level: recursion level, 0 ... 4.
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
            target comes from its right keeps giving way until its commitment ends (six
            walkers, case 2: estimation accuracy 64 % with 0.5 s, 74 % with this, collisions
            1 % with both, 100 seeds).
        maneuver_deviation: m/s; at level >= 2, a partner (or, deeper in the recursion, this
            walker) whose velocity differs by more than this from straight at its goal at its
            preferred speed is modelled as keeping its maneuver (its level-0 prediction)
            rather than as deciding afresh at its level (None: always afresh, the paper's).
    """

    def __init__(self, level: int = 1, library=None, window: int = 100, horizon: int = 150,
                 decision_period: int = 10, predictor: str = "constant_velocity",
                 commitment: float = 1.5, recognition_dims="velocity_partner",
                 variance_floor=None, synthesis: str = "expected",
                 safety_distance: float = COLLISION_DISTANCE, reconsider_time: float = 0.5,
                 candidates: int = 8, clearance: float = COLLISION_DISTANCE + 0.1,
                 give_way_rule: bool = True, give_way_patience: float = math.inf,
                 maneuver_deviation: float | None = 0.2,
                 crossing_reconsider_time: float | None = 1.0):
        super().__init__()
        if isinstance(level, bool) or int(level) != level or not 0 <= level <= 4:
            raise ValueError(f"level must be an integer in 0..4, got {level!r}")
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
        self.reset(None)

    # -- set-up --------------------------------------------------------------------------
    def _make_reasoner(self) -> RecursiveReasoner:
        library = self._library
        if library is None:
            from .primitives import load_default_library
            library = load_default_library()
        floor = scoring_floor() if self._variance_floor is None else self._variance_floor
        if np.any(np.asarray(floor) > 0):
            library = _floored_cache(library, np.asarray(floor, dtype=float))
        return RecursiveReasoner(library, horizon=self.horizon, rng=self.rng, **self._options)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        if self.level > 0:
            if self.reasoner is None:
                self.reasoner = self._make_reasoner()
            self.reasoner.rng = self.rng
        self.memory = WorldMemory(self.window)
        self.plan: np.ndarray | None = None
        self.plan_side = 0
        self.plan_step = 0
        self.target: str | None = None
        self.anchors: dict[str, np.ndarray] = {}
        self.committed_until = -1
        self.acting_level = self.level
        self._raised_since: int | None = None

    # -- acting --------------------------------------------------------------------------
    def act(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        self.memory.update(SELF, info)
        step = int(info["step"])
        if self.explanation is None:
            self.explanation = {"level": self.acting_level, "target": None}
        if self.level > 0 and step % self.decision_period == 0:
            self.decide(info, step)
        return self.command(info, step)

    def command(self, info, step) -> np.ndarray:
        if self.plan is not None:
            k = step - self.plan_step
            if 0 <= k < len(self.plan):
                return self.plan[k].astype(np.float32)
            self.plan = None
        return goal_velocity(info)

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
        # the new one here. The measured tables are with this rule.)
        side = None
        if self.plan is not None:
            side = self.plan_side or None
        response = self.reasoner.respond(self.view(SELF), self.view(target), level, side=side)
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

    def _estimate_fields(self, target) -> dict[str, Any]:
        """What the explanation says of the target's level (nothing at a fixed level)."""
        return {"estimated_level": None}
