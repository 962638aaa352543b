"""Viterbi (max-plus) scores of every primitive, and the best state path of a few.

The max-plus recursion costs a fraction of the forward's per frame, and its score bounds the
forward log-likelihood from below (see :mod:`.recognition`). The paths break exact ties as
hmmlearn does (staying before advancing, the lowest final state), so that its decoding and
this one agree.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._backend import _contiguous, _nb, _writable
from .emissions import (
    _apply_plan,
    _augmented,
    _blocks,
    _check_x,
    _frames,
    _is_emissions,
    _model_index,
    _plan_of,
)
from .forward import STARTS, _start
from .scoring_views import LOG_ZERO

if TYPE_CHECKING:
    from .library import PrimitiveLibrary


def viterbi_all(library: PrimitiveLibrary, X, mask=None, start: str = "uniform"):
    """Viterbi (max-plus) scores of every primitive.

    Returns ``(logprobs (M,), last_states (M,) int)``: the log-probability of the best state
    path and its state at the last frame. ``X`` as in :func:`forward_loglik`.

    Finite for any finite input: a log-probability below ``LOG_ZERO`` (-1e300, the kernels'
    log 0) is reported as ``LOG_ZERO``, and so is one whose emissions overflowed to -inf or
    NaN (the ``x^2`` feature overflows for |x| above about 1.3e154). :func:`forward_loglik`
    and :func:`recognise` are floored the same way. The floor is applied to the results only,
    never inside the recursion, so it changes nothing where the scores stay above -1e300
    (every real input).
    """
    blocks = _blocks(library, X, mask)
    log_start, _ = _start(library, start)
    if not blocks:
        raise ValueError("viterbi_all needs at least one frame")
    delta = _viterbi_delta(blocks, library.log_advance_rel, log_start) - library.log_stay
    last = delta.argmax(axis=0)
    # fmax: -inf and NaN (emissions that overflowed) become LOG_ZERO as well
    return np.fmax(delta[last, np.arange(library.n_primitives)], LOG_ZERO), last


def _floor(logprob: float) -> float:
    """A Viterbi log-probability floored at LOG_ZERO (-inf and NaN become LOG_ZERO)."""
    return logprob if logprob >= LOG_ZERO else LOG_ZERO


def _viterbi_delta(blocks, log_adv, log_start) -> np.ndarray:
    """(S, M) delta_T + log a_ii of the max-plus recursion over the blocks."""
    s, m = log_adv.shape
    vbuf = np.empty((s + 1, m))
    vbuf[0] = LOG_ZERO
    vt = vbuf[1:]
    np.add(blocks[0][0], log_start, out=vt)
    nb = _nb()
    if nb is not None:
        log_adv = _writable(log_adv)
        for k, blk in enumerate(blocks):
            nb["viterbi_run"](_contiguous(blk), 1 if k == 0 else 0, vbuf, log_adv)
        return vt
    tmp = np.empty((s, m))
    for frame in _frames(blocks)[1:]:
        np.add(vbuf[:-1], log_adv, out=tmp)
        np.maximum(vt, tmp, out=vt)
        np.add(vt, frame, out=vt)
    return vt


def _model_emissions(library: PrimitiveLibrary, m: int, X, mask) -> np.ndarray:
    """(T, S) pure emission log-densities of primitive m."""
    if _is_emissions(X):
        blocks = _blocks(library, X, mask)
        if not blocks:
            return np.zeros((0, library.n_states))
        return np.concatenate([b[:, :, m] for b in blocks]) - library.log_stay[:, m]
    x = _check_x(library, X)
    sub = _ModelView(library, m)
    return _augmented(sub, x, mask, stay=False)[:, :, 0]


class _ModelView:
    """Duck-typed one-primitive library for _augmented (avoids building a sub-library)."""

    def __init__(self, library: PrimitiveLibrary, m: int):
        self._lib = library
        self._m = m
        self.n_states = library.n_states
        self.n_primitives = 1
        self.n_dims = library.n_dims
        self.param_matrix = np.ascontiguousarray(library.param_matrix[:, m::library.n_primitives])
        self.log_stay = library.log_stay[:, m:m + 1]

    def param_rows(self, dims):
        d = self.n_dims
        idx = np.flatnonzero(dims)
        p = self.param_matrix
        return np.concatenate([p[idx], p[d + idx], p[2 * d + idx].sum(axis=0, keepdims=True),
                               p[3 * d:3 * d + 1]])


def viterbi(library: PrimitiveLibrary, m: int, X, mask=None, start: str = "uniform"):
    """Most likely state path of primitive ``m`` for ``X``.

    Returns ``(logprob, states (T,) int)``. Exact ties between staying and advancing go to
    staying, and between final states to the lowest state, as in hmmlearn 0.3.3. ``X`` as in
    :func:`forward_loglik`. ``logprob`` is floored at ``LOG_ZERO`` as in :func:`viterbi_all`;
    ``states`` is a valid left-to-right path (0 <= state < S, never decreasing) for any finite
    input.
    """
    m = _model_index(library, m)
    e = _model_emissions(library, m, X, mask)
    if e.shape[0] == 0:
        raise ValueError("viterbi needs at least one frame")
    return _viterbi_path(library, m, e, start)


def viterbi_many(library: PrimitiveLibrary, ms, X, mask=None, start: str = "uniform"):
    """:func:`viterbi` of each primitive of ``ms`` for one ``X``: a list of ``(logprob,
    states)``, equal to the single calls to rounding, with the emissions of all of them
    computed in one matrix product instead of one per primitive."""
    ms = [_model_index(library, m) for m in ms]
    if not ms:
        return []
    if _is_emissions(X):
        return [viterbi(library, m, X, mask=mask, start=start) for m in ms]
    plan, n_frames = _plan_of(library, X, mask, stay=False)
    if n_frames == 0:
        raise ValueError("viterbi needs at least one frame")
    e = _apply_plan(library, plan, n_frames, False, cols=ms)
    return _viterbi_paths(library, ms, e, start)


def _viterbi_paths(library: PrimitiveLibrary, ms: list[int], e: np.ndarray, start: str):
    """viterbi of each primitive ``ms[k]`` over its emissions ``e[:, :, k]`` ((T, S, K),
    T >= 1); with numba in one kernel call, which costs what one primitive's did."""
    if start not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    nb = _nb()
    if nb is None:
        return [_viterbi_path(library, m, np.ascontiguousarray(e[:, :, k]), start)
                for k, m in enumerate(ms)]
    n_frames, s, _ = e.shape
    ek = np.array(e.transpose(2, 0, 1), dtype=np.float64, order="C")
    if start == "uniform":
        delta = ek[:, 0, :] - np.log(s)
    else:
        delta = ek[:, 0, :] + library.log_startprob[:, ms].T
    log_adv = _writable(library.log_advance[:, ms].T)
    log_adv[:, 0] = -np.inf  # see _viterbi_path
    states = np.empty((len(ms), n_frames), dtype=np.intp)
    logprob = np.empty(len(ms))
    nb["viterbi_paths"](ek, _writable(delta), _writable(library.log_stay[:, ms].T), log_adv,
                        states, logprob)
    return [(_floor(float(lp)), st) for lp, st in zip(logprob.tolist(), states, strict=True)]


