"""Recognition: the primitive of highest forward log-likelihood, without the forward of all.

For every primitive, Viterbi <= forward <= Viterbi + log(number of state paths), so only the
primitives whose Viterbi score is within that gap of the best one can hold the forward maximum.
:func:`recognise` runs the cheap max-plus recursion over the whole library and the forward over
those few candidates only; its result is exactly the ``argmax`` of
:func:`.forward.forward_loglik`. docs/kernels.md gives the bound and its cost.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ._backend import _nb, _writable
from .emissions import _apply_plan, _blocks, _columns, _is_emissions, _plan_blocks, _plan_of
from .forward import _forward, _forward_logspace, _start
from .scoring_views import LOG_ZERO
from .viterbi import _viterbi_delta, _viterbi_path

if TYPE_CHECKING:
    from .library import PrimitiveLibrary

_GROUP = 128  # primitives per group of the Viterbi pass, whose parameters then stay in cache
_LOGSPACE_MAX = 16  # numpy path: more candidates than this run the linear-space forward


class Recognition(NamedTuple):
    """What :func:`recognise` found."""

    primitive: int        # argmax of forward_loglik (the lowest index among exact ties)
    loglik: float         # its forward log-likelihood
    states: np.ndarray    # (T,) its Viterbi state path (as kernels.viterbi)
    viterbi: float        # the log-probability of that path
    candidates: int       # primitives whose forward was computed
    viterbi_scores: np.ndarray  # (M,) every primitive's Viterbi log-probability (a ranking
    #                             within log_path_count of the forward's, at no extra cost)


@functools.lru_cache(maxsize=4096)
def log_path_count(n_frames: int, n_states: int) -> float:
    """log of the number of state paths of ``n_frames`` frames through a left-to-right chain of
    ``n_states`` states (any first state, then stay or advance), the gap bound
    forward - Viterbi <= log_path_count used by :func:`recognise`."""
    if n_frames < 1:
        return 0.0
    # paths starting in s0 with j advances: C(T - 1, j), j <= S - 1 - s0
    total = sum((n_states - j) * math.comb(n_frames - 1, j)
                for j in range(min(n_states, n_frames)))
    return math.log(total)


def recognise(library: PrimitiveLibrary, X, mask=None, start: str = "uniform") -> Recognition:
    """The primitive of highest forward log-likelihood, its log-likelihood and Viterbi path.

    Gives what ``best = argmax(forward_loglik(...)); viterbi(library, best, ...)`` gives (the
    same primitive, the log-likelihood to rounding, the same path), computing the forward only
    for the primitives that can hold the maximum (see docs/kernels.md). ``X`` as in
    :func:`forward_loglik`; at least one frame. ``loglik``, ``viterbi`` and
    ``viterbi_scores`` are floored at ``LOG_ZERO`` as in :func:`forward_loglik` and
    :func:`viterbi_all`: on a window whose emissions overflow, every primitive scores
    ``LOG_ZERO`` and the first one is returned, as ``argmax(forward_loglik)`` gives (flooring
    is monotone, so the candidate bound still holds).
    """
    log_start, alpha0 = _start(library, start)
    log_adv, log_stay = library.log_advance_rel, library.log_stay
    s = library.n_states
    nb = _nb()
    if not _is_emissions(X):
        # the Viterbi scores from emissions computed a few frames at a time (they stay in cache,
        # where the whole (T, S, M) array would not), then the candidates' emissions
        plan, n_frames = _plan_of(library, X, mask, stay=True)
        if n_frames == 0:
            raise ValueError("recognise needs at least one frame")
        vit = _viterbi_plan(library, plan, log_start, nb)

        def candidate_blocks(cand):
            return [_apply_plan(library, plan, n_frames, True, cols=cand)]
    else:
        blocks = _blocks(library, X, mask)
        if not blocks:
            raise ValueError("recognise needs at least one frame")
        n_frames = sum(b.shape[0] for b in blocks)
        vit = (_viterbi_delta(blocks, log_adv, log_start) - log_stay).max(axis=0)

        def candidate_blocks(cand):
            return [np.ascontiguousarray(b[:, :, cand]) for b in blocks]
    # as viterbi_all: -inf / NaN (overflowed emissions; a NaN emptied the candidate set) and
    # scores below LOG_ZERO become LOG_ZERO
    vit = np.fmax(vit, LOG_ZERO, out=vit)
    top = float(vit.max())
    # forward_m <= vit_m + log_path_count and forward_best >= vit_best >= top; the margin
    # covers the rounding of both recursions (relative 1e-13 or less)
    margin = log_path_count(n_frames, s) + 1e-9 * (abs(top) + 1.0)
    cand = np.flatnonzero(vit >= top - margin)
    sub = candidate_blocks(cand)
    ls = log_start if np.ndim(log_start) == 0 else log_start[:, cand]
    if nb is not None or len(cand) > _LOGSPACE_MAX:
        scores = _forward(sub, n_frames, log_adv[:, cand], log_stay[:, cand], ls,
                          alpha0[:, cand])
    else:
        scores = _forward_logspace(sub, log_adv[:, cand], log_stay[:, cand], ls)
    k = int(np.argmax(scores))
    best = int(cand[k])
    e = np.concatenate([b[:, :, k] for b in sub]) - log_stay[:, best]
    logprob, states = _viterbi_path(library, best, e, start)
    return Recognition(best, float(scores[k]), states, logprob, len(cand), vit)


def _viterbi_plan(library, plan, log_start, nb) -> np.ndarray:
    """(M,) Viterbi log-probabilities over an emission plan (see _plan_blocks), in groups of at
    most ``_GROUP`` primitives, whose parameters fit in cache beside the emission chunks."""
    m = library.n_primitives
    if m <= _GROUP:
        return _viterbi_plan_group(library, plan, log_start, nb, None)
    out = np.empty(m)
    for g0 in range(0, m, _GROUP):
        cols = slice(g0, min(m, g0 + _GROUP))
        out[cols] = _viterbi_plan_group(library, plan, log_start, nb, cols)
    return out


def _viterbi_plan_group(library, plan, log_start, nb, cols) -> np.ndarray:
    s = library.n_states
    log_adv, log_stay = library.log_advance_rel, library.log_stay
    if cols is not None:
        log_adv, log_stay = log_adv[:, cols], log_stay[:, cols]
        if np.ndim(log_start):
            log_start = log_start[:, cols]
        plan = [(a, b, feats, None if rows is None else _group_rows(rows, s, library.n_primitives,
                                                                     cols))
                for a, b, feats, rows in plan]
    m = log_adv.shape[1]
    vbuf = np.empty((s + 1, m))
    vbuf[0] = LOG_ZERO
    vt = vbuf[1:]
    if nb is not None:
        log_adv = _writable(log_adv)
    else:
        tmp = np.empty((s, m))
    first = True
    for blk in _plan_blocks(s, m, log_stay, plan):
        k0 = 0
        if first:
            np.add(blk[0], log_start, out=vt)
            first, k0 = False, 1
        if nb is not None:
            nb["viterbi_run"](blk, k0, vbuf, log_adv)
            continue
        for frame in blk[k0:]:
            np.add(vbuf[:-1], log_adv, out=tmp)
            np.maximum(vt, tmp, out=vt)
            np.add(vt, frame, out=vt)
    return (vt - log_stay).max(axis=0)


_GROUP_ROWS: dict = {}


def _group_rows(rows, n_states: int, n_primitives: int, cols: slice) -> np.ndarray:
    """The columns of primitives ``cols`` of a cached parameter matrix (copied once)."""
    key = (id(rows), cols.start, cols.stop)
    hit = _GROUP_ROWS.get(key)
    if hit is not None and hit[0] is rows:
        return hit[1]
    sub = np.ascontiguousarray(_columns(rows, n_states, n_primitives, cols))
    if len(_GROUP_ROWS) >= 64:
        _GROUP_ROWS.clear()
    _GROUP_ROWS[key] = (rows, sub)
    return sub

