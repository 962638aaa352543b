"""Batched scoring and synthesis kernels for a :class:`.library.PrimitiveLibrary`.

The project's own HMM scoring, every primitive of a library at once: the forward
log-likelihood, Viterbi scores and paths, recognition (the forward's ``argmax`` without the
forward of every primitive) and synthesis. Pure numpy, with an optional numba backend, because
the reasoner scores the whole library at every decision and hmmlearn scores one model per call.
Importing this module is cheap: numba is imported on the first kernel call only.

Conventions:

- ``X`` is a (T, D) sequence of state vectors (docs/method.md, section 2), one row per frame.
  Log-likelihoods are natural logs of probability densities in the state-vector units, summed
  over the observed dims and frames.
- ``mask`` selects the observed dims: ``None`` (all); a (D,) bool array, an int array of dims
  or a ``slice`` (e.g. ``SELF_DIMS``), the same dims in every frame; or a (T, D) bool array,
  per frame (e.g. all 26 dims over the observed window and only the partner dims over the
  prediction horizon, docs/method.md, section 5). Unobserved entries of ``X`` are ignored (they
  may be NaN); a frame with no observed dim contributes 0 but still takes a transition step.
- ``start``: ``"uniform"`` (every state equally likely at the first frame, for windows cut from
  the middle of an interaction) or ``"first"`` (the model's own ``startprob``).
- Scores are floored at ``LOG_ZERO`` (-1e300) once, after the recursions, so every result is
  finite for any finite input.

This module gathers the public names of the modules that implement them: :mod:`.emissions`,
:mod:`.forward`, :mod:`.viterbi`, :mod:`.recognition`, :mod:`.synthesis`, and the backend
choice :mod:`._backend` (``RECURSIVE_CROWD_KERNELS`` = ``auto`` | ``numpy`` | ``numba``) with
the numba sources :mod:`._numba_kernels`. docs/kernels.md describes how the kernels work and
what they cost.
"""

from __future__ import annotations

import sys
import types

from . import _backend
from ._backend import BACKEND_ENV, BACKENDS, backend, set_backend
from ._backend import _load_numba as _load_numba

# the forward's exp constants, which the tests check against numpy's exp
from ._numba_kernels import (  # noqa: F401
    _CLIP,
    _LN2_HI,
    _LN2_LO,
    _LOG2E,
    _T2,
    _T3,
    _T4,
    _T5,
    _T6,
    _T7,
    _T8,
    _T9,
    _T10,
    _T11,
    _T12,
    _T13,
)
from .emissions import (
    EmissionFeatures,
    Emissions,
    SlidingEmissions,
    emission_features,
    emission_loglik,
    emissions,
)
from .emissions import _runs as _runs
from .forward import STARTS, forward_loglik
from .recognition import Recognition, log_path_count, recognise
from .synthesis import SYNTH_MODES, synthesize
from .viterbi import _viterbi_delta as _viterbi_delta
from .viterbi import viterbi, viterbi_all, viterbi_many

__all__ = [
    "BACKENDS",
    "BACKEND_ENV",
    "STARTS",
    "SYNTH_MODES",
    "EmissionFeatures",
    "Emissions",
    "Recognition",
    "SlidingEmissions",
    "backend",
    "emission_features",
    "emission_loglik",
    "emissions",
    "forward_loglik",
    "log_path_count",
    "recognise",
    "set_backend",
    "synthesize",
    "viterbi",
    "viterbi_all",
    "viterbi_many",
]

class _KernelsModule(types.ModuleType):
    """This module, whose ``_requested`` (the backend asked for) is the one :mod:`._backend`
    keeps: callers that save and restore ``kernels._requested`` then restore the backend."""

    @property
    def _requested(self) -> str:
        return _backend._requested

    @_requested.setter
    def _requested(self, value: str) -> None:
        _backend._requested = value


sys.modules[__name__].__class__ = _KernelsModule