def _viterbi_path(library: PrimitiveLibrary, m: int, e: np.ndarray, start: str):
    """viterbi of primitive m over its (T, S) emissions e (T >= 1)."""
    if _nb() is not None:
        return _viterbi_paths(library, [m], e[:, :, None], start)[0]
    n_frames, s = e.shape
    log_stay = library.log_stay[:, m]
    # State 0 has no predecessor: -inf (not LOG_ZERO) in row 0 keeps it from "advancing" from
    # nowhere when its own score falls below LOG_ZERO (a window ~1e150 or more from the
    # model), which would make the backtrace step to state -1.
    log_adv = _writable(library.log_advance[:, m])
    log_adv[0] = -np.inf
    if start == "uniform":
        delta = e[0] - np.log(s)
    elif start == "first":
        delta = e[0] + library.log_startprob[:, m]
    else:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    states = np.empty(n_frames, dtype=np.intp)
    advanced = np.zeros((n_frames, s), dtype=bool)
    stay = np.empty(s)
    adv = np.empty(s)
    adv[0] = -np.inf
    for t in range(1, n_frames):
        np.add(delta, log_stay, out=stay)
        np.add(delta[:-1], log_adv[1:], out=adv[1:])
        np.greater(adv, stay, out=advanced[t])
        np.maximum(stay, adv, out=delta)
        delta += e[t]
    cur = int(delta.argmax())
    logprob = _floor(float(delta[cur]))
    states[-1] = cur
    adv_rows = advanced.tolist()
    for t in range(n_frames - 1, 0, -1):
        if adv_rows[t][cur]:
            cur -= 1
        states[t - 1] = cur
    return logprob, states
