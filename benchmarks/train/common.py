"""What the three training scripts share: arguments, environments, runs and curves (the
``.npz`` export is :mod:`benchmarks.train.export`).

Everything that needs torch, Stable-Baselines3, SuperSuit or Ray imports it inside the function
that uses it, so this module (and ``policies.learned``, which reads the exported files) imports
with the core dependencies alone.

Agents that finish early, in the multi-agent setting: the parallel environment removes a walker
from ``agents`` when it reaches its goal. SuperSuit's vector environment needs a constant agent
set, so :func:`sb3_vec_env` wraps the environment in ``supersuit.black_death_v3``: a finished
walker keeps its slot with an all-zero observation and zero reward, its actions are ignored,
and every slot reports done together when the last walker has finished (or at ``max_cycles``),
one step of zeros later. RLlib's ``ParallelPettingZooEnv`` needs no such wrapper: an agent
simply stops appearing in the dicts, and ``"__all__"`` is set once every agent is done.
"""

from __future__ import annotations

import argparse
import csv
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from policies.argtypes import positive_int

from .. import provenance
from .export import export_sb3

DEFAULT_SCENARIOS = ("head_on", "crossing")
DEFAULT_ACTION_REPEAT = 10  # 0.1 s per decision; CrowdNav decides every 0.25 s
DEFAULT_NEIGHBOURS = 1  # the training scenarios have two walkers: more slots would stay empty


# -- arguments ---------------------------------------------------------------------------------

def base_parser(description: str, default_timesteps: int, default_out: str,
                default_crowd: str | None = "estimating",
                scenario_option: bool = True) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description,
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--timesteps", type=positive_int, default=default_timesteps,
                   help="environment steps to train for, counted in decisions (one decision "
                        "holds its action for --action-repeat physics steps of 0.01 s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the run")
    p.add_argument("--out", type=Path, default=Path(default_out),
                   help="output directory: policy.npz (what learned:PATH loads), the "
                        "library's own model, curve.csv/png, train.json")
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="stop training after this much wall time even if --timesteps is not "
                        "reached (train.json records the steps actually trained)")
    p.add_argument("--smoke", action="store_true",
                   help="a tiny run that finishes in seconds: checks the pipeline, learns "
                        "nothing")
    if scenario_option:
        p.add_argument("--scenario", action="append", default=None, metavar="NAME",
                       help=f"training scenario (repeat for several; default "
                            f"{' and '.join(DEFAULT_SCENARIOS)})")
    if default_crowd is not None:
        p.add_argument("--crowd", default=default_crowd, metavar="SPEC",
                       help="policy SPEC of the other walkers")
    p.add_argument("--action-repeat", type=positive_int, default=DEFAULT_ACTION_REPEAT,
                   help="physics steps each action is held for")
    p.add_argument("--n-neighbours", type=int, default=DEFAULT_NEIGHBOURS,
                   help="neighbour slots of the extended observation")
    p.add_argument("--max-cycles", type=positive_int, default=2000,
                   help="physics steps before an episode is truncated")
    p.add_argument("--n-rays", type=int, default=0, help="rays of the range scan appended to "
                   "the extended observation (0: none; docs/obstacles.md)")
    p.add_argument("--max-range", type=float, default=5.0, help="range of each ray, m")
    return p


def scenarios(args) -> list[str]:
    return list(args.scenario or DEFAULT_SCENARIOS)


# -- environments ------------------------------------------------------------------------------

def make_single_env(scenario: str, crowd: str = "estimating",
                    action_repeat: int = DEFAULT_ACTION_REPEAT,
                    n_neighbours: int = DEFAULT_NEIGHBOURS, max_cycles: int = 2000,
                    n_rays: int = 0, max_range: float = 5.0):
    """The single-robot environment as the learner sees it: extended observation (with a
    range scan of ``n_rays``), actions rescaled to [-1, 1] (what SB3's Gaussian policy
    expects), episode statistics recorded."""
    import gymnasium
    from stable_baselines3.common.monitor import Monitor

    from policies.gym_registration import make_single_robot_env

    env = make_single_robot_env(crowd_policies=crowd, observation="extended",
                                n_neighbours=n_neighbours, action_repeat=action_repeat,
                                scenario=scenario, max_cycles=max_cycles, n_rays=n_rays,
                                max_range=max_range)
    one = np.ones(3, dtype=np.float32)
    env = gymnasium.wrappers.RescaleAction(env, -one, one)
    return Monitor(env, info_keywords=("is_success",))


