"""Training integrations for learned policies (extra: ``pip install 'recursive-crowd[rl]'``).

- :mod:`benchmarks.train.sb3_single`: PPO (Stable-Baselines3) on the single-robot setting;
- :mod:`benchmarks.train.sb3_shared`: PPO with parameter sharing through SuperSuit on the
  multi-agent setting;
- :mod:`benchmarks.train.ppo_crowd`: PPO with parameter sharing on the batched environment,
  over a mix of scenarios (what trained the shipped ``ppo`` policy);
- :mod:`benchmarks.train.rllib_mappo`: multi-agent PPO with RLlib, local or on a Ray cluster.

Each writes ``policy.npz``, which the benchmark loads as ``learned:PATH`` with numpy alone
(:mod:`policies.learned`). See ``benchmarks/train/README.md``.
"""
