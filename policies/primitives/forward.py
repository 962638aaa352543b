"""The forward algorithm over every primitive at once, exact for any finite input.

Each state carries a log reference that follows the max-product (Viterbi) recursion and a
linear factor relative to it, so the band recursion needs no log-sum-exp per entry, never
underflows and never computes subnormal numbers; the factors are folded into the references
every ``_CHUNK`` frames, so any length works. The textbook scaled forward (one normalising
constant per frame) loses mass that underflows in one state and dominates later, hence this
form. docs/kernels.md gives the recursion and its cost.

``start``: ``"uniform"`` allows every state at the first frame (probability 1/S each), for
windows cut from the middle of an interaction; ``"first"`` uses the model's own ``startprob``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._backend import _contiguous, _nb, _writable
from ._numba_kernels import _CHUNK, _CLIP
from .emissions import _blocks, _emission_plan, _frames, _is_emissions, _plan_blocks
from .scoring_views import LOG_ZERO

if TYPE_CHECKING:
    from .library import PrimitiveLibrary

STARTS = ("uniform", "first")

_FEW_COLUMNS = 4  # recognise's few candidates run one primitive at a time (see _forward_columns)


def _start(library: PrimitiveLibrary, start: str):
    """(log start (S, M) or scalar, initial alpha_hat (S, M))."""
    if start == "uniform":
        s = library.n_states
        return -np.log(s), np.ones((s, library.n_primitives))
    if start == "first":
        return library.log_startprob, (library.startprob.T > 0).astype(np.float64)
    raise ValueError(f"start must be one of {STARTS}, got {start!r}")


def forward_loglik(library: PrimitiveLibrary, X, mask=None, start: str = "uniform") -> np.ndarray:
    """(M,) log p(X | primitive m) by the forward algorithm, for every primitive at once.

    ``X``: a (T, D) array (with ``mask``), an :class:`Emissions` or a list of them. Exact (see
    docs/kernels.md), finite for any finite input however far from every model. An empty
    sequence gives 0.

    As in :func:`viterbi_all`, a log-likelihood below ``LOG_ZERO`` (-1e300) is reported as
    ``LOG_ZERO``, and so is one whose emissions overflowed to -inf or NaN (|x| above about
    1.3e154, even in a single frame). The floor is applied to the results only, so it changes
    nothing where they stay above -1e300 (every real input).
    """
    log_start, alpha0 = _start(library, start)
    if _is_emissions(X) or _nb() is None:
        blocks = _blocks(library, X, mask)
        n_frames = sum(b.shape[0] for b in blocks)
    else:
        # numba: emissions computed a few frames at a time, consumed while in cache
        plan = _emission_plan(library, X, mask, stay=True)
        n_frames = int(np.shape(X)[0])
        blocks = _plan_blocks(library.n_states, library.n_primitives, library.log_stay, plan)
    return _forward(blocks, n_frames, library.log_advance_rel, library.log_stay, log_start,
                    alpha0)


def _forward(blocks, n_frames: int, log_adv, log_stay, log_start, alpha0) -> np.ndarray:
    """The forward of forward_loglik over (T_b, S, M) blocks (any iterable), with (S, M)
    parameters."""
    s, m = log_adv.shape
    if n_frames == 0:
        return np.zeros(m)
    vbuf = np.empty((s + 1, m))
    vbuf[0] = LOG_ZERO
    vt = vbuf[1:]  # delta_t + log a_ii
    abuf = np.zeros((s + 1, m))
    at = abuf[1:]  # alpha_hat_t
    nb = _nb()
    if nb is not None:
        vbuf2, abuf2 = np.empty_like(vbuf), np.empty_like(abuf)
        vbuf2[0], abuf2[0] = LOG_ZERO, 0.0
        log_adv = _writable(log_adv)
    else:
        adv = np.empty((s, m))
        q = np.empty((s, m))
        w = np.empty((s, m))
        # array operands: a Python scalar operand is converted on every call, and np.clip
        # costs more than np.minimum and np.maximum
        hi = np.full((s, m), _CLIP)
        lo = np.full((s, m), -_CLIP)
        one = np.ones((s, m))
    t0 = 0  # global index of the block's first frame
    for blk in blocks:
        k0 = 0
        if t0 == 0:
            np.add(blk[0], log_start, out=vt)
            at[:] = alpha0
            k0 = 1
        if nb is not None and m <= _FEW_COLUMNS:
            _forward_columns(nb, blk, k0, t0, n_frames, vbuf, abuf, log_adv)
            t0 += blk.shape[0]
            continue
        if nb is not None:
            nb["forward_run"](_contiguous(blk), k0, t0, n_frames, vbuf, abuf, vbuf2, abuf2,
                              log_adv)
            t0 += blk.shape[0]
            continue
        for k in range(k0, blk.shape[0]):
            np.add(vbuf[:-1], log_adv, out=adv)
            np.subtract(adv, vt, out=q)  # advance - stay
            np.maximum(vt, adv, out=vt)
            np.add(vt, blk[k], out=vt)
            np.minimum(q, hi, out=q)
            np.maximum(q, lo, out=q)
            np.exp(q, out=q)
            np.maximum(q, one, out=w)
            np.multiply(abuf[:-1], q, out=adv)
            np.add(adv, at, out=adv)
            np.divide(adv, w, out=at)
            t = t0 + k
            if t % _CHUNK == 0 and t + 1 < n_frames:
                reached = at > 0
                vt += np.log(np.where(reached, at, 1.0))
                np.copyto(at, reached)
        t0 += blk.shape[0]
    delta = vt - log_stay
    reached = at > 0
    v = np.where(reached, np.log(np.where(reached, at, 1.0)) + delta, LOG_ZERO)
    return _logsumexp_floor(v)


def _forward_columns(nb, blk, k0, t0, n_frames, vbuf, abuf, log_adv) -> None:
    """nb forward_run over the frames ``blk[k0:]`` one primitive (column) at a time, through
    the kernel for a single column; the same numbers."""
    for j in range(blk.shape[2]):
        col = slice(j, j + 1)
        v, a = vbuf[:, col].copy(), abuf[:, col].copy()
        v2, a2 = np.empty_like(v), np.empty_like(a)
        v2[0], a2[0] = LOG_ZERO, 0.0
        nb["forward_column"](_contiguous(blk[:, :, col]), k0, t0, n_frames, v, a, v2, a2,
                             _writable(log_adv[:, col]))
        vbuf[:, col], abuf[:, col] = v, a


def _logsumexp_floor(v: np.ndarray) -> np.ndarray:
    """(M,) log sum_s exp(v[s]) of an (S, M) array, floored at LOG_ZERO: -inf and NaN (from
    emissions that overflowed: every state of every primitive has them in such a frame, and
    the true log-likelihood is far below -1e300) become LOG_ZERO, like values below it."""
    top = v.max(axis=0)
    out = top + np.log(np.exp(np.maximum(v - top, -700.0)).sum(axis=0))
    return np.fmax(out, LOG_ZERO, out=out)


def _forward_logspace(blocks, log_adv, log_stay, log_start) -> np.ndarray:
    """The same log-likelihoods in log space (``np.logaddexp``: three numpy calls per frame,
    each an exp and a log1p per entry), for a few columns (recognise's candidates), where the
    cost is per call rather than per entry."""
    s, m = log_adv.shape
    lbuf = np.empty((s + 1, m))
    lbuf[0] = LOG_ZERO
    lt = lbuf[1:]  # log alpha_t + log a_ii
    np.add(blocks[0][0], log_start, out=lt)
    tmp = np.empty((s, m))
    for frame in _frames(blocks)[1:]:
        np.add(lbuf[:-1], log_adv, out=tmp)
        np.logaddexp(lt, tmp, out=lt)
        np.add(lt, frame, out=lt)
    return _logsumexp_floor(lt - log_stay)
