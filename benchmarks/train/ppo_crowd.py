"""PPO with parameter sharing on the batched environment, trained on a mix of scenarios.

Every walker of every world is a learner and all share one policy. The worlds come in groups
of one scenario and walker count each (:data:`MIX`: ``head_on``, ``crossing``, ``circle`` with
6 and 10 walkers, ``random`` with 4 to 20), each group a
:class:`~recursive_crowd_env.vector_sb3.CrowdSB3VecEnv` (fixed walker slots; a walker that has
left waits in a blank slot until its world resets), joined into one SB3 ``VecEnv`` by
:class:`~recursive_crowd_env.vector_sb3.CrowdMixSB3VecEnv`, behind ``VecNormalize``
(observations and rewards). Actions are learned on [-1, 1] and rescaled to the walker's
bounds. The reward is the environment's, with a heavier contact penalty
(``--collision-penalty``) and personal-space penalty (``--personal-space-penalty``) than its
defaults: the comparison counts an episode with any contact as a collision.

    python -m benchmarks.train.ppo_crowd --timesteps 3000000 --out runs/train/ppo_crowd
    recursive-crowd-bench compare --scenario circle --scenario-arg n_agents=10 \\
        --policies learned:runs/train/ppo_crowd/policy.npz --policies estimating

``--timesteps`` counts walker-decisions (one per live or waiting slot and step). Outputs in
``--out`` as for :mod:`benchmarks.train.sb3_single`; ``train.json`` also records
``timesteps_updated``, the decisions of the rollouts PPO trained on (a run stopped by
``--time-limit`` discards its last, partial rollout): pass it as ``--timesteps`` to reproduce
the policy without depending on the machine's speed. The package ships such a policy as
``ppo`` (``policies/data/ppo/policy.npz``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np

from . import common

MIX: tuple[tuple[str, int, int], ...] = (
    ("head_on", 2, 8), ("crossing", 2, 8), ("circle", 6, 2), ("circle", 10, 3),
    ("random", 4, 4), ("random", 8, 2), ("random", 12, 2), ("random", 16, 1),
    ("random", 20, 2))
"""The training mix: (scenario, walkers, worlds). The crowds get most of the walker slots."""

SMOKE_MIX: tuple[tuple[str, int, int], ...] = (
    ("head_on", 2, 1), ("circle", 6, 1), ("random", 4, 1))
SMOKE_TIMESTEPS = 512
N_NEIGHBOURS = 4  # neighbour slots of the extended observation: the environment's default
N_STEPS = 64  # decisions per slot and rollout
FIXED_SIZE = ("head_on", "crossing", "six_agents")  # scenarios without an n_agents parameter


def make_groups(mix, *, action_repeat: int, n_neighbours: int, max_cycles: int,
                collision_penalty: float, personal_space_penalty: float):
    """One :class:`CrowdSB3VecEnv` per entry of ``mix``."""
    from recursive_crowd_env.vector_sb3 import CrowdSB3VecEnv

    groups = []
    for scenario, walkers, worlds in mix:
        kwargs = None if scenario in FIXED_SIZE else {"n_agents": walkers}
        groups.append(CrowdSB3VecEnv(
            worlds, scenario=scenario, scenario_kwargs=kwargs, observation="extended",
            n_neighbours=n_neighbours, action_repeat=action_repeat, max_cycles=max_cycles,
            collision_penalty=collision_penalty,
            personal_space_penalty=personal_space_penalty))
    return groups


def rescaled_actions(venv):
    """``venv`` with actions on [-1, 1], rescaled to its bounds (what SB3's Gaussian policy
    starts centred on)."""
    import gymnasium
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class RescaledActions(VecEnvWrapper):
        def __init__(self, inner):
            space = inner.action_space
            self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
            one = np.ones(space.shape, np.float32)
            super().__init__(inner, action_space=gymnasium.spaces.Box(-one, one))

        def reset(self):
            return self.venv.reset()

        def step_async(self, actions):
            a = np.clip(np.asarray(actions, np.float64), -1.0, 1.0)
            self.venv.step_async((self.low + (a + 1.0) * 0.5 * (self.high - self.low))
                                 .astype(np.float32))

        def step_wait(self):
            return self.venv.step_wait()

    return RescaledActions(venv)


def learn(model, timesteps: int, time_limit: float | None):
    """``model.learn`` with a curve row per rollout: mean return (SB3's last 100 episodes) and
    the share of the rollout's finished walker-episodes that arrived without any contact."""
    import time

    from stable_baselines3.common.callbacks import BaseCallback

    curve = common.Curve()

    class Record(BaseCallback):
        arrived = clean = finished = 0
        updates = 0

        def _on_rollout_start(self) -> None:
            self.arrived = self.clean = self.finished = 0

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.finished += 1
                    self.arrived += info["is_success"]
                    self.clean += info["is_success"] and info["collisions"] == 0
            return time_limit is None or curve.elapsed() < time_limit

        def _on_rollout_end(self) -> None:
            episodes = list(self.model.ep_info_buffer)
            ret = np.mean([e["r"] for e in episodes]) if episodes else None
            clean = self.clean / self.finished if self.finished else None
            curve.add(self.num_timesteps, ret, clean, self.finished)
            row = curve.rows[-1]
            print(f"{row['timesteps']:>9} steps {row['wall_s']:>7.1f} s  return "
                  f"{row['episode_return']}  clean arrivals {row['success']} "
                  f"({self.finished} walker-episodes)", flush=True)

    record = Record()
    started = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=record)
    return curve, time.perf_counter() - started


