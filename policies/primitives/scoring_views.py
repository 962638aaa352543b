"""The precomputed, read-only views of a library's parameters that the scoring kernels read.

They use a states-major layout ``(S, M)`` / column ``s * M + m`` because the band recursion's
shift along states is then a contiguous row offset and sums over states vectorise across
models. Each view is computed on first use and cached; they are internal to the package.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

__all__ = ["LOG_ZERO", "MIN_STAY", "ScoringViews", "readonly"]

# Finite stand-in for log(0): keeps additions finite (no inf - inf = NaN) and, once clipped,
# never reaches numpy's slow exp path. -1e300 absorbs any finite log-likelihood added to it.
LOG_ZERO = -1e300
# A zero self-transition would make log a_ii = LOG_ZERO, which the forward kernel subtracts
# (it folds log a_ii into the emissions); 1e-300 keeps that subtraction exact.
MIN_STAY = 1e-300

_PARAM_CACHE_SIZE = 8


def readonly(a) -> np.ndarray:
    """A C-contiguous float64 copy of ``a`` that cannot be written to."""
    a = np.array(a, dtype=np.float64, order="C", copy=True)
    a.flags.writeable = False
    return a


class ScoringViews:
    """Mixin of :class:`~policies.primitives.library.PrimitiveLibrary`: the kernels' views of
    its ``startprob``, ``transmat``, ``means`` and ``variances`` (the subclass provides those,
    ``n_states``, ``n_primitives``, ``n_dims`` and an empty dict ``_param_cache``)."""

    @cached_property
    def stay_prob(self) -> np.ndarray:
        """(S, M) a_ii."""
        s = np.arange(self.n_states)
        return readonly(self.transmat[:, s, s].T)

    @cached_property
    def advance_prob(self) -> np.ndarray:
        """(S, M): row s holds a_{s-1,s} (the probability of entering s); row 0 is 0."""
        out = np.zeros((self.n_states, self.n_primitives))
        s = np.arange(1, self.n_states)
        out[1:] = self.transmat[:, s - 1, s].T
        return readonly(out)

    @cached_property
    def log_stay(self) -> np.ndarray:
        """(S, M) log a_ii, with a_ii floored at 1e-300."""
        return readonly(np.log(np.maximum(self.stay_prob, MIN_STAY)))

    @cached_property
    def log_advance(self) -> np.ndarray:
        """(S, M) log a_{s-1,s}; LOG_ZERO where the probability is 0 (and on row 0)."""
        a = self.advance_prob
        with np.errstate(divide="ignore"):
            out = np.where(a > 0, np.log(a), LOG_ZERO)
        out[0] = LOG_ZERO
        return readonly(out)

    @cached_property
    def log_advance_rel(self) -> np.ndarray:
        """(S, M) log a_{s-1,s} - log a_{s-1,s-1}; row 0 is 0. The forward kernel carries
        ``delta + log a_ii`` per state, so entering s from s-1 adds this."""
        out = np.zeros((self.n_states, self.n_primitives))
        out[1:] = self.log_advance[1:] - self.log_stay[:-1]
        out[1:] = np.maximum(out[1:], LOG_ZERO)
        return readonly(out)

    @cached_property
    def log_startprob(self) -> np.ndarray:
        """(S, M) log startprob; LOG_ZERO where 0."""
        with np.errstate(divide="ignore"):
            out = np.where(self.startprob.T > 0, np.log(self.startprob.T), LOG_ZERO)
        return readonly(out)

    @cached_property
    def param_matrix(self) -> np.ndarray:
        """(3 D + 1, S M) GEMM parameters of the emission log-densities.

        Row blocks: ``-1 / (2 var)`` (D rows, multiplies x^2), ``mu / var`` (D rows, multiplies
        x), ``-mu^2 / (2 var) - log(2 pi var) / 2`` (D rows, multiplies the per-dim observed
        flag) and a last row ``log a_ii`` (multiplies 1 in the forward kernel, 0 otherwise).
        Column ``s * M + m`` is state s of primitive m.
        """
        m, s, d = self.means.shape
        mu = self.means.transpose(2, 1, 0).reshape(d, s * m)
        var = self.variances.transpose(2, 1, 0).reshape(d, s * m)
        p = np.empty((3 * d + 1, s * m))
        p[:d] = -0.5 / var
        p[d:2 * d] = mu / var
        p[2 * d:3 * d] = -0.5 * mu * mu / var - 0.5 * np.log(2.0 * np.pi * var)
        p[3 * d] = self.log_stay.reshape(-1)
        return readonly(p)

    def param_rows(self, dims: np.ndarray) -> np.ndarray:
        """Compact GEMM parameters for frames that observe exactly the dims ``dims`` (bool
        (D,)): (2 k + 2, S M), rows ``-1 / (2 var)`` and ``mu / var`` of the k observed dims,
        then their constant terms summed into one row, then log a_ii. Features per frame:
        ``[x^2 (k), x (k), 1, stay flag]``. Cached for a few dim sets (all, self, partner)."""
        dims = np.asarray(dims, dtype=bool)
        key = dims.tobytes()
        rows = self._param_cache.get(key)
        if rows is None:
            d = self.n_dims
            idx = np.flatnonzero(dims)
            p = self.param_matrix
            rows = np.concatenate([p[idx], p[d + idx], p[2 * d + idx].sum(axis=0, keepdims=True),
                                   p[3 * d:3 * d + 1]])
            rows = readonly(rows)
            if len(self._param_cache) >= _PARAM_CACHE_SIZE:
                self._param_cache.pop(next(iter(self._param_cache)))
            self._param_cache[key] = rows
        return rows

