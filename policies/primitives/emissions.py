"""Emission log-densities of a sequence for every state of every primitive, as GEMMs.

With diagonal Gaussians, a frame's log-density under a state is a linear function of the
features ``[x^2, x, 1]`` of its observed dims, so the emissions of a whole library are one matrix
product of per-frame features against the library's precomputed parameter matrix; dropping
unobserved dims is exact marginalisation. The results are kept states-major, (T, S, M), with
log a_ii folded in, so that the band recursions need one contiguous shift and no per-frame
addition. docs/kernels.md describes the plans and the chunking.

``mask`` selects the observed dims: ``None`` (all), a (D,) bool array, an int array of dims or
a ``slice`` (the same dims in every frame), or a (T, D) bool array (per frame).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .library import PrimitiveLibrary

_MAX_RUNS = 8  # per-frame masks with more runs of equal rows use one zero-padded GEMM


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


# A chunk of _PLAN_CHUNK frames of 128 primitives' emissions stays in L2 cache beside a run's
# parameter matrix of at most _PLAN_PARAM_BYTES (the reasoner's few dims; not all 26 dims).
_PLAN_CHUNK = 16
_PLAN_PARAM_BYTES = 1 << 20


def _plan_blocks(n_states: int, n_primitives: int, log_stay, plan):
    """The emissions of a plan as (n, S, M) blocks. Where the run's parameter matrix fits in
    cache next to them (the few dims of the reasoner's sequences), ``_PLAN_CHUNK`` frames at a
    time in one reused buffer (each block valid until the next is asked for), so they are
    consumed before they leave the cache; else (all 26 dims, whose parameters every chunk
    would read again) one GEMM per run. ``log_stay`` (S, M): the emissions of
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


def _is_emissions(X) -> bool:
    return isinstance(X, Emissions) or (
        isinstance(X, (list, tuple)) and all(isinstance(e, Emissions) for e in X))


def _model_index(library: PrimitiveLibrary, m) -> int:
    m = int(m)
    if not -library.n_primitives <= m < library.n_primitives:
        raise IndexError(f"primitive {m} out of range for {library.n_primitives} primitives")
    return m % library.n_primitives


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
