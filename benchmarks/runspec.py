"""What one run is: a scenario, one SPEC of policies and N seeded episodes, checked before any work.

Episode ``i`` of a run with seed ``S`` always uses the environment seed :func:`episode_seed`
``(S, i)``, whatever process or machine plays it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


class BenchmarkError(ValueError):
    """A bad argument or run directory, found before any episode runs."""


@dataclass(frozen=True)
class RunSpec:
    """One scenario, one assignment of policies, ``episodes`` seeded episodes."""

    scenario: str
    policies: str
    episodes: int
    seed: int = 0
    scenario_args: dict[str, Any] = field(default_factory=dict)
    max_cycles: int | None = None
    label: str | None = None
    env_args: dict[str, Any] = field(default_factory=dict)

    def env_kwargs(self) -> dict[str, Any]:
        kwargs: dict[str, Any] = {**self.env_args, "scenario": self.scenario,
                                  "scenario_kwargs": dict(self.scenario_args) or None}
        if self.max_cycles is not None:
            kwargs["max_cycles"] = int(self.max_cycles)
        return kwargs

    def to_dict(self) -> dict[str, Any]:
        out = {"scenario": self.scenario, "scenario_args": dict(self.scenario_args),
               "policies": self.policies, "episodes": int(self.episodes),
               "seed": int(self.seed), "max_cycles": self.max_cycles, "label": self.label}
        if self.env_args:  # only when given: configs of runs without any stay as they were
            out["env_args"] = dict(self.env_args)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        return cls(scenario=data["scenario"], policies=data["policies"],
                   episodes=int(data["episodes"]), seed=int(data["seed"]),
                   scenario_args=dict(data.get("scenario_args") or {}),
                   max_cycles=data.get("max_cycles"), label=data.get("label"),
                   env_args=dict(data.get("env_args") or {}))

    def with_episodes(self, episodes: int) -> RunSpec:
        """The same run with another number of episodes (the seeds of the first stay)."""
        return RunSpec.from_dict({**self.to_dict(), "episodes": int(episodes)})

    @property
    def name(self) -> str:
        return self.label or f"{self.scenario} {self.policies}"


@dataclass(frozen=True)
class CheckedRun:
    """A :class:`RunSpec` that :func:`check_run` accepted, with its SPEC resolved once.

    ``entries[k]`` is the SPEC entry of ``agents[k]``; workers build their policies from these
    entries, so the SPEC string is parsed only here.
    """

    spec: RunSpec
    agents: tuple[str, ...]
    entries: tuple[str, ...]

    @property
    def assignment(self) -> dict[str, str]:
        """Agent name -> SPEC entry."""
        return dict(zip(self.agents, self.entries, strict=True))

    def to_job(self) -> dict[str, Any]:
        """What a worker needs to play any episode of the run (plain data, picklable)."""
        return {"spec": self.spec.to_dict(), "agents": list(self.agents),
                "entries": list(self.entries)}

    @classmethod
    def from_job(cls, job: dict[str, Any]) -> CheckedRun:
        return cls(RunSpec.from_dict(job["spec"]), tuple(job["agents"]), tuple(job["entries"]))


def episode_seed(seed: int, index: int) -> int:
    """Environment seed of episode ``index``: ``SeedSequence(seed).spawn(n)[index]`` as an int.

    ``spawn(n)[i]`` is ``SeedSequence(seed, spawn_key=(i,))`` for any ``n``, so adding episodes
    to a run never changes the seeds of the ones it has.
    """
    return int(np.random.SeedSequence(int(seed), spawn_key=(int(index),)).generate_state(1)[0])


def check_run(spec: RunSpec) -> CheckedRun:
    """Validate a run before any work and resolve its SPEC into one entry per agent.

    Builds the environment once (for its agent names; then closes it) and one policy per
    distinct entry, so an unknown scenario, scenario argument, policy or a SPEC of the wrong
    length fails here, as :class:`BenchmarkError` with a one-line message.
    """
    from policies.registry import make_policy, parse_spec
    from recursive_crowd_env import SCENARIOS, parallel_env

    if spec.scenario not in SCENARIOS:
        raise BenchmarkError(f"unknown scenario {spec.scenario!r}; known: "
                             f"{', '.join(sorted(SCENARIOS))}")
    if isinstance(spec.episodes, bool) or int(spec.episodes) < 1:
        raise BenchmarkError(f"--episodes must be a positive integer, got {spec.episodes}")
    if isinstance(spec.seed, bool) or not isinstance(spec.seed, (int, np.integer)) \
            or spec.seed < 0:
        raise BenchmarkError(f"--seed must be an integer >= 0, got {spec.seed}")
    if spec.max_cycles is not None and int(spec.max_cycles) < 1:
        raise BenchmarkError(f"--max-cycles must be a positive integer, got {spec.max_cycles}")
    try:
        env = parallel_env(**spec.env_kwargs())
    except (ValueError, TypeError, OverflowError) as exc:
        raise BenchmarkError(one_line(exc)) from None
    agents = tuple(env.possible_agents)
    env.close()
    try:
        entries = parse_spec(spec.policies, len(agents))
        for entry in dict.fromkeys(entries):
            make_policy(entry)
    except ImportError as exc:
        raise BenchmarkError(f"policies {spec.policies!r}: a policy is not available "
                             f"({one_line(exc)})") from None
    except Exception as exc:  # a user's module:callable may raise anything
        raise BenchmarkError(one_line(exc)) from None
    except SystemExit as exc:
        raise BenchmarkError(f"policies {spec.policies!r}: building a policy called "
                             f"sys.exit({exc.code!r})") from None
    return CheckedRun(spec, agents, tuple(entries))


def parse_only(text: str | None, known: Sequence[str]) -> list[str]:
    """The names of ``--only A,B`` (every known name when it is not given), in the order given
    and once each; a :class:`BenchmarkError` names the unknown ones and the known ones."""
    if not text:
        return list(known)
    wanted = [k.strip() for k in text.split(",") if k.strip()]
    unknown = [k for k in wanted if k not in known]
    if unknown or not wanted:
        raise BenchmarkError(f"--only: unknown group(s) {unknown}; choose from "
                             f"{', '.join(known)}")
    return list(dict.fromkeys(wanted))


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (its type's name if it has none)."""
    text = str(exc) or type(exc).__name__
    return " ".join(text.split())
