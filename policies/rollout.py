"""Step a whole ``ParallelEnv`` episode with one policy per agent and record what happened."""

from __future__ import annotations

import json
import time
import traceback
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from recursive_crowd_env.crowd import act_in_turn, reset_policies

from .base import Policy


@dataclass
class EpisodeRecord:
    """Everything the metrics and plots need from one episode, in plain arrays.

    Shapes: ``T`` steps, ``N`` agents (in ``agents`` order). Row 0 of the per-step arrays is the
    state after ``reset``; row ``t + 1`` the state after step ``t``. Finished walkers keep their
    last pose with ``active`` False. ``actions[t]`` is NaN for agents that did not act at ``t``.
    In a world with obstacles, ``obstacles`` holds them (vertex lists, m), ``doors`` the
    scenario's door lines and ``obstacle_contacts`` the ``(step, agent)`` contacts with them
    that began; the three are left out of :meth:`to_dict` when empty.
    """

    scenario: str
    seed: int | None
    agents: list[str]
    dt: float
    policy_names: dict[str, str]
    positions: np.ndarray
    headings: np.ndarray
    velocities: np.ndarray
    active: np.ndarray
    actions: np.ndarray
    starts: np.ndarray
    goals: np.ndarray
    preferred_speeds: np.ndarray
    goal_radius: float
    collisions: list[tuple[int, str, str]] = field(default_factory=list)
    goal_steps: dict[str, int | None] = field(default_factory=dict)
    truncated: bool = False
    decisions: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    latencies_ms: dict[str, list[float]] = field(default_factory=dict)
    error: str | None = None
    obstacles: list[list[list[float]]] = field(default_factory=list)
    doors: list[list[list[float]]] = field(default_factory=list)
    obstacle_contacts: list[tuple[int, str]] = field(default_factory=list)

    _ARRAYS = ("positions", "headings", "velocities", "active", "actions", "starts", "goals",
               "preferred_speeds")

    @property
    def steps(self) -> int:
        return int(self.actions.shape[0])

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        for key in self._ARRAYS:
            array = getattr(self, key)
            out[key] = _nan_to_none(array.tolist()) if array.dtype.kind == "f" else array.tolist()
        out["collisions"] = [list(c) for c in self.collisions]
        for key in ("obstacles", "doors", "obstacle_contacts"):
            if out[key]:
                out[key] = [list(c) for c in out[key]]
            else:
                del out[key]  # a world without obstacles keeps the records it always had
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EpisodeRecord:
        data = dict(data)
        for key in cls._ARRAYS:
            dtype = bool if key == "active" else float
            data[key] = np.array(_none_to_nan(data[key]), dtype=dtype)
        data["collisions"] = [(int(s), str(a), str(b)) for s, a, b in data["collisions"]]
        data["obstacle_contacts"] = [(int(s), str(a)) for s, a in
                                     data.get("obstacle_contacts", ())]
        return cls(**data)

    @classmethod
    def from_json(cls, text: str) -> EpisodeRecord:
        return cls.from_dict(json.loads(text))