class ActionRepeat(BaseParallelWrapper):
    """A PettingZoo parallel wrapper that holds each agent's action for ``repeat`` steps and
    sums its rewards, so the multi-agent learners decide at the same rate as the single-robot
    one. An agent that finishes within the ``repeat`` steps reports its last observation."""

    def __init__(self, env, repeat: int):
        super().__init__(env)
        self.repeat = int(repeat)

    def step(self, actions):
        observations, terminations, truncations, infos = {}, {}, {}, {}
        rewards = {a: 0.0 for a in self.env.agents}
        for _ in range(self.repeat):
            obs, rew, term, trunc, info = self.env.step({a: actions[a] for a in self.env.agents})
            observations.update(obs)
            terminations.update(term)
            truncations.update(trunc)
            infos.update(info)
            for a, r in rew.items():
                rewards[a] += r
            if not self.env.agents:
                break
        rewards = {a: rewards[a] for a in observations}
        return observations, rewards, terminations, truncations, infos


def make_parallel_env(scenario: str, action_repeat: int = DEFAULT_ACTION_REPEAT,
                      n_neighbours: int = DEFAULT_NEIGHBOURS, max_cycles: int = 2000):
    """The parallel environment, unchanged but for the extended observation and the held
    actions, as the multi-agent learners see it."""
    from recursive_crowd_env import parallel_env

    env = parallel_env(scenario=scenario, observation="extended", n_neighbours=n_neighbours,
                       max_cycles=max_cycles)
    return ActionRepeat(env, action_repeat) if action_repeat > 1 else env


def learn_sb3(model, timesteps: int, time_limit: float | None, track_success: bool):
    """Run ``model.learn`` with a training curve and a wall-time limit (s).

    Returns ``(curve, wall_s)``. The curve gets a row at the end of every rollout: the mean
    return over SB3's episode buffer and, with ``track_success``, the success rate.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    curve = Curve()

    class Record(BaseCallback):
        def _on_rollout_end(self) -> None:
            episodes = list(self.model.ep_info_buffer)
            ret = np.mean([e["r"] for e in episodes]) if episodes else None
            succ = self.model.ep_success_buffer if track_success else None
            curve.add(self.num_timesteps, ret, np.mean(succ) if succ else None, len(episodes))
            row = curve.rows[-1]
            extra = f"  success {row['success']}" if track_success else ""
            print(f"{row['timesteps']:>8} steps {row['wall_s']:>7.1f} s  return "
                  f"{row['episode_return']}{extra}", flush=True)

        def _on_step(self) -> bool:
            return time_limit is None or curve.elapsed() < time_limit

    started = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=Record())
    return curve, time.perf_counter() - started


def sb3_vec_env(par_env, n_copies: int, seed: int):
    """SuperSuit's path from a PettingZoo parallel env to an SB3 ``VecEnv`` with one slot per
    agent and copy: ``black_death_v3`` -> ``pettingzoo_env_to_vec_env_v1`` ->
    ``concat_vec_envs_v1``.

    SuperSuit's SB3 wrapper has no working ``seed()`` (its ``ConcatVecEnv`` lacks one, so SB3's
    ``PPO(seed=...)`` raises); the returned wrapper stores the seed and passes it to the next
    reset, where ``ConcatVecEnv`` gives copy ``i`` the seed ``seed + i``.
    """
    import supersuit as ss
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    class SeededSB3VecEnv(SB3VecEnvWrapper):
        _pending_seed: int | None = None

        def seed(self, seed=None):
            self._pending_seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def reset(self, seed=None, options=None):
            seed = self._pending_seed if seed is None else seed
            self._pending_seed = None
            observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
            return observations

    env = ss.black_death_v3(par_env)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, n_copies, num_cpus=0, base_class="gymnasium")
    wrapped = SeededSB3VecEnv(vec)
    wrapped.seed(seed)
    return wrapped


def save_sb3_run(model, venv, args, curve, training: dict[str, Any], title: str,
                 check_scenario: str, unit: str, wall: float,
                 success_label: str = "goal reached, last 100 episodes") -> dict[str, Any]:
    """Save a finished SB3 run: the model and its normalisation, the numpy actor
    (``policy.npz``), the training curve, one check episode and ``train.json``."""
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    npz = export_sb3(model, venv, out / "policy.npz", n_neighbours=args.n_neighbours,
                     action_repeat=args.action_repeat, training=training,
                     n_rays=getattr(args, "n_rays", 0), max_range=getattr(args, "max_range", 5.0))
    files = curve.write(out, title, success_label)
    check = drive_episode(npz, scenario=check_scenario, max_cycles=training["max_cycles"])
    summary = {**training, "curve": curve.rows, "check_episode": check}
    write_json(out / "train.json", summary)
    print(f"policy: {npz}\ncurve: {files[1]}\ntrained {model.num_timesteps} {unit} in "
          f"{wall:.0f} s; check episode: {check}")
    venv.close()
    return summary


def versions() -> dict[str, str]:
    """Python and the installed versions of the training stack (missing packages left out)."""
    found = provenance.versions(("numpy", "torch", "stable_baselines3", "supersuit", "ray",
                                 "gymnasium", "pettingzoo"))
    return {"python": platform.python_version(),
            **{name: v for name, v in found.items() if v is not None}}


# -- curves and run records --------------------------------------------------------------------

class Curve:
    """Training curve rows (timesteps, wall seconds, mean episode return, success rate)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, float | None]] = []
        self.started = time.perf_counter()

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def add(self, timesteps: int, episode_return: float | None,
            success: float | None = None, episodes: int | None = None) -> None:
        self.rows.append({"timesteps": int(timesteps),
                          "wall_s": round(time.perf_counter() - self.started, 2),
                          "episode_return": _float(episode_return),
                          "success": _float(success), "episodes": episodes})

    def write(self, out: Path, title: str,
              success_label: str = "goal reached, last 100 episodes") -> list[Path]:
        out.mkdir(parents=True, exist_ok=True)
        csv_path = out / "curve.csv"
        with open(csv_path, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=["timesteps", "wall_s", "episode_return",
                                                    "success", "episodes"])
            writer.writeheader()
            writer.writerows(self.rows)
        return [csv_path, plot_curve(self.rows, out / "curve.png", title, success_label)]


