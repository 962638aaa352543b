"""Interaction primitives: one left-to-right HMM per demonstrated two-person passing.

>>> from policies.primitives import load_default_library
>>> library = load_default_library()          # 200 primitives, partner frame "reference"

- :func:`generate_recordings` makes the seeded demonstrations (:mod:`.demonstrations`);
- :func:`build_library` trains one primitive per point of view on them (hmmlearn, imported only
  then: it is slow to import);
- :func:`load_default_library` loads the library shipped in ``policies/primitives/data``, which
  ``recursive-crowd-primitives build --seed 0 --out policies/primitives/data/default_library``
  regenerates bit for bit.

Importing this package and loading the default library needs numpy only (no hmmlearn, no
environment).
"""

from __future__ import annotations

import functools
import importlib
from importlib import resources
from typing import TYPE_CHECKING, Any

import numpy as np

from .library import PrimitiveLibrary

if TYPE_CHECKING:
    from .demonstrations import LABELS, generate_recordings
    from .recording import Demonstration, Recording, demonstrations_of

# The generator needs recursive_crowd_env, whose import pulls in gymnasium, PettingZoo and
# pymunk: loaded on first use, so that loading the library stays cheap.
_LAZY = {"LABELS": ".demonstrations", "generate_recordings": ".demonstrations",
         "Demonstration": ".recording", "Recording": ".recording",
         "demonstrations_of": ".recording"}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

DEFAULT_LIBRARY_NAME = "default_library"
"""Stem of the shipped library files in ``policies/primitives/data`` (``.npz`` + ``.json``)."""

DEFAULT_SEED = 0
DEFAULT_N_RECORDINGS = 100
DEFAULT_FRAME = "reference"

DEFAULT_VARIANCE_FLOOR = 1e-3
"""Variance floor of the shipped library, state-vector units squared (a standard deviation of
about 3 cm, 3 cm/s, 0.03 rad/s, 1.8 deg); ``benchmarks/primitive_quality.py`` measures the
effect of others."""


def primitive_seeds(seed: int, n: int) -> list[int]:
    """Per-primitive seeds (32-bit ints) derived from the library ``seed``: kept for provenance
    (the training draws no random numbers with its segment initialisation)."""
    return [int(np.random.SeedSequence([int(seed), i]).generate_state(1)[0]) for i in range(n)]


def build_library(seed: int = DEFAULT_SEED, n_recordings: int = DEFAULT_N_RECORDINGS,
                  frame: str = DEFAULT_FRAME, n_jobs: int | None = None,
                  progress: bool = True, variance_floor=DEFAULT_VARIANCE_FLOOR,
                  **train_kw: Any) -> PrimitiveLibrary:
    """Generate ``n_recordings`` passings from ``seed`` and train ``2 * n_recordings`` primitives.

    ``frame``: partner frame of the state vectors (``"reference"`` or ``"trunk"``).
    ``n_jobs``: training processes (None: all cores); the arrays do not depend on it.
    ``variance_floor`` and ``train_kw`` (``n_states``, ``n_iter``, ``tol``, ...) go to
    :func:`.training.train_library`. Same arguments give the same arrays bit for bit.
    """
    from recursive_crowd_env.constants import DT

    from .demonstrations import demonstrations_of, generate_recordings
    from .training import train_library

    if frame not in ("reference", "trunk"):
        raise ValueError(f"frame must be 'reference' or 'trunk', got {frame!r}")
    recordings = generate_recordings(n_recordings, seed)
    demos = demonstrations_of(recordings, frame)
    info = {
        "generator": {
            "module": "policies.primitives.demonstrations",
            "function": "generate_recordings",
            "seed": int(seed),
            "n_recordings": int(n_recordings),
            "n_frames": int(recordings[0].n_frames),
            "attended": "always",
        },
        "command": (f"recursive-crowd-primitives build --seed {int(seed)} --recordings "
                    f"{int(n_recordings)} --frame {frame} --out PATH"),
    }
    return train_library(
        [d.sequence for d in demos], [d.labels for d in demos],
        [d.conditions for d in demos], primitive_seeds(seed, len(demos)),
        frame=frame, dt=DT, n_jobs=n_jobs, progress=progress, info=info,
        variance_floor=variance_floor, **train_kw)


@functools.lru_cache(maxsize=1)
def load_default_library() -> PrimitiveLibrary:
    """The shipped library (cached: the object is immutable, every caller shares it)."""
    data = resources.files(__package__).joinpath("data")
    with resources.as_file(data) as directory:
        return PrimitiveLibrary.load(directory / DEFAULT_LIBRARY_NAME)


__all__ = [
    "DEFAULT_LIBRARY_NAME",
    "LABELS",
    "Demonstration",
    "PrimitiveLibrary",
    "Recording",
    "build_library",
    "demonstrations_of",
    "generate_recordings",
    "load_default_library",
    "primitive_seeds",
]
