"""PPO with parameter sharing (Stable-Baselines3 through SuperSuit) on the multi-agent setting.

Every walker of the parallel environment is a learner and all share one policy: SuperSuit
turns the PettingZoo parallel env into a vector env with one slot per walker, which SB3's PPO
trains like independent environments. The environment is the project's, unchanged but for the
extended observation (``observation="extended"``) and held actions (``--action-repeat``)::

    env = supersuit.black_death_v3(parallel_env)          # constant agent set
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)      # one slot per walker
    vec = supersuit.concat_vec_envs_v1(vec, n_copies, base_class="gymnasium")

Walkers that reach their goal early: ``pettingzoo_env_to_vec_env_v1`` asserts a constant agent
set, so ``black_death_v3`` keeps a finished walker's slot alive with an all-zero observation and
zero reward and ignores its actions until the whole episode ends (see
``benchmarks/train/common.py``). The SB3 wrapper comes from :func:`common.sb3_vec_env`, which
adds the ``seed()`` SuperSuit's lacks.

    python -m benchmarks.train.sb3_shared --timesteps 20000 --out runs/train/sb3_shared

Outputs in ``--out`` as for :mod:`benchmarks.train.sb3_single` (``policy.npz`` is the shared
actor, for any walker).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from . import common

SMOKE_TIMESTEPS = 256


def train(args) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    torch.set_num_threads(1)
    names = common.scenarios(args)
    if len(names) > 1:
        # One SuperSuit vector env holds copies of one environment; a second scenario would
        # need a second vector env, which SB3 cannot concatenate.
        print(f"sb3_shared trains on one scenario; using {names[0]!r}", file=sys.stderr)
    scenario = names[0]
    max_cycles = 300 if args.smoke else args.max_cycles
    timesteps = SMOKE_TIMESTEPS if args.smoke else args.timesteps
    par = common.make_parallel_env(scenario, action_repeat=args.action_repeat,
                                   n_neighbours=args.n_neighbours, max_cycles=max_cycles)
    n_copies = 1 if args.smoke else 2
    venv = common.sb3_vec_env(par, n_copies=n_copies, seed=args.seed)
    venv = VecNormalize(VecMonitor(venv), norm_obs=True, norm_reward=True, clip_obs=10.0,
                        gamma=0.99)
    n_steps = 32 if args.smoke else 256
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=min(64, n_steps * venv.num_envs),
                n_epochs=10, learning_rate=3e-4, gamma=0.99, gae_lambda=0.95,
                policy_kwargs={"net_arch": [64, 64]}, seed=args.seed, device="cpu", verbose=0)
    curve, wall = common.learn_sb3(model, timesteps, args.time_limit, track_success=False)

    training = {"script": "benchmarks.train.sb3_shared", "algorithm": "PPO, shared parameters",
                "library": "stable-baselines3 + supersuit", "scenarios": [scenario],
                "timesteps": int(model.num_timesteps), "seed": args.seed,
                "max_cycles": max_cycles, "smoke": bool(args.smoke), "n_copies": n_copies,
                "wall_s": round(wall, 1), "versions": common.versions()}
    title = f"PPO, parameter sharing ({scenario}; seed {args.seed})"
    return common.save_sb3_run(model, venv, args, curve, training, title, scenario,
                               "walker-decisions", wall)


def main(argv: Sequence[str] | None = None) -> int:
    parser = common.base_parser(__doc__.split("\n\n")[0], default_timesteps=20_000,
                                default_out="runs/train/sb3_shared", default_crowd=None)
    train(parser.parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
