"""Batched scoring and synthesis kernels for a :class:`.library.PrimitiveLibrary`.

Pure numpy, with an optional numba backend (no scipy, no hmmlearn, and numba only on the first
kernel call: importing this module is cheap). Conventions:

- ``X`` is a (T, D) sequence of state vectors (ALGORITHM.md section 2), one row per frame
  (``dt`` = 0.01 s). All log-likelihoods are natural logs of probability densities in the
  state-vector units, summed over the observed dims and frames.
- ``mask`` selects the observed dims. ``None``: all. A (D,) bool array, an int array of dims or a
  ``slice`` (e.g. ``SELF_DIMS``): the same dims in every frame. A (T, D) bool array: per frame,
  e.g. all 26 dims over the observed window and only the partner dims 23-25 over the prediction
  horizon (ALGORITHM.md section 5). Unobserved entries of ``X`` are ignored (they may be NaN);
  a frame with no observed dim contributes 0 but still takes a transition step. With diagonal
  Gaussians, dropping dims is exact marginalisation.
- ``start``: ``"uniform"`` allows every state at the first frame (probability 1/S each), for
  windows cut from the middle of an interaction; ``"first"`` uses the model's own ``startprob``
  (state 0 for trained primitives).

Emissions are one GEMM of per-frame features ``[x^2, x, 1]`` (masked) against the library's
precomputed parameter matrix (per run of frames observing the same dims, a compact
(2 k + 2, S M) one whose constant terms are pre-summed; for scattered per-frame masks the
(3 D + 1, S M) one with per-dim observed flags). Internally they are kept states-major, (T, S, M),
with log a_ii folded in (the last parameter row), because the band recursion then needs one
contiguous shift and no per-frame addition of log a_ii.

Forward algorithm (``forward_loglik``): exact for any finite input, no underflow, no fallback
path; like the Viterbi scores, its results are floored at ``LOG_ZERO`` (-1e300) once, after
the recursion (a window whose ``x^2`` feature overflows, |x| above about 1.3e154, has -inf or
NaN emissions, and its log-likelihood is reported as ``LOG_ZERO`` too). Each state s carries
a log reference ``delta_t[s]`` that follows the max-product (Viterbi) recursion, and a linear
factor ``alpha_hat_t[s] = alpha_t[s] / exp(delta_t[s])``.
Because one of the two predecessors of s attains the max, the band recursion becomes
``alpha_hat_t[s] = (alpha_hat[s] + Q alpha_hat[s-1]) / max(1, Q)`` with
``Q = exp(advance - stay)``: reachable factors stay in [1, 2^t] (never subnormal, which numpy
computes 15-25x slower) and ``Q`` is clipped to ``exp(+-350)`` before ``exp`` (numpy's exp is
also 15-25x slower on inputs that underflow), which changes results by less than 1e-70
relative. Every 256 frames the factors are folded into the references, so any length works.
Cost: eleven numpy calls on (S, M) arrays per frame. (The textbook scaled forward, one
normalising constant per model and frame, is cheaper per frame but loses mass that underflows in
one state and dominates later frames: with a per-frame underflow check it was off by 2 % of the
log-likelihood on primitives far from the window; a safe check, total rescaling below e^600,
sent 30-40 % of a synthetic 200-primitive library to a log-space fallback, which then costs more
than this kernel.)

Recognition (``recognise``): the primitive of highest forward log-likelihood, exactly the
``argmax`` of :func:`forward_loglik`, without running the forward over every primitive. For
every primitive, Viterbi <= forward <= Viterbi + log(number of state paths) (the forward sums at
most that many path probabilities, each at most the best one), so only the primitives whose
Viterbi score is within log(number of paths) of the best Viterbi score (about 87 nats for 250
frames and 30 states) can hold the forward maximum. On the decisions of ``six_agents`` that left
1-3 of 200 primitives; the max-plus recursion costs three numpy calls per frame instead of
eleven, and the forward over the few candidates runs in log space (``np.logaddexp``, three
calls per frame on a few columns; the numba backend runs its forward on them).

Several calls on one sequence: :func:`emission_features` computes its per-frame features (the
GEMMs' left operand) once, and :func:`recognise` and :func:`viterbi_many` take them in place of
``X`` and ``mask`` (the reasoner scores every primitive, then traces the next best ones).

Emissions in chunks: for an ``X`` array, ``recognise`` (both backends) and ``forward_loglik``
(numba) compute the emissions 16 frames at a time into one reused buffer and consume them while
they are in cache, wherever the run's parameter matrix is at most 1 MB (the few dims of the
reasoner's sequences; not all 26 dims, whose 2.6 MB of parameters every chunk would read again):
the (T, S, M) array of a 250-frame sequence is 12 MB, and writing it out and reading it back
cost more than the max-plus recursion over it. ``recognise`` also takes the primitives in groups
of 128 so that a larger library's parameters stay in cache too.

Backends (:func:`backend`, :func:`set_backend`, or the environment variable
``RECURSIVE_CROWD_KERNELS`` = ``auto`` | ``numpy`` | ``numba``): ``auto`` (default) uses numba
when it can be imported, else numpy. The numba kernels run the same recursions in one compiled
loop per call (no per-frame numpy call), with ``exp`` evaluated by a vectorisable Cody-Waite
reduction and a degree-13 Taylor polynomial (within 5e-16 relative of numpy's ``exp`` on the
clipped range) and fused multiply-adds; their results equal the numpy ones to about 1e-15
relative (``tests/test_fast_paths.py`` pins 1e-12). They are compiled on first use and cached on
disk (``cache=True``; the first compilation takes about 10 s, a cached load about 0.5 s with the
import of numba).
"""

