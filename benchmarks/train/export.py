"""Writing a trained actor as the ``.npz`` that ``policies.learned`` reads: the deterministic
actor of an SB3 or RLlib PPO model, as plain weight matrices and the observation/action
conventions it was trained with.

torch, Stable-Baselines3 and Ray are imported inside the functions that need them, so this
module imports with the core dependencies alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _linear_stack(modules, where: str) -> tuple[list, list, str]:
    """Weights, biases and the one activation of a Linear/activation stack, in order."""
    import torch.nn as nn

    weights, biases, activations = [], [], set()
    for module in modules:
        if next(module.children(), None) is not None:
            continue  # a container: its leaves follow in modules()
        if isinstance(module, nn.Linear):
            weights.append(module.weight.detach().cpu().numpy())
            biases.append(module.bias.detach().cpu().numpy())
        elif isinstance(module, nn.Tanh):
            activations.add("tanh")
        elif isinstance(module, nn.ReLU):
            activations.add("relu")
        elif isinstance(module, (nn.Flatten, nn.Identity)):
            continue
        else:
            raise ValueError(f"{where}: cannot export layer {module!r}")
    if len(activations) > 1:
        raise ValueError(f"{where}: mixed activations {activations}")
    return weights, biases, (activations.pop() if activations else "identity")


def sb3_actor(policy) -> tuple[list, list, str]:
    """The deterministic actor of an SB3 ``ActorCriticPolicy`` (MLP extractor + action net)."""
    from stable_baselines3.common.distributions import DiagGaussianDistribution

    if not isinstance(policy.action_dist, DiagGaussianDistribution) or policy.squash_output:
        raise ValueError("only unsquashed diagonal-Gaussian SB3 policies are exported")
    modules = [*policy.mlp_extractor.policy_net.modules(), policy.action_net]
    weights, biases, activation = _linear_stack(modules, "SB3 policy")
    if activation == "identity" and len(weights) > 1:
        raise ValueError("SB3 policy: hidden layers without an activation")
    return weights, biases, activation


def rllib_actor(module) -> tuple[list, list, str]:
    """The deterministic actor of RLlib's ``DefaultPPOTorchRLModule``: actor encoder, then the
    first half of the pi head's outputs (the Gaussian's means; the second half is log std,
    unless ``free_log_std``, which RLlib's PPO defaults leave off)."""
    encoder = module.encoder
    # Separate actor/critic encoders unless the value function shares the actor's layers.
    actor = getattr(encoder, "actor_encoder", None) or encoder.encoder
    weights, biases, activation = _linear_stack([*actor.modules(), *module.pi.modules()],
                                                "RLlib module")
    half = weights[-1].shape[0] // 2
    if 2 * half != 2 * int(np.prod(module.action_space.shape)):
        raise ValueError(f"RLlib module: pi head has {weights[-1].shape[0]} outputs, expected "
                         "mean and log std per action dimension (free_log_std is not exported)")
    weights[-1], biases[-1] = weights[-1][:half], biases[-1][:half]
    return weights, biases, activation


def export_npz(path: Path, weights, biases, activation: str, *, n_neighbours: int,
               action_repeat: int, network_low, network_high, training: dict[str, Any],
               obs_mean=None, obs_var=None, obs_clip: float | None = None,
               obs_epsilon: float = 0.0, n_rays: int = 0, max_range: float = 5.0) -> Path:
    """Write the ``.npz`` that ``policies.learned.load_learned_policy`` reads."""
    from policies.learned import save_mlp_npz
    from recursive_crowd_env import constants

    dim = int(np.asarray(weights[0]).shape[1])
    spec = {
        "activation": activation,
        "observation": {"kind": "extended", "dim": dim, "n_neighbours": int(n_neighbours),
                        "partner_frame": "trunk", "clip": obs_clip,
                        "epsilon": float(obs_epsilon), "n_rays": int(n_rays),
                        "max_range": float(max_range)},
        "action": {"network_low": np.asarray(network_low, float).tolist(),
                   "network_high": np.asarray(network_high, float).tolist(),
                   "low": constants.ACTION_LOW.astype(float).tolist(),
                   "high": constants.ACTION_HIGH.astype(float).tolist(),
                   "repeat": int(action_repeat)},
        "training": training,
    }
    return save_mlp_npz(path, weights, biases, spec, obs_mean=obs_mean, obs_var=obs_var)


def export_sb3(model, vec_normalize, path: Path, *, n_neighbours: int, action_repeat: int,
               n_rays: int = 0, max_range: float = 5.0,
               training: dict[str, Any]) -> Path:
    """Export an SB3 PPO model trained on [-1, 1] actions behind ``VecNormalize`` (or None)."""
    weights, biases, activation = sb3_actor(model.policy)
    space = model.action_space
    norm: dict[str, Any] = {}
    if vec_normalize is not None and vec_normalize.norm_obs:
        norm = {"obs_mean": vec_normalize.obs_rms.mean, "obs_var": vec_normalize.obs_rms.var,
                "obs_clip": float(vec_normalize.clip_obs),
                "obs_epsilon": float(vec_normalize.epsilon)}
    return export_npz(path, weights, biases, activation, n_neighbours=n_neighbours,
                      action_repeat=action_repeat, network_low=space.low,
                      network_high=space.high, training=training, n_rays=n_rays,
                      max_range=max_range, **norm)
