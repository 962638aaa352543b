"""The tuning and reporting seed blocks never share an episode."""

import numpy as np

from benchmarks.seed_blocks import CHECKED_EPISODES, REPORTING_SEED, TUNING_SEED, block_of


def _episode_seeds(base: int, n: int) -> np.ndarray:
    from benchmarks.runspec import episode_seed

    return np.array([episode_seed(base, i) for i in range(n)], dtype=np.uint64)


def test_the_blocks_share_no_episode_seed():
    tuning = _episode_seeds(TUNING_SEED, CHECKED_EPISODES)
    reporting = _episode_seeds(REPORTING_SEED, CHECKED_EPISODES)
    assert np.intersect1d(tuning, reporting).size == 0
    assert block_of(TUNING_SEED) == "tuning" and block_of(REPORTING_SEED) == "reporting"
    assert block_of(7) == "other"