def _float(value) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if np.isfinite(value) else None


def plot_curve(rows: Sequence[dict[str, Any]], path: Path, title: str,
               success_label: str = "goal reached, last 100 episodes") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [r["timesteps"] for r in rows]
    ret = [np.nan if r["episode_return"] is None else r["episode_return"] for r in rows]
    succ = [np.nan if r["success"] is None else r["success"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.0, 3.4), dpi=100)
    ax.plot(t, ret, color="tab:blue", marker=".", label="mean episode return")
    ax.set_xlabel("decisions (timesteps)")
    ax.set_ylabel("episode return, last 100 episodes", color="tab:blue")
    if not np.all(np.isnan(succ)):
        ax2 = ax.twinx()
        ax2.plot(t, succ, color="tab:green", marker=".", label=success_label)
        ax2.set_ylim(-0.05, 1.05)
        ax2.set_ylabel(success_label, color="tab:green")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def write_json(path: Path, data: Any) -> None:
    """A training record as JSON: keys sorted, anything else (paths, numpy scalars) as text."""
    provenance.write_json(path, data, sort_keys=True, default=str)


def drive_episode(npz: Path, scenario: str = "head_on", crowd: str = "straight",
                  seed: int = 0, max_cycles: int | None = None) -> dict[str, Any]:
    """One benchmark-style episode (paper observation; the extended one for a policy with a
    range scan) with the exported policy as walker_0: the check every script ends with, so a
    bad export fails the run, not the benchmark."""
    from policies.learned import load_learned_policy
    from policies.registry import make_policy
    from policies.rollout import run_episode
    from recursive_crowd_env import parallel_env

    kwargs: dict[str, Any] = {"scenario": scenario}
    if max_cycles is not None:
        kwargs["max_cycles"] = max_cycles
    learned = load_learned_policy(npz)
    if learned.n_rays:
        obs = learned.spec["observation"]
        kwargs.update(observation="extended", n_neighbours=learned.n_neighbours,
                      n_rays=learned.n_rays, max_range=float(obs.get("max_range", 5.0)))
    env = parallel_env(**kwargs)
    agents = env.possible_agents
    policies = {agents[0]: learned,
                **{a: make_policy(crowd) for a in agents[1:]}}
    record = run_episode(env, policies, seed=seed)
    env.close()
    return {"steps": record.steps, "goal_steps": record.goal_steps,
            "collisions": len(record.collisions), "truncated": record.truncated}