def train(args) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from recursive_crowd_env.vector_sb3 import CrowdMixSB3VecEnv

    torch.set_num_threads(1)  # the environment, not the MLP, is the bottleneck; leave cores free
    mix = SMOKE_MIX if args.smoke else MIX
    max_cycles = 300 if args.smoke else args.max_cycles
    timesteps = SMOKE_TIMESTEPS if args.smoke else args.timesteps
    mixed = CrowdMixSB3VecEnv(make_groups(
        mix, action_repeat=args.action_repeat, n_neighbours=args.n_neighbours,
        max_cycles=max_cycles, collision_penalty=args.collision_penalty,
        personal_space_penalty=args.personal_space_penalty))
    venv = VecNormalize(rescaled_actions(mixed), norm_obs=True, norm_reward=True,
                        clip_obs=10.0, gamma=0.99)
    n_steps = 16 if args.smoke else N_STEPS
    rollout = n_steps * venv.num_envs
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=min(2048, rollout),
                n_epochs=5, learning_rate=3e-4, gamma=0.99, gae_lambda=0.95, ent_coef=0.0,
                policy_kwargs={"net_arch": [128, 128]}, seed=args.seed, device="cpu",
                verbose=0)
    curve, wall = learn(model, timesteps, args.time_limit)
    updated = (model.num_timesteps // rollout) * rollout

    training = {"script": "benchmarks.train.ppo_crowd", "algorithm": "PPO, shared parameters",
                "library": "stable-baselines3", "environment": "CrowdVectorEnv",
                "mix": [list(m) for m in mix], "walker_slots": int(venv.num_envs),
                "rollout": int(rollout), "timesteps": int(model.num_timesteps),
                "timesteps_updated": int(updated), "seed": args.seed,
                "max_cycles": max_cycles, "collision_penalty": args.collision_penalty,
                "personal_space_penalty": args.personal_space_penalty,
                "smoke": bool(args.smoke), "wall_s": round(wall, 1),
                "time_limit": args.time_limit, "versions": common.versions()}
    title = (f"PPO, parameter sharing, scenario mix ({venv.num_envs} walker slots; "
             f"seed {args.seed})")
    return common.save_sb3_run(model, venv, args, curve, training, title, "circle",
                               "walker-decisions", wall,
                               success_label="arrived without contact, this rollout")


def main(argv: Sequence[str] | None = None) -> int:
    parser = common.base_parser(__doc__.split("\n\n")[0], default_timesteps=3_000_000,
                                default_out="runs/train/ppo_crowd", default_crowd=None,
                                scenario_option=False)
    parser.set_defaults(n_neighbours=N_NEIGHBOURS)
    parser.add_argument("--collision-penalty", type=float, default=5.0,
                        help="reward per new contact (the environment's default is 1)")
    parser.add_argument("--personal-space-penalty", type=float, default=1.0,
                        help="reward per second closer than the personal-space gap (the "
                             "environment's default is 0.5)")
    train(parser.parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
