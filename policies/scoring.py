"""What recognition scores: the dims of the state vector it reads and the variance floor.

Recognition (docs/method.md, section 4) scores a sequence against every primitive of the
library with diagonal Gaussian emissions; this module chooses the dims those emissions read
and how far their variances are floored, and shares one floored library among all walkers.
"""

from __future__ import annotations

import numpy as np

from recursive_crowd_env.constants import PARTNER_DIMS

RECOGNITION_DIMS = {
    "all": np.arange(26),
    "motion": np.array([0, 1, 2, 3, 4, 23, 24, 25]),
    "velocity_partner": np.array([0, 1, 2, 23, 24, 25]),
}
"""Named subsets of the 26 dims scored in recognition. With diagonal Gaussians scoring a subset
is exact marginalisation. The gait-phase joints (legs, arms) carry no information about the
interaction and, learned from one sequence each, punish any phase mismatch."""


def scoring_floor(velocity_sd: float = 0.15, partner_sd: float = 0.03,
                  joint_sd: float = 0.03) -> np.ndarray:
    """Per-dim variance floor (26,) applied when scoring: standard deviations of ``velocity_sd``
    (m/s, rad/s) on the trunk velocity, ``joint_sd`` (rad) on the joints and ``partner_sd``
    (m, rad) on the partner dims.

    A primitive learned from one demonstration has tiny variances, so without a floor
    recognition is a brittle nearest neighbour. A loose floor on the walker's own velocity
    (15 cm/s) lets speeds differ from every demonstration, while a tight one on the partner's
    geometry (3 cm) keeps the choice on the primitive whose partner offset fits: the replayed
    swerve is sized for that offset.
    """
    floor = np.full(26, joint_sd ** 2)
    floor[0:3] = velocity_sd ** 2
    floor[PARTNER_DIMS] = partner_sd ** 2
    return floor


def floor_variances(library, floor):
    """``library`` with its variances floored at ``floor`` (scalar or (D,)), for scoring."""
    return library.with_variance_floor(floor)


_FLOORED: dict[tuple[int, bytes], object] = {}


def floored_library(library, floor: np.ndarray):
    """:func:`floor_variances` of ``library`` at ``floor`` (an array), one copy for all callers.

    Every walker of a crowd asks for the same floored library; sharing it shares its
    precomputed scoring tables too. Only the latest one is kept.
    """
    key = (id(library), floor.tobytes())
    if key not in _FLOORED:
        _FLOORED.clear()
        _FLOORED[key] = (library, floor_variances(library, floor))
    return _FLOORED[key][1]
