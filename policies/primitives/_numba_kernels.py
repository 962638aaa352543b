"""The numba sources of the forward and Viterbi recursions, and the constants they share with
the numpy ones.

Plain Python that :func:`compile_kernels` hands to numba; nothing here imports numba, so
importing this module stays cheap. Each kernel runs one recursion over a block of frames in one
compiled loop, where the numpy path makes several calls per frame; the numbers are those of the
numpy path to rounding (see docs/kernels.md).
"""

from __future__ import annotations

import math

import numpy as np

_CLIP = 350.0  # exp(+-350) keeps Q * alpha_hat (alpha_hat <= 2^256) far below overflow
_CHUNK = 256  # frames between folds of alpha_hat into the references (alpha_hat <= 2^_CHUNK)

# exp(q) for q in [-_CLIP, _CLIP]: q = k ln2 + r, |r| <= ln2 / 2 (Cody-Waite, ln2 split so that
# k * _LN2_HI is exact), exp(r) by its Taylor polynomial of degree 13 (truncation < 1e-17
# relative), times 2^k built from the exponent bits. Plain arithmetic, so LLVM vectorises it.
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_T2, _T3, _T4, _T5, _T6, _T7, _T8, _T9, _T10, _T11, _T12, _T13 = (
    1.0 / math.factorial(k) for k in range(2, 14))


def _nb_exp_split(x):  # pragma: no cover (numba; inlined into the forward kernels)
    """exp of ``x`` clipped to [-_CLIP, _CLIP] as a factor in [0.7, 1.42) and the bits of a
    float64 2^k (their product is the exp): the reduction and polynomial above."""
    q = min(max(x, -_CLIP), _CLIP)
    kf = math.floor(q * _LOG2E + 0.5)
    r = (q - kf * _LN2_HI) - kf * _LN2_LO
    p = _T13 * r + _T12
    p = p * r + _T11
    p = p * r + _T10
    p = p * r + _T9
    p = p * r + _T8
    p = p * r + _T7
    p = p * r + _T6
    p = p * r + _T5
    p = p * r + _T4
    p = p * r + _T3
    p = p * r + _T2
    p = p * r + 1.0
    return p * r + 1.0, (np.int64(kf) + 1023) << 52


def _nb_fold(v, a):  # pragma: no cover (numba; inlined into the forward kernels)
    """Fold the linear factors ``a`` (rows 1..) into the log references ``v``: reached states
    get log(a) added and a = 1, unreached ones a = 0 (every _CHUNK frames)."""
    s1, m = v.shape
    for i in range(1, s1):
        for j in range(m):
            if a[i, j] > 0:
                v[i, j] += math.log(a[i, j])
                a[i, j] = 1.0
            else:
                a[i, j] = 0.0


def _nb_forward_run(aug, k0, t0, n_total, v, a, v2, a2, log_adv):  # pragma: no cover (numba)
    """Advance the forward state over the frames ``aug[k0:]`` (global index ``t0 + k``): the
    recursion of forward_loglik, one pass over (S, M) per frame. v, a (and the scratch v2, a2)
    are (S + 1, M) buffers laid out as there: row 0 is LOG_ZERO / 0 padding, rows 1.. hold
    delta + log a_ii and alpha_hat. The result is left in v and a."""
    n, s, m = aug.shape
    qb = np.empty(m)
    kb = np.empty(m, np.int64)
    fb = kb.view(np.float64)
    vo, ao, vn, an = v, a, v2, a2
    flips = 0
    for k in range(k0, n):
        e = aug[k]
        for i in range(1, s + 1):
            vp = vo[i - 1]
            vc = vo[i]
            la = log_adv[i - 1]
            ap = ao[i - 1]
            ac = ao[i]
            vnn = vn[i]
            ann = an[i]
            ee = e[i - 1]
            for j in range(m):
                qb[j], kb[j] = _nb_exp_split(vp[j] + la[j] - vc[j])
            for j in range(m):
                big_q = qb[j] * fb[j]
                adv = vp[j] + la[j]
                ann[j] = (ac[j] + big_q * ap[j]) / max(big_q, 1.0)
                vnn[j] = max(vc[j], adv) + ee[j]
        t = t0 + k
        if t % _CHUNK == 0 and t + 1 < n_total:
            _nb_fold(vn, an)
        vo, ao, vn, an = vn, an, vo, ao
        flips += 1
    if flips % 2:
        v[:, :] = vo
        a[:, :] = ao


