"""Multi-agent PPO with RLlib on the parallel environment, locally or on a Ray cluster.

The environment is the project's ``CrowdParallelEnv`` (extended observation, held actions),
wrapped in RLlib's ``ParallelPettingZooEnv``; walkers that finish early simply stop appearing in
the dicts, and ``"__all__"`` goes True when every walker is done, which RLlib's multi-agent
episodes handle as they are. All walkers map to one shared policy (``shared``): PPO with
parameter sharing and a per-agent critic, i.e. MAPPO's decentralised-critic form (no
centralised value function over ``env.state()``).

    python -m benchmarks.train.rllib_mappo --timesteps 20000 --out runs/train/rllib_mappo
    python -m benchmarks.train.rllib_mappo --address ray://head:10001 --num-env-runners 8 ...

The only change to run on a cluster is ``--address`` (passed to ``ray.init``); the project must
be installed on the cluster's nodes (``pip install 'recursive-crowd[rl]'``).

Outputs in ``--out``: ``policy.npz`` (the shared actor as a numpy MLP: what ``learned:PATH``
loads), ``checkpoint/`` (RLlib's own, pickles: trusted code), ``curve.csv`` / ``curve.png`` and
``train.json``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path

from . import common, export

SMOKE_TIMESTEPS = 200
ENV_NAME = "recursive_crowd_parallel"


def env_creator(config: dict):
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    return ParallelPettingZooEnv(common.make_parallel_env(
        config["scenario"], action_repeat=config["action_repeat"],
        n_neighbours=config["n_neighbours"], max_cycles=config["max_cycles"]))


def build_config(args, scenario: str, max_cycles: int):
    from ray.rllib.algorithms.ppo import PPOConfig

    fragment = 100 if args.smoke else 200
    runners = max(args.num_env_runners, 0)
    batch = fragment * max(runners, 1)
    if not args.smoke:
        batch = max(batch, 2000)
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"scenario": scenario,
                                           "action_repeat": args.action_repeat,
                                           "n_neighbours": args.n_neighbours,
                                           "max_cycles": max_cycles})
        .env_runners(num_env_runners=runners, rollout_fragment_length=fragment,
                     num_cpus_per_env_runner=1)
        .training(train_batch_size_per_learner=batch, minibatch_size=min(128, batch),
                  num_epochs=2 if args.smoke else 10, lr=3e-4, gamma=0.99, lambda_=0.95)
        .multi_agent(policies={"shared"}, policy_mapping_fn=_shared)
        .rl_module(model_config={"fcnet_hiddens": [64, 64], "fcnet_activation": "tanh"})
        .debugging(seed=args.seed)
    )


def _shared(agent_id, *args, **kwargs) -> str:
    return "shared"


def train(args) -> dict:
    import ray
    from ray.tune.registry import register_env

    names = common.scenarios(args)
    if len(names) > 1:
        print(f"rllib_mappo trains on one scenario; using {names[0]!r}", file=sys.stderr)
    scenario = names[0]
    max_cycles = 300 if args.smoke else args.max_cycles
    timesteps = SMOKE_TIMESTEPS if args.smoke else args.timesteps
    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(num_cpus=max(args.num_env_runners, 1) + 1, include_dashboard=False,
                 log_to_driver=False)
    try:
        register_env(ENV_NAME, env_creator)
        algo = build_config(args, scenario, max_cycles).build_algo()
        curve = common.Curve()
        started = time.perf_counter()
        sampled = 0
        while sampled < timesteps and (args.time_limit is None
                                       or curve.elapsed() < args.time_limit):
            result = algo.train()
            runners = result.get("env_runners", {})
            sampled = int(result.get("num_env_steps_sampled_lifetime",
                                     runners.get("num_env_steps_sampled_lifetime", 0)))
            ret = runners.get("episode_return_mean")
            agents = max(len(runners.get("agent_episode_returns_mean", {}) or {}), 1)
            curve.add(sampled, None if ret is None else ret / agents, None,
                      runners.get("num_episodes_lifetime"))
            row = curve.rows[-1]
            print(f"{sampled:>8} steps {row['wall_s']:>7.1f} s  return per walker "
                  f"{row['episode_return']}", flush=True)
        wall = time.perf_counter() - started
        out = Path(args.out).resolve()
        out.mkdir(parents=True, exist_ok=True)
        algo.save_to_path(str(out / "checkpoint"))
        module = algo.get_module("shared")
        training = {"script": "benchmarks.train.rllib_mappo",
                    "algorithm": "PPO, one shared policy (decentralised critic)",
                    "library": "ray[rllib]", "scenarios": [scenario], "timesteps": sampled,
                    "seed": args.seed, "max_cycles": max_cycles, "smoke": bool(args.smoke),
                    "address": args.address, "num_env_runners": args.num_env_runners,
                    "wall_s": round(wall, 1), "versions": common.versions()}
        npz = export_rllib(module, out / "policy.npz", n_neighbours=args.n_neighbours,
                           action_repeat=args.action_repeat, training=training)
        algo.stop()
    finally:
        ray.shutdown()
    files = curve.write(out, f"RLlib PPO, shared policy ({scenario}; seed {args.seed})")
    check = common.drive_episode(npz, scenario=scenario, max_cycles=max_cycles)
    summary = {**training, "curve": curve.rows, "check_episode": check}
    common.write_json(out / "train.json", summary)
    print(f"policy: {npz}\ncurve: {files[1]}\ntrained {sampled} env steps in {wall:.0f} s; "
          f"check episode: {check}")
    return summary


def export_rllib(module, path: Path, *, n_neighbours: int, action_repeat: int,
                 training: dict) -> Path:
    """RLlib's default ``normalize_actions=True`` maps the module's [-1, 1] output to the
    action box (clipping first), which is what the ``.npz`` records."""
    weights, biases, activation = export.rllib_actor(module)
    out = weights[-1].shape[0]
    return export.export_npz(path, weights, biases, activation, n_neighbours=n_neighbours,
                             action_repeat=action_repeat, network_low=[-1.0] * out,
                             network_high=[1.0] * out, training=training)


def main(argv: Sequence[str] | None = None) -> int:
    parser = common.base_parser(__doc__.split("\n\n")[0], default_timesteps=20_000,
                                default_out="runs/train/rllib_mappo", default_crowd=None)
    parser.add_argument("--address", default=None,
                        help="Ray cluster address for ray.init (default: a local Ray)")
    parser.add_argument("--num-env-runners", type=int, default=0,
                        help="RLlib env runners (0: sample in the driver)")
    train(parser.parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
