"""Attending to every neighbour that matters (``attention="all"``).

The paper's walker attends to one target at a time (docs/method.md, section 6). In a crowd,
several walkers matter at once, and a response checked against one of them walks into
another. With ``attention="all"`` a reference walker at level k:

1. takes as its *partners* every neighbour whose predicted path (straight on at its current
   velocity) comes within the clearance of its own intended path over the horizon;
2. predicts each partner at level k-1 from the partner's own point of view: the partner's own
   target selection among the walkers this walker sees (this walker among them, as a straight
   line at its current velocity), then the partner's own recursion against that target; every
   other neighbour by constant velocity;
3. gathers candidate responses: for each partner, the primitives that best explain the
   encounter with it (the paper's eq. 2 sequence, one per partner, by Viterbi score), and
   walking straight at the goal, slowing down, stopping and detours to either side, up to
   turning away (:data:`FIXED_RESPONSES`);
4. chooses by one cost over every neighbour's predicted path: clearance to each neighbour is a
   hard constraint wherever some candidate meets it (else the candidate whose first contact
   comes latest), then the recognition rank, the progress towards the goal and keeping the
   side of a response under way.

With one partner the candidates are the single-target ones plus the three fixed responses,
so the paper's scenes are kept; :class:`policies.recursive.RecursiveLevelPolicy` holds the
decision timing (commitment, reconsidering), this module what is decided.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recursive_crowd_env.constants import COLLISION_DISTANCE, DT, MAX_YAW_RATE

from .prediction import first_collision_times, integrate_plan, straight_line
from .reasoner import RecursiveReasoner, View

FIXED_RESPONSES = {"straight": (1.0, 0.0), "slow": (0.5, 0.0), "stop": (0.0, 0.0),
                   "detour_right_30": (1.0, -30.0), "detour_left_30": (1.0, 30.0),
                   "detour_right_60": (1.0, -60.0), "detour_left_60": (1.0, 60.0),
                   "detour_right_90": (0.5, -90.0), "detour_left_90": (0.5, 90.0),
                   "detour_right_135": (0.5, -135.0), "detour_left_135": (0.5, 135.0)}
"""The responses every decision may take besides the recognised ones: (fraction of the
preferred speed, direction from the goal's in degrees, counter-clockwise). The detours are
what a walker among several others has that pairwise primitives do not give: a way around
a group, and (at 135 degrees, turning away on the spot) a way out of a jam in which every
move towards the goal meets someone; making the least progress of the responses that move,
it is the last of them the cost picks."""


@dataclass
class Partner:
    """A neighbour that matters to a decision, as the deciding walker predicts it."""

    name: str
    level: int                 # the level it is predicted at
    path: np.ndarray           # (H, 2) predicted positions
    headings: np.ndarray       # (H,) predicted headings
    primitive: int | None      # the primitive it is predicted to use (None: walking on)
    attends_to: str | None     # whom it is predicted to respond to (None: nobody)
    collision_time: float      # s, when its straight-on path meets the walker's intended one


@dataclass
class CrowdChoice:
    """What a walker attending to all its partners decided."""

    plan: np.ndarray           # (H, 3) trunk commands from the next step on
    side: int                  # +1 left, -1 right, 0 neither
    primitive: int | None      # the chosen primitive (None: a fixed response)
    source: str                # "recognised:<partner>" or a key of FIXED_RESPONSES
    partners: list[Partner]
    min_gap: float             # m, smallest predicted distance to any neighbour
    clear: bool                # whether min_gap keeps the clearance
    n_candidates: int


def select_partners(own_path: np.ndarray, names: list[str], paths: np.ndarray,
                    clearance: float) -> list[tuple[str, float]]:
    """``(name, time)`` of every neighbour whose path of ``paths`` (N, H, 2) comes within
    ``clearance`` (m) of ``own_path`` (H, 2), earliest first (ties in ``names`` order)."""
    if not names:
        return []
    times = first_collision_times(own_path, paths, clearance)
    order = np.argsort(times, kind="stable")
    return [(names[k], float(times[k])) for k in order.tolist() if np.isfinite(times[k])]


def fixed_plan(heading: float, bearing: float, speed: float, horizon: int) -> np.ndarray:
    """Trunk commands (H, 3) that turn a walker towards its goal (``bearing``, rad, from its
    ``heading``) as the goal-seeking command does (yaw rate twice the bearing error) and walk
    at ``speed`` m/s."""
    t = np.arange(horizon) * DT
    error = bearing * np.exp(-2.0 * t)
    yaw = np.clip(2.0 * error, -MAX_YAW_RATE, MAX_YAW_RATE)
    plan = np.zeros((horizon, 3))
    plan[:, 0] = speed * np.maximum(np.cos(error), 0.0)
    plan[:, 2] = yaw
    return plan


class CrowdPlanner:
    """Partner prediction and the choice of a response over every neighbour's path.

    Args:
        reasoner: the :class:`policies.reasoner.RecursiveReasoner` that recognises and
            predicts.
        clearance: m, the distance a candidate must keep from every neighbour's predicted
            path (centre to centre) to be clear.
        candidates: primitives recognised per partner (the best by Viterbi score).
        rank_weight: cost of each rank below a partner's recognised primitive; the fixed
            responses rank after every recognised one.
        progress_weight: cost of the share of the ideal progress towards the goal (at the
            preferred speed over the horizon) a candidate does not make.
        side_weight: cost of stepping to the other side than a response under way.
        safety_distance: m, how close two straight-on paths must come for a partner to be
            taken to respond to a walker (its own target selection).
        lookahead: frames every predicted path is continued past its end at its last
            velocity when checking clearance: stopping in the path of a walker who keeps
            coming is clear over the horizon and not after it.
        detours: whether the detours of :data:`FIXED_RESPONSES` are candidates.
        patience: s a walker slows or stops before it takes them only when nothing else
            keeps out of contact: a crowd that has all stopped stays stopped otherwise, each
            clear of the others only while they stand still (inf: no limit).
    """

    def __init__(self, reasoner: RecursiveReasoner, clearance: float = COLLISION_DISTANCE + 0.1,
                 candidates: int = 8, rank_weight: float = 0.1, progress_weight: float = 1.0,
                 side_weight: float = 0.5, safety_distance: float = COLLISION_DISTANCE,
                 lookahead: int = 150, detours: bool = True, patience: float = 1.0):
        self.reasoner = reasoner
        self.clearance = float(clearance)
        self.candidates = max(1, int(candidates))
        self.rank_weight = float(rank_weight)
        self.progress_weight = float(progress_weight)
        self.side_weight = float(side_weight)
        self.safety_distance = float(safety_distance)
        self.lookahead = int(lookahead)
        self.detours = bool(detours)
        self.patience = float(patience)

    # -- partners ------------------------------------------------------------------------
    def predict_partner(self, name: str, level: int, views: dict[str, View],
                        straight: dict[str, np.ndarray], time: float, me: str,
                        pair: tuple[View, View]) -> Partner:
        """``name`` at ``level`` from its own point of view. ``views``: every walker the
        deciding walker ``me`` sees, itself included; ``straight``: their straight-on paths
        (H, 2); ``pair``: the (deciding walker, partner) views anchored where their encounter
        began, used when the partner is predicted to respond to the deciding walker."""
        reasoner = self.reasoner
        view = pair[1]
        target = None
        if level >= 1 and not reasoner.maneuvering(view):
            others = [n for n in views if n != name]
            if others:
                times = first_collision_times(straight[name],
                                              np.stack([straight[n] for n in others]),
                                              self.safety_distance)
                k = int(np.argmin(times))
                if np.isfinite(times[k]):
                    target = others[k]
        if target is None:
            positions, headings = reasoner.predictor.predict(view.window, reasoner.horizon)
            return Partner(name, 0 if level <= 0 else level, positions, headings, None, None,
                           time)
        other = pair[0] if target == me else views[target]
        positions, headings, primitive = reasoner.predict(view, other, level, keep_maneuver=True)
        return Partner(name, level, positions, headings, primitive, target, time)

    # -- the choice ----------------------------------------------------------------------
    def respond(self, me: str, pair_views: dict[str, tuple[View, View]],
                partners: list[tuple[str, int, float]], views: dict[str, View],
                straight: dict[str, np.ndarray], goal: np.ndarray, speed: float,
                side: int | None = None, allow_waiting: bool = True) -> CrowdChoice:
        """Decide for the walker named ``me`` in ``views`` (``goal`` and preferred ``speed``
        its own).

        ``partners``: ``(name, level to predict it at, collision time)``; ``pair_views``:
        for each partner, the (walker, partner) views anchored where their encounter began;
        ``views`` and ``straight`` as :meth:`predict_partner` takes them; ``side``: the side
        of a response under way; ``allow_waiting``: False once the walker has waited (slowed
        or stopped) for its patience, when slowing and stopping are taken only if nothing
        else keeps out of contact.
        """
        horizon = self.reasoner.horizon
        predicted = [self.predict_partner(name, level, views, straight, time, me,
                                          pair_views[name])
                     for name, level, time in partners]
        options: list[tuple[int | None, np.ndarray, int, str, int]] = []
        seen: dict[tuple[int, bytes], int] = {}
        for partner in predicted:
            mine, theirs = pair_views[partner.name]
            for rank, (m, plan, plan_side) in enumerate(self.reasoner.recognised_plans(
                    mine, theirs, partner.path, partner.headings, self.candidates)):
                key = (m, plan.tobytes())
                if key in seen:
                    k = seen[key]
                    if rank < options[k][4]:
                        options[k] = (*options[k][:4], rank)
                    continue
                seen[key] = len(options)
                options.append((m, plan, plan_side, f"recognised:{partner.name}", rank))
        w = views[me].window
        position, heading = w.positions[-1], float(w.headings[-1])
        delta = goal - position
        distance = float(np.hypot(*delta))
        direction = delta / distance if distance > 1e-9 else np.array(
            [np.cos(heading), np.sin(heading)])
        bearing = float(np.arctan2(direction[1], direction[0]) - heading)
        bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
        for label, (share, angle) in FIXED_RESPONSES.items():
            if label.startswith("detour") and not self.detours:
                continue
            plan = fixed_plan(heading, bearing + np.deg2rad(angle), share * speed, horizon)
            options.append((None, plan, int(RecursiveReasoner._side(plan)), label,
                            self.candidates))
        plans = np.stack([o[1][:horizon] for o in options])
        own, _ = integrate_plan(position, heading, plans)
        paths = {n: p for n, p in straight.items() if n != me}
        for partner in predicted:
            paths[partner.name] = partner.path
        waiting = np.array([o[3] in ("slow", "stop") for o in options])
        if paths:
            others = np.stack(list(paths.values()))
            n = min(own.shape[1], others.shape[1])
            d = extend(own[:, :n], self.lookahead)[:, None] - \
                extend(others[:, :n], self.lookahead)[None]
            dist = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2).min(axis=1)
            # Slowing and stopping are judged past the horizon as well (someone who keeps
            # coming meets a walker who stopped after it), the rest over the horizon.
            gaps = np.where(waiting, dist.min(axis=-1), dist[:, :n].min(axis=-1))
        else:
            gaps = np.full(len(options), np.inf)
        if self.reasoner.obstacles is not None:  # as hard a constraint as the neighbours
            gaps = self.reasoner.obstacles.bound_paths(own, gaps)
        ideal = max(speed * horizon * DT, 1e-9)
        progress = (own[:, -1, :] - position) @ direction / ideal
        ranks = np.array([o[4] for o in options], float)
        sides = np.array([o[2] for o in options])
        switches = np.zeros(len(options)) if side is None else \
            ((sides != side) & (sides != 0)).astype(float)
        cost = (self.rank_weight * ranks + self.progress_weight * (1.0 - np.minimum(progress, 1.0))
                + self.side_weight * switches)
        clear = gaps >= self.clearance
        if not allow_waiting:
            cost = np.where(waiting, np.inf, cost)
        # The cheapest candidate clear of everyone if some is, else the cheapest out of
        # contact, else the one whose first contact comes latest.
        apart = clear if clear.any() else gaps >= COLLISION_DISTANCE
        apart &= np.isfinite(cost)
        if apart.any() or not paths:
            k = int(np.argmin(np.where(apart, cost, np.inf)))
        else:
            k = latest_contact(dist, n, waiting, gaps, allowed=np.isfinite(cost))
        m, plan, plan_side, source, _ = options[k]
        return CrowdChoice(plan=np.asarray(plan), side=int(plan_side), primitive=m,
                           source=source, partners=predicted, min_gap=float(gaps[k]),
                           clear=bool(clear[k]), n_candidates=len(options))


def latest_contact(dist: np.ndarray, horizon: int, waiting: np.ndarray, gaps: np.ndarray,
                   allowed: np.ndarray) -> int:
    """Index of the candidate whose predicted first contact comes latest, ties to the larger
    of ``gaps``; ``dist`` (C, F): each candidate's distance to its nearest neighbour per frame,
    judged past ``horizon`` only for the ``waiting`` candidates, as their gaps are.

    Re-deciding every period, a walker that cannot avoid contact gains most from the
    response that leaves it the most time: the farthest-apart one often meets someone sooner.
    """
    contact = dist < COLLISION_DISTANCE
    contact[~waiting, horizon:] = False
    first = np.where(contact.any(axis=1), contact.argmax(axis=1), contact.shape[1])
    return int(np.argmax(np.where(allowed, first + 1e-3 * gaps, -np.inf)))


def extend(paths: np.ndarray, frames: int) -> np.ndarray:
    """``paths`` (..., H, 2) continued for ``frames`` more frames at their last velocity."""
    if frames <= 0 or paths.shape[-2] < 2:
        return paths
    velocity = paths[..., -1:, :] - paths[..., -2:-1, :]
    more = paths[..., -1:, :] + velocity * np.arange(1, frames + 1)[:, None]
    return np.concatenate([paths, more], axis=-2)


def straight_paths(tracks: dict, horizon: int) -> dict[str, np.ndarray]:
    """Straight-on paths (H, 2) at the current velocity of every track of ``tracks``."""
    return {name: straight_line(t.positions[t.count - 1], t.velocities[t.count - 1], horizon)
            for name, t in tracks.items()}


def _path_summary(path, every=10):
    return np.round(np.asarray(path)[every - 1::every], 3).tolist()


def decide_all(policy, info: dict, step: int, me: str) -> None:
    """One decision of ``policy`` (a :class:`policies.recursive.RecursiveLevelPolicy` with
    ``attention="all"``, driving the walker its memory keeps as ``me``) at ``step``.

    A response is kept while its commitment lasts, no new partner has appeared and no
    partner's straight-on path meets the plan within the reconsider time (nor the give-way
    rule ends it); otherwise every partner is predicted and one response chosen
    (:meth:`CrowdPlanner.respond`). The explanation lists every partner with its predicted
    level, primitive, the walker it is predicted to respond to and its path.
    """
    memory = policy.memory
    names = list(info.get("neighbours", {}))
    for name in [n for n in policy.pair_anchors if n not in memory.tracks or
                 not memory.visible(n)]:
        del policy.pair_anchors[name]
    own = policy.intended_path(info)
    tracks = {me: memory.tracks[me], **{n: memory.tracks[n] for n in names}}
    straight = straight_paths(tracks, policy.horizon)
    paths = np.stack([straight[n] for n in names]) if names else None
    found = select_partners(own, names, paths, policy.planner.clearance)
    committed = policy.plan is not None and step < policy.committed_until
    if not found and committed and policy.target is not None and \
            memory.visible(policy.target):
        # A committed maneuver keeps its partner in attention even once it has removed
        # the predicted collision (as the single-target process does).
        found = [(policy.target, np.inf)]
    if not found:
        if not committed:
            policy.target = None
            policy.partner_levels = {}
            policy.explanation = {"level": policy.acting_level, "target": None,
                                  "estimated_level": None, "partners": []}
        return
    target = found[0][0]
    t_hit = float(first_collision_times(own, paths, policy.safety_distance).min())
    new = any(n not in policy.partner_levels for n, _ in found)
    escalates = committed and target == policy.target and policy._escalates(target, info, step)
    if committed and not new and not t_hit < policy._reconsider_time(target) and not escalates:
        fields = policy._estimate_fields(target)
        if policy.explanation is not None and any(
                policy.explanation.get(k) != v for k, v in fields.items()):
            policy.explanation = {**policy.explanation, **fields}
        return
    me_track = memory.tracks[me]
    me_now = me_track.positions[me_track.count - 1].copy()
    for name, _ in found:
        if name not in policy.pair_anchors:
            track = memory.tracks[name]
            policy.pair_anchors[name] = (me_now, track.positions[track.count - 1].copy())
    window = policy.window
    views = {n: View(t.window(window), t.positions[t.count - 1].copy(),
                     np.asarray(t.goal, float), t.preferred_speed) for n, t in tracks.items()}
    pair_views = {}
    for name, _ in found:
        mine, theirs = policy.pair_anchors[name]
        pair_views[name] = (View(views[me].window, mine, views[me].goal, views[me].preferred_speed),
                            View(views[name].window, theirs, views[name].goal,
                                 views[name].preferred_speed))
    # A response reconsidered before its commitment ends keeps its levels (see decide).
    keep = committed and not escalates
    levels = {n: policy.partner_levels[n] if keep and n in policy.partner_levels
              else policy.level_for(n, info) for n, _ in found}
    policy._raised_since = None
    policy.target = target
    policy.acting_level = levels[target]
    policy.partner_levels = levels
    side = (policy.plan_side or None) if policy.plan is not None else None
    patience = policy.planner.patience
    allow_waiting = policy.waiting_since is None or not np.isfinite(patience) or \
        step - policy.waiting_since < round(patience / DT)
    choice = policy.planner.respond(
        me, pair_views, [(n, max(levels[n] - 1, 0), t) for n, t in found], views, straight,
        np.asarray(info["goal"], float), float(info["preferred_speed"]), side=side,
        allow_waiting=allow_waiting)
    if choice.source in ("slow", "stop"):
        if policy.waiting_since is None:
            policy.waiting_since = step
    else:
        policy.waiting_since = None
    policy.plan, policy.plan_side = choice.plan, choice.side
    policy.plan_step = step
    policy.committed_until = step + int(round(policy.commitment / DT))
    labels = policy.reasoner.library.labels
    first = choice.partners[0]
    policy.explanation = {
        "level": policy.acting_level,
        "target": target,
        "collision_time": round(found[0][1], 3),
        "primitive": choice.primitive,
        "primitive_label": labels[choice.primitive] if choice.primitive is not None
        else choice.source,
        "response": choice.source,
        "predicted_primitive": first.primitive,
        "predicted_path": _path_summary(first.path),
        "n_partners": len(choice.partners),
        "partners": [{"name": p.name, "level": p.level, "primitive": p.primitive,
                      "responds_to": p.attends_to, "collision_time": round(p.collision_time, 3),
                      "path": _path_summary(p.path)} for p in choice.partners],
        "min_gap": round(choice.min_gap, 3),
        "waiting_since": policy.waiting_since,
        **policy._estimate_fields(target),
    }