def _nan_to_none(value):
    if isinstance(value, list):
        return [_nan_to_none(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _none_to_nan(value):
    if isinstance(value, list):
        return [_none_to_nan(v) for v in value]
    return np.nan if value is None else value


def run_episode(
    env,
    policies: dict[str, Policy],
    seed: int | None = None,
    max_steps: int | None = None,
    scenario_name: str | None = None,
    record_decisions: bool = True,
    catch_errors: bool = False,
) -> EpisodeRecord:
    """Run one episode of a PettingZoo ``ParallelEnv`` and return its :class:`EpisodeRecord`.

    ``policies`` maps every agent of ``env.possible_agents`` to its own policy object. Each
    policy is reset with a seed derived from ``seed`` and the agent's index, so an episode is
    repeatable whatever process runs it. With ``catch_errors`` an exception raised by a policy
    ends the episode early and its traceback is stored in ``error`` instead of propagating.
    """
    agents = list(env.possible_agents)
    missing = [a for a in agents if a not in policies]
    if missing:
        raise ValueError(f"no policy given for agent(s) {missing}")
    unknown = [a for a in policies if a not in agents]
    if unknown:
        raise ValueError(f"policy given for unknown agent(s) {unknown}; agents are {agents}")
    observations, infos = env.reset(seed=seed)
    seeds = np.random.SeedSequence(seed).spawn(len(agents)) if seed is not None else None
    reset_policies(policies, {agent: None if seeds is None else int(seeds[i].generate_state(1)[0])
                              for i, agent in enumerate(agents)})

    n = len(agents)
    index = {a: i for i, a in enumerate(agents)}
    positions, headings, velocities, active, actions = [], [], [], [], []
    starts = np.zeros((n, 2))
    goals = np.zeros((n, 2))
    speeds = np.zeros(n)
    last_pose = {a: (np.zeros(2), 0.0, np.zeros(2)) for a in agents}

    def snapshot(infos_now):
        pos = np.zeros((n, 2))
        head = np.zeros(n)
        vel = np.zeros((n, 2))
        act = np.zeros(n, dtype=bool)
        for a in agents:
            if a in infos_now and "position" in infos_now[a]:
                info = infos_now[a]
                last_pose[a] = (np.asarray(info["position"], float), float(info["heading"]),
                                np.asarray(info["velocity"], float))
            act[index[a]] = a in env.agents
            p, h, v = last_pose[a]
            pos[index[a]], head[index[a]], vel[index[a]] = p, h, v
        positions.append(pos)
        headings.append(head)
        velocities.append(vel)
        active.append(act)

    for a in agents:
        info = infos[a]
        starts[index[a]] = info["start"]
        goals[index[a]] = info["goal"]
        speeds[index[a]] = info["preferred_speed"]
    snapshot(infos)

    record = EpisodeRecord(
        scenario=scenario_name or getattr(env, "scenario_name", type(env).__name__),
        seed=seed, agents=agents, dt=float(getattr(env, "dt", 0.01)),
        policy_names={a: getattr(policies[a], "name", type(policies[a]).__name__) for a in agents},
        positions=np.zeros(0), headings=np.zeros(0), velocities=np.zeros(0),
        active=np.zeros(0, bool), actions=np.zeros(0), starts=starts, goals=goals,
        preferred_speeds=speeds, goal_radius=float(getattr(env, "goal_radius", 0.0)),
        goal_steps={a: None for a in agents},
        obstacles=[np.asarray(p, float).tolist() for p in getattr(env, "obstacles", ())],
        doors=[np.asarray(d, float).tolist() for d in getattr(env, "doors", ())],
        decisions={a: [] for a in agents}, latencies_ms={a: [] for a in agents},
    )
    last_explanation: dict[str, Any] = {}
    # Policies that publish an explanation decide when it changes; the others decide every call.
    call_latencies: dict[str, list[float]] = {a: [] for a in agents}
    step = 0
    while env.agents and (max_steps is None or step < max_steps):
        step_actions = {}
        row = np.full((n, 3), np.nan)
        try:
            t0 = time.perf_counter()
            for a, action in act_in_turn(policies, env.agents, observations, infos):
                elapsed = (time.perf_counter() - t0) * 1000.0
                policy = policies[a]
                step_actions[a] = action
                row[index[a]] = np.asarray(action, dtype=float).reshape(-1)[:3]
                call_latencies[a].append(elapsed)
                explanation = getattr(policy, "explanation", None)
                if explanation is not None and explanation is not last_explanation.get(a):
                    last_explanation[a] = explanation
                    record.latencies_ms[a].append(elapsed)
                    if record_decisions:
                        record.decisions[a].append({"step": step, **explanation})
                # The next policy's time starts here, so this bookkeeping is not charged to it.
                t0 = time.perf_counter()
        except Exception:
            if not catch_errors:
                raise
            record.error = traceback.format_exc()
            break
        observations, rewards, terminations, truncations, infos = env.step(step_actions)
        actions.append(row)
        for a, info in infos.items():
            for other in info.get("new_collisions", ()):
                if index[a] < index[other]:
                    record.collisions.append((step, a, other))
            if info.get("obstacle_contact"):
                record.obstacle_contacts.append((step, a))
            if terminations.get(a) and info.get("goal_reached"):
                record.goal_steps[a] = step + 1
        if any(truncations.values()):
            record.truncated = True
        snapshot(infos)
        step += 1

    for a in agents:
        if not record.latencies_ms[a]:
            record.latencies_ms[a] = call_latencies[a]
    record.positions = np.array(positions)
    record.headings = np.array(headings)
    record.velocities = np.array(velocities)
    record.active = np.array(active)
    record.actions = np.array(actions).reshape(-1, n, 3)
    return record