from __future__ import annotations

import functools
import math
import os
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .library import LOG_ZERO

if TYPE_CHECKING:
    from .library import PrimitiveLibrary

__all__ = [
    "BACKENDS",
    "EmissionFeatures",
    "Emissions",
    "Recognition",
    "SlidingEmissions",
    "backend",
    "emission_features",
    "emission_loglik",
    "emissions",
    "forward_loglik",
    "recognise",
    "set_backend",
    "synthesize",
    "viterbi",
    "viterbi_all",
]

STARTS = ("uniform", "first")
SYNTH_MODES = ("sample", "expected")

_CLIP = 350.0  # exp(+-350) keeps Q * alpha_hat (alpha_hat <= 2^256) far below overflow
_CHUNK = 256  # frames between folds of alpha_hat into the references (alpha_hat <= 2^_CHUNK)
_MAX_RUNS = 8  # per-frame masks with more runs of equal rows use one zero-padded GEMM


# --------------------------------------------------------------------------------------------
# backends

BACKENDS = ("auto", "numpy", "numba")
BACKEND_ENV = "RECURSIVE_CROWD_KERNELS"

_requested = os.environ.get(BACKEND_ENV, "auto").strip().lower() or "auto"
_numba_kernels = None  # the compiled functions once built; False when numba is unavailable


def set_backend(name: str) -> None:
    """Select the kernels: ``"auto"`` (numba if importable, else numpy), ``"numpy"`` or
    ``"numba"`` (ImportError now if numba cannot be imported)."""
    global _requested
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
    if name == "numba" and not _load_numba():
        raise ImportError("the numba backend needs numba: pip install numba")
    _requested = name


def backend() -> str:
    """The backend the kernels use now: ``"numba"`` or ``"numpy"`` (resolving ``"auto"``
    imports numba, about 0.3 s, on the first call)."""
    return "numba" if _nb() is not None else "numpy"


def _nb():
    """The numba kernels, or None for the numpy path."""
    if _requested == "numpy":
        return None
    if _requested not in BACKENDS:
        raise ValueError(f"{BACKEND_ENV}={_requested!r}: expected one of {BACKENDS}")
    kernels = _load_numba()
    if not kernels:
        if _requested == "numba":
            raise ImportError(f"{BACKEND_ENV}=numba but numba cannot be imported")
        return None
    return kernels


