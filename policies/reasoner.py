"""Recognition, synthesis and recursion: how a walker at level k responds to its partner.

:class:`RecursiveReasoner` holds the steps of docs/method.md, sections 4 and 5 over one
primitive library: it builds the sequence of the paper's eq. 2 for a pair of walkers, recognises
the primitive that explains it best, finds the current node by Viterbi and synthesises the
plan that follows; at level k it first predicts the partner as level k-1 by running the same
reasoning from the partner's point of view. The policy that decides when to ask it, and about
whom, is :class:`policies.recursive.RecursiveLevelPolicy`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recursive_crowd_env.constants import COLLISION_DISTANCE, DT, PARTNER_DIMS
from recursive_crowd_env.state_vector import partner_reference, reference_line

from .history import Window
from .prediction import integrate_plan, make_predictor
from .scoring import RECOGNITION_DIMS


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
        maneuver_deviation: m/s; a partner whose velocity differs by more than this from
            straight at its goal at its preferred speed is predicted to keep its maneuver
            (:meth:`maneuvering`) rather than to decide afresh; None: always afresh.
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
        self.obstacles = None  # the acting walker's policies.obstacle_constraints, if any
        self.maneuver_deviation = None if maneuver_deviation is None else float(maneuver_deviation)
        self.recognitions = 0
        self._plans = _plan_cache(library, self.horizon) if synthesis == "expected" else None

    @property
    def scoring(self):
        """The scoring functions in use (the kernels module unless one was given)."""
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

    def respond(self, walker: View, other: View, level: int, side: int | None = None,
                partner=None) -> Response:
        """What ``walker`` does at ``level`` >= 1 about ``other``; ``side`` (+1 left, -1
        right), the side a response already under way steps to, is kept where it can be.
        ``partner``: ``(positions (H, 2), headings (H,), primitive)`` of ``other`` when the
        caller knows better than a level-``level - 1`` prediction from now (a partner seen to
        have committed to a response)."""
        from .primitives.kernels import emission_features

        partner_pos, partner_head, partner_primitive = partner if partner is not None else \
            self.predict(other, walker, level - 1, keep_maneuver=True)
        x, mask, n_observed = self.sequence(walker, other, partner_pos, partner_head)
        features = emission_features(self.library, x, mask)
        # = argmax of forward_loglik and viterbi of it, without the forward of every primitive
        found = self.scoring.recognise(self.library, features, start="uniform")
        self.recognitions += 1
        best, loglik = found.primitive, found.loglik
        plan, plan_side = self._plan(best, int(found.states[n_observed - 1]))
        gap = self._gap(walker.window, plan, partner_pos)
        if self.obstacles is not None:  # a plan into an obstacle is no more clear
            gap = self.obstacles.bound(walker.window, plan, gap)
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
            if self.obstacles is not None:
                gaps = self.obstacles.bound(walker.window, plans, gaps)
            k = self._choose(gaps, np.array([s for _, s in options]), side)
            if k > 0:
                m = ranked[k - 1]
                best, loglik, plan, plan_side = m, float(scores[m]), plans[k], options[k][1]
        return Response(plan=plan, primitive=best, loglik=loglik, partner_path=partner_pos,
                        partner_primitive=partner_primitive, side=plan_side)

    def recognised_plans(self, walker: View, other: View, partner_pos, partner_head,
                         n: int | None = None):
        """The plans of the ``n`` (default ``candidates``) primitives that best explain the
        encounter of ``walker`` with ``other`` on its predicted path (positions ``partner_pos``
        (H, 2), headings ``partner_head`` (H,)): a list of ``(primitive, plan, side)``, the
        recognised one first, then by Viterbi score."""
        from .primitives.kernels import emission_features

        n = self.candidates if n is None else max(1, int(n))
        x, mask, n_observed = self.sequence(walker, other, partner_pos, partner_head)
        features = emission_features(self.library, x, mask)
        found = self.scoring.recognise(self.library, features, start="uniform")
        self.recognitions += 1
        best = found.primitive
        out = [(best, *self._plan(best, int(found.states[n_observed - 1])))]
        if n > 1:
            ranked = [m for m in np.argsort(-found.viterbi_scores, kind="stable")[:n].tolist()
                      if m != best][:n - 1]
            paths = self.scoring.viterbi_many(self.library, ranked, features, start="uniform")
            out += [(m, *self._plan(m, int(states[n_observed - 1])))
                    for m, (_, states) in zip(ranked, paths, strict=True)]
        return out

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
        # the distances np.linalg.norm(d, axis=-1) gives, bit for bit, without its overhead
        gaps = np.min(np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]), axis=-1)
        return gaps if own.ndim > 2 else float(gaps)

    def sequence(self, walker: View, other: View, partner_pos, partner_head):
        """The (T, 26) sequence of eq. 2 (docs/method.md, section 4) and its observation mask, and
        the observed length."""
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

