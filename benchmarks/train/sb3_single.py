"""PPO (Stable-Baselines3) for one robot walking among reference agents, as in CrowdNav.

The learner is walker_0 of :class:`recursive_crowd_env.SingleRobotEnv` with the extended
observation (the paper's 26 dims + goal + nearest neighbours), deciding every
``--action-repeat`` physics steps; the other walkers run ``--crowd`` (default ``estimating``).
One environment per ``--scenario`` (default head_on and crossing) is stepped in a
``DummyVecEnv`` behind ``VecNormalize`` (observations and rewards).

    python -m benchmarks.train.sb3_single --timesteps 20000 --out runs/train/sb3_single
    recursive-crowd-bench compare --scenario head_on \\
        --policies learned:runs/train/sb3_single/policy.npz,estimating \\
        --policies estimating,estimating

Outputs in ``--out``: ``policy.npz`` (the actor as a numpy MLP with the observation
normalisation: what ``learned:PATH`` loads, no torch needed), ``model.zip`` and
``vecnormalize.pkl`` (SB3's own files, for resuming; they are pickles, so treat them as trusted
code), ``curve.csv`` / ``curve.png`` and ``train.json`` (arguments, versions, wall time).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from . import common

SMOKE_TIMESTEPS = 128


def train(args) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)  # the env, not the tiny MLP, is the bottleneck; leave cores free
    names = common.scenarios(args)
    max_cycles = 300 if args.smoke else args.max_cycles
    timesteps = SMOKE_TIMESTEPS if args.smoke else args.timesteps

    def maker(scenario):
        return lambda: common.make_single_env(
            scenario, crowd=args.crowd, action_repeat=args.action_repeat,
            n_neighbours=args.n_neighbours, max_cycles=max_cycles, n_rays=args.n_rays,
            max_range=args.max_range)

    venv = VecNormalize(DummyVecEnv([maker(s) for s in names]), norm_obs=True,
                        norm_reward=True, clip_obs=10.0, gamma=0.99)
    n_steps = 32 if args.smoke else 512
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=min(64, n_steps * len(names)),
                n_epochs=10, learning_rate=3e-4, gamma=0.99, gae_lambda=0.95, ent_coef=0.0,
                policy_kwargs={"net_arch": [64, 64]}, seed=args.seed, device="cpu", verbose=0)
    curve, wall = common.learn_sb3(model, timesteps, args.time_limit, track_success=True)

    training = {"script": "benchmarks.train.sb3_single", "algorithm": "PPO",
                "library": "stable-baselines3", "scenarios": names, "crowd": args.crowd,
                "timesteps": int(model.num_timesteps), "seed": args.seed,
                "max_cycles": max_cycles, "smoke": bool(args.smoke),
                "wall_s": round(wall, 1), "versions": common.versions()}
    title = f"PPO single robot ({', '.join(names)}; crowd {args.crowd}; seed {args.seed})"
    return common.save_sb3_run(model, venv, args, curve, training, title, names[0],
                               "decisions", wall)


def main(argv: Sequence[str] | None = None) -> int:
    parser = common.base_parser(__doc__.split("\n\n")[0], default_timesteps=20_000,
                                default_out="runs/train/sb3_single")
    train(parser.parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
