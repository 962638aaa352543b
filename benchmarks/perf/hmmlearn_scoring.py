"""The reasoner's scoring computed with hmmlearn: the straightforward baseline of the kernels.

:class:`HmmlearnScoring` is a drop-in for the reasoner's ``scoring`` (``recognise``,
``viterbi_many``, and ``forward_loglik`` / ``viterbi`` for the hmm predictor);
:func:`scoring_with` assigns it to a policy's reasoner for a block.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any

import numpy as np


def _masked_hmm_class():
    from hmmlearn import hmm

    class MaskedGaussianHMM(hmm.GaussianHMM):
        """hmmlearn's diagonal GaussianHMM whose emission log-densities sum only the observed
        dims of each frame (``mask_``, a (T, D) bool array; None: all dims)."""

        mask_ = None

        def _compute_log_likelihood(self, X):
            if self.mask_ is None:
                return super()._compute_log_likelihood(X)
            var = self._covars_  # (S, D) for covariance_type "diag"
            w = self.mask_[:, None, :]
            terms = np.log(2.0 * np.pi * var)[None] + (X[:, None, :] - self.means_[None]) ** 2 \
                / var[None]
            return -0.5 * np.where(w, terms, 0.0).sum(axis=-1)

    return MaskedGaussianHMM


class HmmlearnScoring:
    """``forward_loglik``, ``viterbi`` and ``recognise`` of ``policies.primitives.kernels``
    computed with one hmmlearn model per primitive (``score`` and ``decode``, uniform start).

    The hmmlearn models are built once per library, outside any timing (``models``).
    """

    def __init__(self):
        self._models: dict[int, tuple[Any, list]] = {}
        self._cls = None

    def models(self, library) -> list:
        key = id(library)
        if key not in self._models:
            from policies.primitives.training import to_hmmlearn

            if self._cls is None:
                self._cls = _masked_hmm_class()
            built = []
            for m in range(library.n_primitives):
                h = to_hmmlearn(library, m, start="uniform")
                h.__class__ = self._cls
                built.append(h)
            self._models[key] = (library, built)
        return self._models[key][1]

    @staticmethod
    def _dense(library, X, mask):
        from policies.primitives.kernels import EmissionFeatures

        if isinstance(X, EmissionFeatures):  # the reasoner's features: score their sequence
            X, mask = X.sequence, X.mask
        x = np.asarray(X, dtype=float)
        if mask is None:
            return x, None
        w = np.asarray(mask)
        if w.shape != x.shape or w.dtype != bool:
            from policies.primitives.kernels import _runs

            runs = _runs(mask, x.shape[0], x.shape[1])
            w = np.zeros(x.shape, dtype=bool)
            for a, b, dims in runs:
                w[a:b] = dims
        return np.where(w, x, 0.0), w

    @staticmethod
    def _check_start(start):
        if start != "uniform":
            raise ValueError("HmmlearnScoring builds uniform-start models only")

    def forward_loglik(self, library, X, mask=None, start="uniform"):
        self._check_start(start)
        x, w = self._dense(library, X, mask)
        out = np.empty(library.n_primitives)
        for m, h in enumerate(self.models(library)):
            h.mask_ = w
            out[m] = h.score(x)
        return out

    def viterbi(self, library, m, X, mask=None, start="uniform"):
        self._check_start(start)
        x, w = self._dense(library, X, mask)
        h = self.models(library)[int(m)]
        h.mask_ = w
        logprob, states = h.decode(x, algorithm="viterbi")
        return float(logprob), np.asarray(states, dtype=np.intp)

    def viterbi_many(self, library, ms, X, mask=None, start="uniform"):
        return [self.viterbi(library, m, X, mask, start) for m in ms]

    def recognise(self, library, X, mask=None, start="uniform"):
        from policies.primitives.kernels import Recognition

        scores = self.forward_loglik(library, X, mask, start)
        best = int(np.argmax(scores))
        logprob, states = self.viterbi(library, best, X, mask, start)
        # the Viterbi score of every primitive, which the reference policies rank fallbacks by
        ranking = np.array([self.viterbi(library, m, X, mask, start)[0]
                            for m in range(library.n_primitives)])
        return Recognition(best, float(scores[best]), states, logprob, library.n_primitives,
                           ranking)


@contextmanager
def scoring_with(policy, scoring):
    """Make ``policy``'s reasoner score with ``scoring`` (an :class:`HmmlearnScoring`) inside
    the block."""
    reasoner = policy.reasoner
    saved = reasoner.scoring
    try:
        reasoner.scoring = scoring
        yield
    finally:
        reasoner.scoring = saved
