"""The keyword arguments of :class:`~recursive_crowd_env.crowd_env.CrowdParallelEnv` and their
checks."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import constants as C
from .noise import check_observation_noise

DEFAULTS: dict[str, Any] = {
    "scenario": "head_on",
    "scenario_kwargs": None,
    "max_cycles": 2000,
    "goal_radius": 0.3,
    "sensing_radius": C.SENSING_RADIUS,
    "observation_noise": 0.0,
    "target_horizon": 5.0,
    "partner_frame": "trunk",
    "observation": "paper",
    "n_neighbours": 4,
    "progress_reward": 1.0,
    "collision_penalty": 1.0,
    "personal_space_penalty": 0.5,
    "personal_space": 0.2,
    "arrival_reward": 1.0,
    "terminate_on_collision": False,
    "kinematics": "holonomic",
    "n_rays": 0,
    "max_range": 5.0,
    "render_mode": None,
    "render_size": 480,
}
"""Every keyword argument of the parallel environment with its default (units in the class
docstring)."""


MAX_RAYS = 360
"""Most rays of a range scan."""

MAX_RANGE = 50.0
"""Longest range of a scan ray, m."""


def check_config(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``DEFAULTS`` updated with ``kwargs``; ``ValueError`` names an unknown or bad argument."""
    unknown = sorted(set(kwargs) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown keyword argument(s) {unknown}; known: {sorted(DEFAULTS)}")
    cfg = {**DEFAULTS, **kwargs}

    def bad(name, why):
        raise ValueError(f"keyword argument {name!r}={cfg[name]!r} {why}")

    for name in ("max_cycles", "n_neighbours", "render_size", "n_rays"):
        value = cfg[name]
        low = 0 if name in ("n_neighbours", "n_rays") else 1
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            bad(name, "must be a positive integer" if low else "must be an integer >= 0")
    if cfg["n_rays"] > MAX_RAYS:
        bad("n_rays", f"must be at most {MAX_RAYS}")
    if cfg["n_rays"] and cfg["observation"] != "extended":
        bad("n_rays", "needs observation='extended' (the paper's 26 dims have no range scan)")
    if not isinstance(cfg["max_range"], (int, float)) or not np.isfinite(cfg["max_range"]) \
            or not 0 < cfg["max_range"] <= MAX_RANGE:
        bad("max_range", f"must be a number in (0, {MAX_RANGE}] m")
    if cfg["kinematics"] not in ("holonomic", "unicycle"):
        bad("kinematics", "must be 'holonomic' or 'unicycle'")
    for name in ("goal_radius", "sensing_radius", "target_horizon"):
        if not isinstance(cfg[name], (int, float)) or not np.isfinite(cfg[name]) or cfg[name] <= 0:
            bad(name, "must be a finite number > 0")
    for name in ("progress_reward", "collision_penalty", "personal_space_penalty",
                 "personal_space", "arrival_reward"):
        if not isinstance(cfg[name], (int, float)) or not np.isfinite(cfg[name]) or cfg[name] < 0:
            bad(name, "must be a finite number >= 0")
    try:
        check_observation_noise(cfg["observation_noise"])
    except ValueError as exc:
        raise ValueError(f"keyword argument {exc}") from None
    if cfg["partner_frame"] not in ("trunk", "reference"):
        bad("partner_frame", "must be 'trunk' or 'reference'")
    if cfg["observation"] not in ("paper", "extended"):
        bad("observation", "must be 'paper' or 'extended'")
    if cfg["render_mode"] not in (None, "human", "rgb_array"):
        bad("render_mode", "must be None, 'human' or 'rgb_array'")
    if not isinstance(cfg["scenario"], str):
        bad("scenario", "must be a scenario name")
    if cfg["scenario_kwargs"] is not None and not isinstance(cfg["scenario_kwargs"], dict):
        bad("scenario_kwargs", "must be a dict")
    return cfg