def _nb_forward_column(aug, k0, t0, n_total, v, a, v2, a2, log_adv):  # pragma: no cover
    """_nb_forward_run for a single primitive (M = 1): the same arithmetic with the state
    loop innermost, which is then contiguous and vectorises (the exp polynomial is a chain of
    13 dependent multiply-adds, so across a few columns the loop waits on it)."""
    n, s, m = aug.shape
    qb = np.empty(s + 1)
    kb = np.empty(s + 1, np.int64)
    fb = kb.view(np.float64)
    vo, ao, vn, an = v, a, v2, a2
    flips = 0
    for k in range(k0, n):
        e = aug[k]
        for j in range(m):
            for i in range(1, s + 1):
                qb[i], kb[i] = _nb_exp_split(vo[i - 1, j] + log_adv[i - 1, j] - vo[i, j])
            for i in range(1, s + 1):
                big_q = qb[i] * fb[i]
                adv = vo[i - 1, j] + log_adv[i - 1, j]
                an[i, j] = (ao[i, j] + big_q * ao[i - 1, j]) / max(big_q, 1.0)
                vn[i, j] = max(vo[i, j], adv) + e[i - 1, j]
        t = t0 + k
        if t % _CHUNK == 0 and t + 1 < n_total:
            _nb_fold(vn, an)
        vo, ao, vn, an = vn, an, vo, ao
        flips += 1
    if flips % 2:
        v[:, :] = vo
        a[:, :] = ao


def _nb_viterbi_run(aug, k0, v, log_adv):  # pragma: no cover (numba)
    """Advance the max-plus state over the frames ``aug[k0:]`` (viterbi_all); v is an
    (S + 1, M) buffer, row 0 LOG_ZERO padding, rows 1.. delta + log a_ii. States from the last
    down, so each row reads its predecessor's value of the previous frame in place."""
    n, s, m = aug.shape
    for k in range(k0, n):
        e = aug[k]
        for i in range(s, 0, -1):
            vp, la, vc, ee = v[i - 1], log_adv[i - 1], v[i], e[i - 1]
            for j in range(m):
                vc[j] = max(vc[j], vp[j] + la[j]) + ee[j]


def _nb_viterbi_paths(e, delta, log_stay, log_adv, states, logprob):  # pragma: no cover
    """Viterbi of K primitives (numba): e (K, T, S) emissions, delta (K, S) their first frame
    (changed in place), log_stay and log_adv (K, S), log_adv[:, 0] = -inf (state 0 is never
    entered by advancing); fills states (K, T) and logprob (K,) (not yet floored at
    LOG_ZERO). The steps and ties of :func:`.viterbi.viterbi`; states from the last down and
    a select instead of a branch, which LLVM vectorises (the branch would mispredict on every
    other state)."""
    n_models, n, s = e.shape
    advanced = np.zeros((n, s), np.bool_)
    for q in range(n_models):
        dq, eq, ls, la = delta[q], e[q], log_stay[q], log_adv[q]
        for t in range(1, n):
            et, adt = eq[t], advanced[t]
            for i in range(s - 1, 0, -1):
                stay = dq[i] + ls[i]
                adv = dq[i - 1] + la[i]
                up = adv > stay
                adt[i] = up
                dq[i] = (adv if up else stay) + et[i]
            stay = dq[0] + ls[0]
            adv = 0.0 + la[0]
            adt[0] = adv > stay
            dq[0] = (adv if adv > stay else stay) + et[0]
        cur = 0
        for i in range(1, s):
            if dq[i] > dq[cur]:
                cur = i
        logprob[q] = dq[cur]
        states[q, n - 1] = cur
        for t in range(n - 1, 0, -1):
            if advanced[t, cur]:
                cur -= 1
            states[q, t - 1] = cur


NUMBA_SOURCES = {"forward_run": _nb_forward_run, "forward_column": _nb_forward_column,
                 "viterbi_run": _nb_viterbi_run, "viterbi_paths": _nb_viterbi_paths}


def compile_kernels(numba) -> dict:
    """The kernels of ``NUMBA_SOURCES`` compiled with ``numba`` (the imported module), cached
    on disk so that later processes load them instead of compiling again."""
    global _nb_exp_split, _nb_fold
    # "contract" lets LLVM fuse multiply-adds (one rounding instead of two); no other
    # fast-math liberty is taken.
    jit = numba.njit(cache=True, nogil=True, boundscheck=False, fastmath={"contract"})
    # the kernels' helpers, compiled into each caller (as if written out there)
    inline = numba.njit(inline="always", cache=True)
    _nb_exp_split, _nb_fold = inline(_nb_exp_split), inline(_nb_fold)
    return {name: jit(fn) for name, fn in NUMBA_SOURCES.items()}
