"""Learned policies: an MLP exported by the training scripts, evaluated with numpy alone.

The training scripts in ``benchmarks/train`` save the actor of a trained policy as a plain
``.npz`` file: the weights ``W0, b0, W1, b1, ...`` (``W`` of shape (out, in), as torch stores
them), the observation normalisation ``obs_mean`` / ``obs_var``, and a JSON ``spec``::

    {"format": "recursive-crowd-mlp", "version": 1,
     "layers": [33, 64, 64, 3], "activation": "tanh",
     "observation": {"kind": "extended", "dim": 33, "n_neighbours": 1,
                     "partner_frame": "trunk", "clip": 10.0, "epsilon": 1e-8},
     "action": {"network_low": [-1, -1, -1], "network_high": [1, 1, 1],
                "low": [...], "high": [...], "repeat": 10},
     "training": {...}}

The action is ``low + (clip(mlp(x), network_low, network_high) - network_low) * (high - low) /
(network_high - network_low)`` with ``x = clip((obs - obs_mean) / sqrt(obs_var + epsilon),
-clip, clip)``: the deterministic (mean) action of a Gaussian PPO actor. It is held for
``repeat`` calls of ``act``, the control period the policy was trained at.

The file is read with ``allow_pickle=False``: loading it runs no code, so a model file from
anyone can be benchmarked (Stable-Baselines3 ``.zip`` archives hold pickles and are refused).
A policy trained on the extended observation rebuilds it from the walker's ``info`` when the
environment hands it the paper's 26 dims, as the benchmark's environment does.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from recursive_crowd_env.constants import OBS_DIM
from recursive_crowd_env.infos import WalkerInfo
from recursive_crowd_env.observations import extended_observation

FORMAT = "recursive-crowd-mlp"
VERSION = 1
ACTIVATIONS = ("tanh", "relu", "identity")


@dataclass
class MLP:
    """Fully connected network with one activation between layers and a linear output."""

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    activation: str
    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_clip: float | None
    obs_epsilon: float
    network_low: np.ndarray
    network_high: np.ndarray
    low: np.ndarray
    high: np.ndarray

    def normalise(self, observation: np.ndarray) -> np.ndarray:
        x = (np.asarray(observation, dtype=np.float64) - self.obs_mean) / np.sqrt(
            self.obs_var + self.obs_epsilon)
        if self.obs_clip is not None:
            x = np.clip(x, -self.obs_clip, self.obs_clip)
        return x

    def forward(self, observation: np.ndarray) -> np.ndarray:
        """Raw network output for (..., in) observations."""
        h = self.normalise(observation)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w.T + b
            if k < last:
                if self.activation == "tanh":
                    h = np.tanh(h)
                elif self.activation == "relu":
                    h = np.maximum(h, 0.0)
        return h

    def action(self, observation: np.ndarray) -> np.ndarray:
        out = np.clip(self.forward(observation), self.network_low, self.network_high)
        scale = (self.high - self.low) / (self.network_high - self.network_low)
        return (self.low + (out - self.network_low) * scale).astype(np.float32)


class LearnedPolicy:
    """The policy interface around an :class:`MLP`; deterministic."""

    def __init__(self, mlp: MLP, spec: dict[str, Any], name: str):
        self.mlp = mlp
        self.spec = spec
        self.name = name
        self.explanation: dict[str, Any] | None = None
        obs = spec["observation"]
        self.kind = obs["kind"]
        self.dim = int(obs["dim"])
        self.n_neighbours = int(obs.get("n_neighbours", 0))
        self.n_rays = int(obs.get("n_rays", 0))
        self.repeat = int(spec["action"].get("repeat", 1))
        self._calls = 0
        self._held: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        self._calls = 0
        self._held = None
        self.explanation = None

    def features(self, observation: np.ndarray, info: WalkerInfo) -> np.ndarray:
        observation = np.asarray(observation, dtype=np.float64).reshape(-1)
        if observation.shape == (self.dim,):
            return observation
        if self.n_rays:
            raise ValueError(f"policy {self.name!r} was trained with a range scan of "
                             f"{self.n_rays} rays, which only the environment measures: run it "
                             f"on observation='extended' with n_rays={self.n_rays}, "
                             f"n_neighbours={self.n_neighbours}")
        if self.kind == "extended" and observation.shape[0] >= OBS_DIM:
            return extended_observation(observation[:OBS_DIM], info, self.n_neighbours)
        raise ValueError(f"policy {self.name!r} was trained on {self.dim}-dim {self.kind!r} "
                         f"observations and got shape {observation.shape}")

    def act(self, observation: np.ndarray, info: WalkerInfo) -> np.ndarray:
        if self._held is None or self._calls % self.repeat == 0:
            self._held = self.mlp.action(self.features(observation, info))
        self._calls += 1
        return self._held.copy()


# -- the file format ---------------------------------------------------------------------------

def save_mlp_npz(path: str | Path, weights: list[np.ndarray], biases: list[np.ndarray],
                 spec: dict[str, Any], obs_mean: np.ndarray | None = None,
                 obs_var: np.ndarray | None = None) -> Path:
    """Write an MLP in the format :func:`load_learned_policy` reads; ``spec`` gets ``format``,
    ``version`` and ``layers`` filled in. Checks the result loads before returning."""
    path = Path(path)
    weights = [np.asarray(w, dtype=np.float32) for w in weights]
    biases = [np.asarray(b, dtype=np.float32) for b in biases]
    layers = [int(weights[0].shape[1])] + [int(w.shape[0]) for w in weights]
    spec = {**spec, "format": FORMAT, "version": VERSION, "layers": layers}
    dim = layers[0]
    arrays: dict[str, np.ndarray] = {
        "spec": np.array(json.dumps(spec, sort_keys=True)),
        "obs_mean": np.zeros(dim) if obs_mean is None else np.asarray(obs_mean, np.float64),
        "obs_var": np.ones(dim) if obs_var is None else np.asarray(obs_var, np.float64),
    }
    for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
        arrays[f"W{k}"], arrays[f"b{k}"] = w, b
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    read_mlp_npz(path)
    return path


def read_mlp_npz(path: str | Path) -> tuple[MLP, dict[str, Any]]:
    """Read and validate an MLP file; every problem is a ``ValueError`` naming the file."""
    path = Path(path)

    def bad(why: str) -> ValueError:
        return ValueError(f"learned policy file {str(path)!r}: {why}")

    if not path.is_file():
        raise bad("no such file")
    if path.suffix == ".zip":
        raise bad("a Stable-Baselines3 .zip archive holds pickled objects, which can run code "
                  "when loaded, so it is not read here; use the .npz the training scripts "
                  "export next to it")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: np.asarray(data[key]) for key in data.files}
    except Exception as exc:  # a corrupt archive can fail in many layers (zip, zlib, npy)
        raise bad(f"not a readable .npz (corrupt or truncated?): "
                  f"{type(exc).__name__}: {exc}") from None
    if "spec" not in arrays:
        raise bad("no 'spec' entry: not a model exported by benchmarks/train")
    try:
        spec = json.loads(str(arrays["spec"]))
    except (ValueError, TypeError, RecursionError) as exc:
        raise bad(f"its spec is not JSON: {exc}") from None
    if not isinstance(spec, dict) or spec.get("format") != FORMAT:
        raise bad(f"format is {spec.get('format') if isinstance(spec, dict) else spec!r}, "
                  f"expected {FORMAT!r}")
    if spec.get("version") != VERSION:
        raise bad(f"format version {spec.get('version')!r}; this code reads version {VERSION}")
    try:
        return _build(arrays, spec), spec
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise bad(f"inconsistent contents: {type(exc).__name__}: {exc}") from None


def _build(arrays: dict[str, np.ndarray], spec: dict[str, Any]) -> MLP:
    layers = [int(n) for n in spec["layers"]]
    if len(layers) < 2 or min(layers) < 1:
        raise ValueError(f"layers {layers} must list at least input and output sizes")
    activation = spec["activation"]
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation {activation!r} not one of {ACTIVATIONS}")
    weights, biases = [], []
    for k in range(len(layers) - 1):
        w = arrays[f"W{k}"].astype(np.float64)
        b = arrays[f"b{k}"].astype(np.float64)
        if w.shape != (layers[k + 1], layers[k]) or b.shape != (layers[k + 1],):
            raise ValueError(f"layer {k}: W{k} {w.shape}, b{k} {b.shape} do not match "
                             f"layers {layers}")
        weights.append(w)
        biases.append(b)
    if f"W{len(layers) - 1}" in arrays:
        raise ValueError(f"more weight arrays than layers {layers}")
    obs = spec["observation"]
    dim = int(obs["dim"])
    if dim != layers[0]:
        raise ValueError(f"observation dim {dim} != input layer {layers[0]}")
    if obs["kind"] not in ("paper", "extended"):
        raise ValueError(f"observation kind {obs['kind']!r}")
    if obs["kind"] == "extended" and dim != OBS_DIM + 2 + 5 * int(obs["n_neighbours"]) + int(
            obs.get("n_rays", 0)):
        raise ValueError(f"extended observation of dim {dim} with {obs['n_neighbours']} "
                         f"neighbours and {obs.get('n_rays', 0)} rays")
    if obs["kind"] == "paper" and dim != OBS_DIM:
        raise ValueError(f"paper observation of dim {dim}")
    mean, var = arrays["obs_mean"].astype(np.float64), arrays["obs_var"].astype(np.float64)
    if mean.shape != (dim,) or var.shape != (dim,) or (var < 0).any():
        raise ValueError("obs_mean / obs_var must be (dim,), variances >= 0")
    act = spec["action"]
    out = layers[-1]
    vectors = {key: np.asarray(act[key], dtype=np.float64)
               for key in ("network_low", "network_high", "low", "high")}
    for key, value in vectors.items():
        if value.shape != (out,):
            raise ValueError(f"action {key} has shape {value.shape}, expected ({out},)")
    if not (vectors["network_low"] < vectors["network_high"]).all() or not (
            vectors["low"] <= vectors["high"]).all():
        raise ValueError("action bounds must have low < high")
    if int(act.get("repeat", 1)) < 1:
        raise ValueError("action repeat must be >= 1")
    clip = obs.get("clip")
    epsilon = float(obs.get("epsilon", 0.0))
    for value in [*weights, *biases, mean, var, *vectors.values()]:
        if not np.isfinite(value).all():
            raise ValueError("weights, normalisation and bounds must be finite")
    _check_action_scaling(vectors)
    if not (math.isfinite(epsilon) and epsilon >= 0):
        raise ValueError(f"observation epsilon must be finite and >= 0, got {epsilon!r}")
    if clip is not None and not (math.isfinite(float(clip)) and float(clip) > 0):
        raise ValueError(f"observation clip must be finite and > 0 (or absent), got {clip!r}")
    if epsilon < 0 or (var + epsilon <= 0).any():
        raise ValueError("obs_var + epsilon must be > 0")
    return MLP(weights=weights, biases=biases, activation=activation, obs_mean=mean,
               obs_var=var, obs_clip=None if clip is None else float(clip), obs_epsilon=epsilon,
               **vectors)


MAX_ACTION_BOUND = 1e6
"""Largest magnitude of an action or network bound: the rescaling between them stays finite."""

MIN_NETWORK_RANGE = 1e-6
"""Smallest ``network_high - network_low``: the rescaling divides by it."""


def _check_action_scaling(vectors: dict[str, np.ndarray]) -> None:
    # Bounds near the float limit overflow (high - low) to inf, and a range of a few
    # subnormals divides to inf: either turns every action into NaN.
    for key, value in vectors.items():
        if (np.abs(value) > MAX_ACTION_BOUND).any():
            raise ValueError(f"action {key} {value.tolist()} must lie in "
                             f"[{-MAX_ACTION_BOUND:g}, {MAX_ACTION_BOUND:g}]")
    span = vectors["network_high"] - vectors["network_low"]
    if (span < MIN_NETWORK_RANGE).any():
        raise ValueError(f"action network_high - network_low {span.tolist()} must be >= "
                         f"{MIN_NETWORK_RANGE:g}")


def load_learned_policy(path: str | Path) -> LearnedPolicy:
    """The policy saved at ``path`` (an ``.npz`` from ``benchmarks/train``), named
    ``learned:<file name>``; ``ValueError`` naming the file if it cannot be used."""
    mlp, spec = read_mlp_npz(path)
    return LearnedPolicy(mlp, spec, name=f"learned:{Path(path).name}")


SHIPPED_PPO = "data/ppo/policy.npz"
"""The crowd policy the package ships, relative to the ``policies`` package: PPO with
parameter sharing on a mix of scenarios (``benchmarks.train.ppo_crowd``; docs/training.md)."""


def shipped_ppo_policy() -> LearnedPolicy:
    """The shipped crowd policy (SPEC ``ppo``), read with numpy alone."""
    path = resources.files("policies").joinpath(SHIPPED_PPO)
    with resources.as_file(path) as file:
        mlp, spec = read_mlp_npz(file)
    return LearnedPolicy(mlp, spec, name="ppo")