def _load_numba():
    global _numba_kernels
    if _numba_kernels is None:
        try:
            import numba
        except ImportError:
            _numba_kernels = False
        except Exception as exc:  # a broken numba install must not break the agents
            import warnings

            warnings.warn(f"numba failed to import ({type(exc).__name__}: {exc}); the "
                          "recognition kernels use the pure-numpy path", RuntimeWarning,
                          stacklevel=2)
            _numba_kernels = False
        else:
            # "contract" lets LLVM fuse multiply-adds (FMA: one rounding instead of two, about
            # a third off the forward recursion here); no other fast-math liberty is taken.
            jit = numba.njit(cache=True, nogil=True, boundscheck=False, fastmath={"contract"})
            # the kernels' helpers, compiled into each caller (as if written out there)
            global _nb_exp_split, _nb_fold
            inline = numba.njit(inline="always", cache=True)
            _nb_exp_split, _nb_fold = inline(_nb_exp_split), inline(_nb_fold)
            _numba_kernels = {name: jit(fn) for name, fn in _NUMBA_SOURCES.items()}
    return _numba_kernels


def _writable(a) -> np.ndarray:
    """A C-contiguous, writable float64 copy: numba compiles read-only arrays (the library's)
    as another type, so a copy (microseconds for (S, M)) keeps one specialisation per kernel."""
    return np.array(a, dtype=np.float64, order="C")


def _contiguous(a) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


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
    13 dependent multiply-adds, so across 1-3 columns the loop waits on it; about 4x faster
    for one column)."""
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
    LOG_ZERO). The steps and ties of kernels.viterbi; states from the last down and a select
    instead of a branch, which LLVM vectorises (the branch mispredicted on every other state)."""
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


_NUMBA_SOURCES = {"forward_run": _nb_forward_run, "forward_column": _nb_forward_column,
                  "viterbi_run": _nb_viterbi_run,
                  "viterbi_paths": _nb_viterbi_paths}


# --------------------------------------------------------------------------------------------
# masks and features


def _dims_from(mask, n_dims: int) -> np.ndarray:
    """A (D,) bool array from a dims selection (bool (D,), ints, or slice)."""
    if isinstance(mask, slice):
        dims = np.zeros(n_dims, dtype=bool)
        dims[mask] = True
        return dims
    arr = np.asarray(mask)
    if arr.dtype == bool:
        if arr.shape != (n_dims,):
            raise ValueError(f"dims mask has shape {arr.shape}, expected ({n_dims},)")
        return arr.copy()
    if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError("mask must be None, a slice, a (D,) bool array, an int array of dims "
                         "or a (T, D) bool array")
    if arr.size and ((arr < -n_dims).any() or (arr >= n_dims).any()):
        raise ValueError(f"mask dims out of range for D = {n_dims}: {arr}")
    dims = np.zeros(n_dims, dtype=bool)
    dims[arr] = True
    return dims


def _runs(mask, n_frames: int, n_dims: int):
    """[(start, stop, dims (D,) bool)] covering the frames, or None for a per-frame mask with
    too many changes (then the caller zero-pads one GEMM)."""
    if mask is None:
        return [(0, n_frames, np.ones(n_dims, dtype=bool))]
    if not isinstance(mask, slice):
        arr = np.asarray(mask)
        if arr.ndim == 2:
            if arr.dtype != bool:
                raise ValueError(f"a per-frame mask must be bool, got {arr.dtype}")
            if arr.shape != (n_frames, n_dims):
                raise ValueError(f"mask has shape {arr.shape}, expected {(n_frames, n_dims)}")
            if n_frames == 0:
                return []
            change = np.flatnonzero((arr[1:] != arr[:-1]).any(axis=1)) + 1
            if len(change) >= _MAX_RUNS:
                return None
            bounds = [0, *change.tolist(), n_frames]
            return [(a, b, arr[a]) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    return [(0, n_frames, _dims_from(mask, n_dims))]


def _check_x(library: PrimitiveLibrary, X) -> np.ndarray:
    if isinstance(X, EmissionFeatures):
        raise TypeError("EmissionFeatures are taken by recognise and viterbi_many only")
    x = np.asarray(X, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != library.n_dims:
        raise ValueError(f"X has shape {x.shape}, expected (T, {library.n_dims})")
    return x


def _emission_plan(library: PrimitiveLibrary, X, mask, stay: bool):
    """The GEMMs of the emissions: ``[(a, b, feats (b - a, K), rows (K, S M) or None)]`` over
    frames a..b-1 (``emissions = feats @ rows``; rows None: no dim observed, the emissions are
    log a_ii if ``stay``, else 0)."""
    x = _check_x(library, X)
    n_frames, n_dims = x.shape
    flag = 1.0 if stay else 0.0
    runs = _runs(mask, n_frames, n_dims)
    if runs is None:
        w = np.asarray(mask, dtype=bool)
        if not np.isfinite(x[w]).all():
            raise ValueError("X has non-finite values in observed dims")
        xm = np.where(w, x, 0.0)
        feats = np.empty((n_frames, 3 * n_dims + 1))
        np.multiply(xm, xm, out=feats[:, :n_dims])
        feats[:, n_dims:2 * n_dims] = xm
        feats[:, 2 * n_dims:3 * n_dims] = w
        feats[:, 3 * n_dims] = flag
        return [(0, n_frames, feats, library.param_matrix)]
    plan = []
    for a, b, dims in runs:
        if a == b:
            continue
        k = int(dims.sum())
        if k == 0:
            plan.append((a, b, None, None))
            continue
        xs = x[a:b][:, dims] if k < n_dims else x[a:b]
        if not np.isfinite(xs).all():
            raise ValueError(f"X has non-finite values in observed dims (frames {a}-{b - 1})")
        feats = np.empty((b - a, 2 * k + 2))
        np.multiply(xs, xs, out=feats[:, :k])
        feats[:, k:2 * k] = xs
        feats[:, 2 * k] = 1.0
        feats[:, 2 * k + 1] = flag
        plan.append((a, b, feats, library.param_rows(dims)))
    return plan


def _columns(rows: np.ndarray, n_states: int, n_primitives: int, cols) -> np.ndarray:
    """The columns of primitives ``cols`` of an (K, S M) parameter matrix: (K, S len(cols))."""
    k = rows.shape[0]
    return rows.reshape(k, n_states, n_primitives)[:, :, cols].reshape(k, -1)


def _augmented(library: PrimitiveLibrary, X, mask, stay: bool, cols=None) -> np.ndarray:
    """(T, S, M) emission log-densities, plus log a_ii if ``stay``; with ``cols``, those of the
    primitives ``cols`` only, (T, S, len(cols))."""
    plan = _emission_plan(library, X, mask, stay)
    return _apply_plan(library, plan, np.shape(X)[0], stay, cols)


def _apply_plan(library, plan, n_frames: int, stay: bool, cols=None) -> np.ndarray:
    s = library.n_states
    m = library.n_primitives if cols is None else len(cols)
    out = np.empty((n_frames, s * m))
    for a, b, feats, rows in plan:
        if rows is None:
            if stay:
                log_stay = library.log_stay if cols is None else library.log_stay[:, cols]
                out[a:b] = log_stay.reshape(-1)
            else:
                out[a:b] = 0.0
            continue
        if cols is not None:
            rows = _columns(rows, s, library.n_primitives, cols)
        np.matmul(feats, rows, out=out[a:b])
    return out.reshape(n_frames, s, m)


class Emissions:
    """Precomputed per-frame emissions of one library, for reuse across kernel calls.

    Pass it (or a list of them, concatenated in time) instead of ``X`` to
    :func:`forward_loglik`, :func:`viterbi_all` and :func:`viterbi`. Build with
    :func:`emissions` or :meth:`SlidingEmissions.window`.
    """

    __slots__ = ("library", "_aug")

    def __init__(self, library: PrimitiveLibrary, aug: np.ndarray):
        self.library = library
        self._aug = aug  # (T, S, M), log a_ii folded in

    def __len__(self) -> int:
        return self._aug.shape[0]

    @property
    def loglik(self) -> np.ndarray:
        """(T, M, S) log N(x_t | state) summed over the observed dims (a new array)."""
        return (self._aug - self.library.log_stay).transpose(0, 2, 1)


def emissions(library: PrimitiveLibrary, X, mask=None) -> Emissions:
    """Emissions of the (T, D) sequence ``X`` for every state of every primitive."""
    return Emissions(library, _augmented(library, X, mask, stay=True))


class EmissionFeatures:
    """The per-frame features of one (T, D) sequence (with its mask) for the emission GEMMs
    of one library, computed once for several kernel calls on that sequence: pass it as ``X``,
    without ``mask``, to :func:`recognise` and :func:`viterbi_many` (the reasoner scores every
    primitive, then the paths of the next best ones on the same sequence). Build with
    :func:`emission_features`; the results are those of passing ``X`` and ``mask``."""

    def __init__(self, library: PrimitiveLibrary, X, mask=None):
        self.library = library
        self.sequence, self.mask = X, mask  # what they were computed from (not copied)
        self.n_frames = int(np.shape(X)[0])
        self._plans = {True: _emission_plan(library, X, mask, stay=True)}

    def __len__(self) -> int:
        return self.n_frames

    def plan(self, stay: bool):
        """The emission plan (see ``_emission_plan``) with log a_ii folded in or not."""
        hit = self._plans.get(stay)
        if hit is None:
            hit = []
            for a, b, feats, rows in self._plans[True]:
                if feats is not None:
                    feats = feats.copy()
                    feats[:, -1] = 0.0  # the stay flag, the last feature of every layout
                hit.append((a, b, feats, rows))
            self._plans[stay] = hit
        return hit


def emission_features(library: PrimitiveLibrary, X, mask=None) -> EmissionFeatures:
    """:class:`EmissionFeatures` of the (T, D) sequence ``X`` (``mask`` as in
    :func:`forward_loglik`)."""
    return EmissionFeatures(library, X, mask)


def _plan_of(library: PrimitiveLibrary, X, mask, stay: bool):
    """The emission plan and frame count of an array ``X`` or of :class:`EmissionFeatures`."""
    if isinstance(X, EmissionFeatures):
        if X.library is not library:
            raise ValueError("these EmissionFeatures were computed for another library")
        if mask is not None:
            raise ValueError("EmissionFeatures carry their mask; pass mask=None")
        return X.plan(stay), X.n_frames
    return _emission_plan(library, X, mask, stay), int(np.shape(X)[0])


def emission_loglik(library: PrimitiveLibrary, X, mask=None) -> np.ndarray:
    """(T, M, S) log N(x_t | state) summed over the observed dims (one GEMM; a transposed view
    of a states-major array)."""
    return _augmented(library, X, mask, stay=False).transpose(0, 2, 1)


def _blocks(library: PrimitiveLibrary, X, mask) -> list[np.ndarray]:
    if _is_emissions(X):
        if isinstance(X, Emissions):
            X = [X]
        if mask is not None:
            raise ValueError("mask applies to X arrays, not to precomputed Emissions")
        for e in X:
            if e.library is not library:
                raise ValueError("Emissions were computed for another library")
        return [e._aug for e in X if len(e)]
    aug = _augmented(library, X, mask, stay=True)
    return [aug] if len(aug) else []


def _frames(blocks: list[np.ndarray]) -> list[np.ndarray]:
    return [blk[i] for blk in blocks for i in range(blk.shape[0])]


def _start(library: PrimitiveLibrary, start: str):
    """(log start (S, M) or scalar, initial alpha_hat (S, M))."""
    if start == "uniform":
        s = library.n_states
        return -np.log(s), np.ones((s, library.n_primitives))
    if start == "first":
        return library.log_startprob, (library.startprob.T > 0).astype(np.float64)
    raise ValueError(f"start must be one of {STARTS}, got {start!r}")


# --------------------------------------------------------------------------------------------
# forward and Viterbi


def forward_loglik(library: PrimitiveLibrary, X, mask=None, start: str = "uniform") -> np.ndarray:
    """(M,) log p(X | primitive m) by the forward algorithm, for every primitive at once.

    ``X``: a (T, D) array (with ``mask``), an :class:`Emissions` or a list of them. Exact (see
    the module docstring), finite for any finite input however far from every model. An empty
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


def _plan_blocks(n_states: int, n_primitives: int, log_stay, plan):
    """The emissions of a plan as (n, S, M) blocks. Where the run's parameter matrix fits in
    cache next to them (the few dims of the reasoner's sequences), ``_PLAN_CHUNK`` frames at a
    time in one reused buffer (each block valid until the next is asked for), so they are
    consumed before they leave the cache; else (all 26 dims: 2.6 MB of parameters, which
    every chunk would read again) one GEMM per run. ``log_stay`` (S, M): the emissions of
    frames with no observed dim."""
    s, m = n_states, n_primitives
    buf = None
    for a, b, feats, rows in plan:
        n_run = b - a
        if rows is not None and rows.nbytes > _PLAN_PARAM_BYTES:
            out = np.empty((n_run, s * m))
            np.matmul(feats, rows, out=out)
            yield out.reshape(n_run, s, m)
            continue
        if buf is None:
            buf = np.empty((_PLAN_CHUNK, s * m))
        for c in range(0, n_run, _PLAN_CHUNK):
            n = min(_PLAN_CHUNK, n_run - c)
            out = buf[:n]
            if rows is None:
                out[:] = log_stay.reshape(-1)
            else:
                np.matmul(feats[c:c + n], rows, out=out)
            yield out.reshape(n, s, m)


_PLAN_CHUNK = 16  # frames of emissions per GEMM: 16 x 30 x 128 x 8 B = 0.5 MB stays in L2 ...
_PLAN_PARAM_BYTES = 1 << 20  # ... beside parameters of at most 1 MB (level-1 dims, 200: 0.7 MB)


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
        # array operands: a Python scalar costs ~0.6 us of conversion per call, np.clip ~3 us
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


_FEW_COLUMNS = 4  # recognise's candidates (1-3 on six_agents) run one primitive at a time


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
    for the primitives that can hold the maximum (see the module docstring). ``X`` as in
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
        # the Viterbi scores from emissions computed a few frames at a time (they stay in cache:
        # the whole (T, S, M) array is 12 MB for 250 frames), then the candidates' emissions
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


_GROUP = 128  # primitives per group in recognise's Viterbi pass (measured: 128 to 512 alike)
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


_LOGSPACE_MAX = 16  # numpy path: more candidates than this run the linear-space forward


def _is_emissions(X) -> bool:
    return isinstance(X, Emissions) or (
        isinstance(X, (list, tuple)) and all(isinstance(e, Emissions) for e in X))


def _model_index(library: PrimitiveLibrary, m) -> int:
    m = int(m)
    if not -library.n_primitives <= m < library.n_primitives:
        raise IndexError(f"primitive {m} out of range for {library.n_primitives} primitives")
    return m % library.n_primitives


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
    # model), which made the backtrace step to state -1.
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


# --------------------------------------------------------------------------------------------
# synthesis


def synthesize(library: PrimitiveLibrary, m: int, state: int, n_frames: int, rng=None,
               mode: str = "sample"):
    """Nodes and outputs that primitive ``m`` generates after node ``state`` (paper section 2).

    Returns ``(states (n_frames,) int, outputs (n_frames, D))``: ``states[k]`` is the node at
    k + 1 frames after the current one, ``outputs[k]`` its output mean (state-vector units).

    - ``mode="sample"``: each next node is drawn from the transition row of the previous one
      (stay with probability a_ii, else advance), with ``rng`` (a ``numpy.random.Generator``;
      a fresh unseeded one if None). One uniform is drawn per frame.
    - ``mode="expected"``: deterministic; every following node is kept for its expected
      duration ``1 / (1 - a_ii)`` frames (rounded half up, at least 1). The current node,
      already occupied for an unknown time, is kept for its expected *remaining* duration
      ``a_ii / (1 - a_ii)`` (rounded half up, may be 0), since durations are geometric.

    The last node is absorbing: once reached it is kept.
    """
    s_count = library.n_states
    m = _model_index(library, m)
    state = int(state)
    if not 0 <= state < s_count:
        raise ValueError(f"state {state} out of range for {s_count} states")
    n_frames = int(n_frames)
    if n_frames < 0:
        raise ValueError("n_frames must be >= 0")
    stay = library.stay_prob[:, m].tolist()
    last = s_count - 1
    out = []
    if mode == "sample":
        if rng is None:
            rng = np.random.default_rng()
        cur = state
        for u in rng.random(n_frames).tolist():
            if cur < last and u >= stay[cur]:
                cur += 1
            out.append(cur)
    elif mode == "expected":
        # one np.repeat of the nodes state..last by their durations (a loop over frames cost
        # more than the rest of a fallback response)
        a = library.stay_prob[state:, m]
        with np.errstate(divide="ignore"):
            keep = np.maximum(1.0, np.floor(1.0 / (1.0 - a) + 0.5))
            if len(a):
                keep[0] = np.floor(a[0] / (1.0 - a[0]) + 0.5)
        keep[(a >= 1.0) | (np.arange(state, s_count) == last)] = n_frames
        keep = np.minimum(keep, n_frames).astype(np.intp)
        states = np.repeat(np.arange(state, s_count, dtype=np.intp), keep)[:n_frames]
        return states, library.means[m][states]
    else:
        raise ValueError(f"mode must be one of {SYNTH_MODES}, got {mode!r}")
    states = np.asarray(out, dtype=np.intp).reshape(n_frames)
    return states, library.means[m][states]


# --------------------------------------------------------------------------------------------
# incremental emissions


class SlidingEmissions:
    """Emissions of the last ``capacity`` frames, kept in a ring buffer.

    :meth:`push` / :meth:`extend` compute only the new frames' emissions (a GEMV / small GEMM
    against the parameter matrix) and :meth:`window` hands the window, oldest frame first, to
    the scoring kernels without recomputing anything. The buffer is doubled (each row is stored
    twice) so the window is always one contiguous slice.

    Cost note: a single-frame push reads the whole (3 D + 1, S M) parameter matrix, so pushing
    k frames at once with :meth:`extend` (e.g. every decision) is cheaper than k pushes.

    ``mask``: the observed dims (None, a (D,) bool array, ints or a slice), the same for every
    frame.
    """

    def __init__(self, library: PrimitiveLibrary, capacity: int, mask=None):
        capacity = int(capacity)
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        self.library = library
        self.capacity = capacity
        self._mask = None if mask is None else _dims_from(mask, library.n_dims)
        self._buf = np.empty((2 * capacity, library.n_states, library.n_primitives))
        self._count = 0

    def __len__(self) -> int:
        return min(self._count, self.capacity)

    @property
    def n_pushed(self) -> int:
        """Frames pushed since creation or :meth:`clear`."""
        return self._count

    def clear(self) -> None:
        self._count = 0

    def push(self, x) -> None:
        """Append one (D,) frame."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.library.n_dims,):
            raise ValueError(f"x has shape {x.shape}, expected ({self.library.n_dims},)")
        self.extend(x[None, :])

    def extend(self, X) -> None:
        """Append the frames of a (k, D) array, in order."""
        x = _check_x(self.library, X)
        n_new = x.shape[0]
        if n_new == 0:
            return
        keep = min(n_new, self.capacity)
        rows = _augmented(self.library, x[n_new - keep:], self._mask, stay=True)
        pos = (self._count + (n_new - keep) + np.arange(keep)) % self.capacity
        self._buf[pos] = rows
        self._buf[pos + self.capacity] = rows
        self._count += n_new

    def window(self) -> Emissions:
        """The held frames' emissions, oldest first: a view, valid until the next push."""
        n = len(self)
        start = (self._count - n) % self.capacity
        return Emissions(self.library, self._buf[start:start + n])
