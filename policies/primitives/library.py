"""A fitted, immutable library of interaction primitives (left-to-right Gaussian HMMs).

A :class:`PrimitiveLibrary` holds ``M`` hidden Markov models of ``S`` states (30 by default)
over ``D``-dimensional state vectors (26: ``[v (3), q (20), p (3)]``, see docs/method.md,
section 2), with diagonal Gaussian outputs and left-to-right transitions (``i -> i`` and
``i -> i+1`` only, the last state absorbing). Arrays, all float64:

- ``startprob`` (M, S): initial node probabilities (training gives ``[1, 0, ..., 0]``).
- ``transmat`` (M, S, S): node transition probabilities, zero outside the band.
- ``means`` (M, S, D): output means, in the units of the state vector (m/s, rad/s, rad, m).
- ``variances`` (M, S, D): output variances (units squared), all > 0.

Metadata per primitive: ``labels`` (dicts such as ``{"self": "swerve_left", "other": "straight"}``),
``conditions`` (JSON dicts describing the demonstration), ``seeds`` (ints). Library metadata:
``frame`` (``"reference"`` or ``"trunk"``: how the partner part ``p`` was expressed), ``dt`` (s),
``variance_floor`` (the floor used in training, a float or one per dim), ``format_version`` and a
free ``info`` dict.

On disk a library is a pair ``<path>.npz`` (the four arrays, no pickles) and ``<path>.json``
(metadata, format version, byte size and sha256 of the npz). The npz is written
deterministically (fixed zip timestamps, fixed order), so a library rebuilt from the same seeds
has the same checksum. :meth:`PrimitiveLibrary.load` validates everything and raises
:class:`LibraryFormatError` naming the file and the problem.

The scoring kernels (:mod:`.kernels`) read the lazily cached, precomputed views below
(``log_stay``, ``param_matrix``, ...); they are internal to the package and use a
states-major layout ``(S, M)`` / column ``s * M + m`` because reductions and shifts along states
are contiguous there.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "FORMAT_VERSION",
    "FRAMES",
    "LibraryFormatError",
    "PrimitiveLibrary",
    "synthetic_library",
]

FORMAT_VERSION = 1
"""Version of the on-disk format written by :meth:`PrimitiveLibrary.save`."""

SUPPORTED_VERSIONS = (1,)
FRAMES = ("reference", "trunk")
FORMAT_NAME = "recursive-crowd/primitive-library"
ARRAY_NAMES = ("startprob", "transmat", "means", "variances")

STOCHASTIC_TOL = 1e-6
"""Tolerance on the row sums of ``startprob`` and ``transmat``."""

# Finite stand-in for log(0): keeps additions finite (no inf - inf = NaN) and, once clipped,
# never reaches numpy's slow exp path. -1e300 absorbs any finite log-likelihood added to it.
LOG_ZERO = -1e300
# A zero self-transition would make log a_ii = LOG_ZERO, which the forward kernel subtracts
# (it folds log a_ii into the emissions); 1e-300 keeps that subtraction exact.
MIN_STAY = 1e-300

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_PARAM_CACHE_SIZE = 8


class LibraryFormatError(ValueError):
    """A library file pair is missing, unreadable or inconsistent; the message says which file
    and what is wrong."""


# --------------------------------------------------------------------------------------------
# validation


def _first_index(bad: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(bad)[0])


MIN_VARIANCE = 1e-12
MAX_VARIANCE = 1e12
"""Range of an output variance (state-vector units squared); also of the variance floor."""

MAX_ABS_MEAN = 1e6
"""Largest magnitude of an output mean (state-vector units: m, rad, m/s)."""

DT_RANGE = (1e-4, 10.0)
"""Range of the library's sampling step, s."""

_VALID_RANGE = {"variances": f"[{MIN_VARIANCE:g}, {MAX_VARIANCE:g}]",
                "means": f"[{-MAX_ABS_MEAN:g}, {MAX_ABS_MEAN:g}]"}


def _check_arrays(startprob, transmat, means, variances) -> None:
    """Raise ValueError describing the first problem found in the four arrays."""
    arrays = {"startprob": startprob, "transmat": transmat, "means": means,
              "variances": variances}
    for name, a in arrays.items():
        if not isinstance(a, np.ndarray):
            raise ValueError(f"{name} is not an array")
        if a.dtype != np.float64:
            raise ValueError(f"{name} has dtype {a.dtype}, expected float64")
    if startprob.ndim != 2:
        raise ValueError(f"bad shape: startprob has shape {startprob.shape}, expected (M, S)")
    m, s = startprob.shape
    if m < 1 or s < 1:
        raise ValueError(f"bad shape: startprob has shape {startprob.shape}, needs M >= 1, S >= 1")
    if transmat.shape != (m, s, s):
        raise ValueError(
            f"bad shape: transmat has shape {transmat.shape}, expected {(m, s, s)} "
            f"from startprob {startprob.shape}")
    if means.ndim != 3 or means.shape[:2] != (m, s) or means.shape[2] < 1:
        raise ValueError(f"bad shape: means has shape {means.shape}, expected {(m, s)} + (D,)")
    if variances.shape != means.shape:
        raise ValueError(
            f"bad shape: variances has shape {variances.shape}, expected {means.shape} "
            f"like means")
    for name, a in arrays.items():
        finite = np.isfinite(a)
        if not finite.all():
            idx = _first_index(~finite)
            raise ValueError(
                f"{name} contains a non-finite value ({a[idx]!r}) at index {idx} "
                f"(primitive {idx[0]})")
    if not (variances > 0).all():
        idx = _first_index(~(variances > 0))
        raise ValueError(
            f"variances must be > 0; found {variances[idx]!r} at index {idx} "
            f"(primitive {idx[0]})")
    # Outside these a primitive's likelihood underflows or overflows for every observation:
    # it silently never scores.
    for name, a, inside in (
            ("variances", variances, (variances >= MIN_VARIANCE) & (variances <= MAX_VARIANCE)),
            ("means", means, np.abs(means) <= MAX_ABS_MEAN)):
        if not inside.all():
            idx = _first_index(~inside)
            raise ValueError(
                f"{name} must lie in {_VALID_RANGE[name]}; found {a[idx]!r} at index {idx} "
                f"(primitive {idx[0]})")
    for name, a in (("startprob", startprob), ("transmat", transmat)):
        if (a < 0).any():
            idx = _first_index(a < 0)
            raise ValueError(f"{name} has a negative probability {a[idx]!r} at index {idx}")
        dev = np.abs(a.sum(axis=-1) - 1.0)
        if (dev > STOCHASTIC_TOL).any():
            idx = _first_index(dev > STOCHASTIC_TOL)
            where = f"primitive {idx[0]}" + (f", state {idx[1]}" if len(idx) > 1 else "")
            raise ValueError(
                f"{name} is not stochastic: a row sums to {a.sum(axis=-1)[idx]!r} "
                f"({where}; tolerance {STOCHASTIC_TOL:g})")
    band = np.eye(s, dtype=bool) | np.eye(s, k=1, dtype=bool)
    outside = (transmat != 0) & ~band
    if outside.any():
        k, i, j = _first_index(outside)
        raise ValueError(
            f"transmat is not left-to-right: primitive {k} has transition {i} -> {j} "
            f"= {transmat[k, i, j]!r} (only i -> i and i -> i+1 are allowed)")


def json_default(obj):
    """``json.dumps`` ``default`` for numpy scalars and arrays."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _jsonable(obj, what: str):
    """Deep copy of ``obj`` through JSON, so the in-memory value equals the loaded one."""
    try:
        return json.loads(json.dumps(obj, default=json_default, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} is not JSON serialisable: {exc}") from None


def _check_variance_floor(vf, n_dims: int):
    if isinstance(vf, (bool, np.bool_)):
        raise ValueError(f"variance_floor must be a number or a list of {n_dims}, got {vf!r}")
    if isinstance(vf, (int, float, np.integer, np.floating)):
        vf = float(vf)
        if not (math.isfinite(vf) and vf > 0):
            raise ValueError(f"variance_floor must be finite and > 0, got {vf!r}")
        if not MIN_VARIANCE <= vf <= MAX_VARIANCE:
            raise ValueError(f"variance_floor must lie in [{MIN_VARIANCE:g}, {MAX_VARIANCE:g}], "
                             f"got {vf!r}")
        return vf
    try:
        arr = np.asarray(vf, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"variance_floor must be a number or a list, got {vf!r}") from None
    if arr.shape != (n_dims,):
        raise ValueError(
            f"variance_floor has shape {arr.shape}, expected a number or ({n_dims},)")
    if not (np.isfinite(arr).all() and (arr > 0).all()):
        raise ValueError("variance_floor entries must be finite and > 0")
    if not ((arr >= MIN_VARIANCE) & (arr <= MAX_VARIANCE)).all():
        raise ValueError(f"variance_floor entries must lie in [{MIN_VARIANCE:g}, "
                         f"{MAX_VARIANCE:g}]")
    return [float(x) for x in arr]


def _check_metadata(n: int, n_dims: int, labels, conditions, seeds, frame, dt, variance_floor,
                    info):
    """Validate and normalise metadata; raise ValueError naming the problem."""
    out = {}
    for name, value in (("labels", labels), ("conditions", conditions)):
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
            raise ValueError(f"{name} must be a list of {n} dicts, got {type(value).__name__}")
        if len(value) != n:
            raise ValueError(f"{name} has {len(value)} entries, expected {n} (one per primitive)")
        for i, item in enumerate(value):
            if not isinstance(item, Mapping):
                raise ValueError(f"{name}[{i}] is a {type(item).__name__}, expected a dict")
        out[name] = tuple(_jsonable(dict(item), f"{name}[{i}]") for i, item in enumerate(value))
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, (Sequence, np.ndarray)):
        raise ValueError(f"seeds must be a list of {n} ints")
    if len(seeds) != n:
        raise ValueError(f"seeds has {len(seeds)} entries, expected {n} (one per primitive)")
    norm_seeds = []
    for i, sd in enumerate(seeds):
        if isinstance(sd, (bool, np.bool_)) or not isinstance(sd, (int, np.integer)):
            raise ValueError(f"seeds[{i}] = {sd!r} is not an int")
        norm_seeds.append(int(sd))
    out["seeds"] = tuple(norm_seeds)
    if frame not in FRAMES:
        raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
    out["frame"] = str(frame)
    if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, (int, float, np.integer,
                                                                np.floating)):
        raise ValueError(f"dt must be a number of seconds, got {dt!r}")
    if not (math.isfinite(float(dt)) and float(dt) > 0):
        raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
    if not DT_RANGE[0] <= float(dt) <= DT_RANGE[1]:
        raise ValueError(f"dt must lie in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s, got {dt!r}")
    out["dt"] = float(dt)
    out["variance_floor"] = _check_variance_floor(variance_floor, n_dims)
    if info is None:
        info = {}
    if not isinstance(info, Mapping):
        raise ValueError(f"info must be a dict, got {type(info).__name__}")
    out["info"] = _jsonable(dict(info), "info")
    return out


# --------------------------------------------------------------------------------------------
# npz serialisation


def _npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """The npz file (as np.savez writes it: stored, zip64) with fixed timestamps and order, so
    that equal arrays always give equal bytes and an equal checksum."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, mode="w", compression=zipfile.ZIP_STORED) as zf:
        for name in ARRAY_NAMES:
            zinfo = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE)
            zinfo.compress_type = zipfile.ZIP_STORED
            zinfo.external_attr = 0o644 << 16
            with zf.open(zinfo, "w", force_zip64=True) as fid:
                np.lib.format.write_array(fid, np.ascontiguousarray(arrays[name]),
                                          allow_pickle=False)
    return buf.getvalue()


def _paths(path) -> tuple[Path, Path]:
    p = Path(os.fspath(path))
    if p.suffix in (".npz", ".json"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".npz"), p.with_name(p.name + ".json")


def _atomic_write(path: Path, data: bytes) -> None:
    # os.open with 0o666 so the umask applies (tempfile.mkstemp would leave the file 0600)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{os.urandom(4).hex()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=np.float64, order="C", copy=True)
    a.flags.writeable = False
    return a


# --------------------------------------------------------------------------------------------


class PrimitiveLibrary:
    """An immutable set of M left-to-right diagonal-Gaussian HMMs and their metadata.

    Parameters
    ----------
    startprob, transmat, means, variances
        Arrays of shapes (M, S), (M, S, S), (M, S, D), (M, S, D); copied, cast to float64 and
        made read-only. Units: probabilities, and the state-vector units (variances squared).
    labels, conditions
        One JSON-serialisable dict per primitive.
    seeds
        One int per primitive (the seed its demonstration / training used).
    frame
        ``"reference"`` or ``"trunk"``: the partner frame the state vectors used.
    dt
        Frame period in seconds (0.01).
    variance_floor
        The variance floor used in training (float, or one per dimension).
    info
        Free JSON-serialisable dict (build parameters, provenance, ...).

    Raises ValueError (:class:`LibraryFormatError` from :meth:`load`) if any array or metadata
    is invalid: shapes, finiteness, variances > 0, stochastic rows within 1e-6, left-to-right
    band, one metadata entry per primitive.
    """

    def __init__(self, startprob, transmat, means, variances, *, labels, conditions, seeds,
                 frame: str, dt: float, variance_floor, info: Mapping | None = None):
        arrays = {}
        for name, value in (("startprob", startprob), ("transmat", transmat), ("means", means),
                            ("variances", variances)):
            try:
                arrays[name] = _readonly(value)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{name} is not a numeric array: {exc}") from None
        _check_arrays(**arrays)
        meta = _check_metadata(arrays["startprob"].shape[0], arrays["means"].shape[2], labels,
                               conditions, seeds, frame, dt, variance_floor, info)
        self._arrays = arrays
        self._meta = meta
        self._checksum: str | None = None
        self._param_cache: dict[bytes, np.ndarray] = {}

    # ---------------------------------------------------------------- arrays and metadata
    @property
    def startprob(self) -> np.ndarray:
        """(M, S) initial node probabilities (read-only)."""
        return self._arrays["startprob"]

    @property
    def transmat(self) -> np.ndarray:
        """(M, S, S) node transition probabilities, left-to-right band (read-only)."""
        return self._arrays["transmat"]

    @property
    def means(self) -> np.ndarray:
        """(M, S, D) output means, state-vector units (read-only)."""
        return self._arrays["means"]

    @property
    def variances(self) -> np.ndarray:
        """(M, S, D) output variances, state-vector units squared (read-only)."""
        return self._arrays["variances"]

    @property
    def labels(self) -> list[dict]:
        """One label dict per primitive, e.g. ``{"self": "swerve_left", "other": "straight"}``
        (a new list; the dicts are the library's own: do not modify them)."""
        return list(self._meta["labels"])

    @property
    def conditions(self) -> list[dict]:
        """One dict per primitive describing its demonstration (a new list; do not modify the
        dicts)."""
        return list(self._meta["conditions"])

    @property
    def seeds(self) -> list[int]:
        """One int per primitive (a new list)."""
        return list(self._meta["seeds"])

    @property
    def frame(self) -> str:
        """``"reference"`` or ``"trunk"``: the frame of the partner part of the state vector."""
        return self._meta["frame"]

    @property
    def dt(self) -> float:
        """Frame period, s."""
        return self._meta["dt"]

    @property
    def variance_floor(self) -> float | list[float]:
        """The training variance floor, state-vector units squared (a float, or one per dim)."""
        vf = self._meta["variance_floor"]
        return list(vf) if isinstance(vf, list) else vf

    @property
    def info(self) -> dict:
        """Free metadata (a copy: the library is immutable)."""
        return json.loads(json.dumps(self._meta["info"]))

    @property
    def format_version(self) -> int:
        return FORMAT_VERSION

    @property
    def n_primitives(self) -> int:
        return self.startprob.shape[0]

    @property
    def n_states(self) -> int:
        return self.startprob.shape[1]

    @property
    def n_dims(self) -> int:
        return self.means.shape[2]

    def __len__(self) -> int:
        return self.n_primitives

    def __repr__(self) -> str:
        return (f"PrimitiveLibrary(M={self.n_primitives}, S={self.n_states}, D={self.n_dims}, "
                f"frame={self.frame!r}, dt={self.dt}, checksum={self.checksum[:12]}...)")

    @property
    def checksum(self) -> str:
        """sha256 (hex) of the npz file: of the loaded file, or of the bytes :meth:`save` would
        write. Equal arrays give equal checksums."""
        if self._checksum is None:
            self._checksum = hashlib.sha256(_npz_bytes(self._arrays)).hexdigest()
        return self._checksum

    def require_frame(self, frame: str) -> None:
        """Raise ValueError unless the library was built with partner frame ``frame``: state
        vectors in the other frame would be scored against the wrong geometry."""
        if frame != self.frame:
            raise ValueError(f"this primitive library was built with frame {self.frame!r}; "
                             f"it cannot score state vectors in frame {frame!r}")

    # ---------------------------------------------------------------- derived
    def subset(self, indices) -> PrimitiveLibrary:
        """A library of the primitives ``indices`` (ints, negative allowed, or a bool mask of
        length M), in that order. ``info`` records the parent's checksum and the indices."""
        idx = np.asarray(indices)
        if idx.dtype == bool:
            if idx.shape != (self.n_primitives,):
                raise ValueError(
                    f"bool mask has shape {idx.shape}, expected ({self.n_primitives},)")
            idx = np.flatnonzero(idx)
        idx = idx.reshape(-1)
        if idx.size == 0:
            raise ValueError("subset needs at least one primitive")
        if not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"indices must be integers or a bool mask, got dtype {idx.dtype}")
        if (idx < -self.n_primitives).any() or (idx >= self.n_primitives).any():
            raise IndexError(f"subset indices out of range for {self.n_primitives} primitives")
        idx = np.where(idx < 0, idx + self.n_primitives, idx)
        info = dict(self._meta["info"])
        info["subset_of"] = self.checksum
        info["subset_indices"] = [int(i) for i in idx]
        return PrimitiveLibrary(
            self.startprob[idx], self.transmat[idx], self.means[idx], self.variances[idx],
            labels=[self._meta["labels"][i] for i in idx],
            conditions=[self._meta["conditions"][i] for i in idx],
            seeds=[self._meta["seeds"][i] for i in idx], frame=self.frame, dt=self.dt,
            variance_floor=self.variance_floor, info=info)

    def with_variance_floor(self, floor) -> PrimitiveLibrary:
        """A library whose variances are ``max(variances, floor)`` (a float or one per dim, in
        state-vector units squared): the recognition-sharpness knob, applied after training.
        It can only raise the floor; ``variance_floor`` becomes the elementwise max of the old
        and new floors and ``info["refloored_from"]`` keeps the old value."""
        new = _check_variance_floor(floor, self.n_dims)
        old = self.variance_floor
        merged = np.maximum(np.asarray(old, dtype=np.float64), np.asarray(new, dtype=np.float64))
        merged_meta = float(merged) if merged.ndim == 0 else [float(v) for v in merged]
        info = dict(self._meta["info"])
        info.setdefault("refloored_from", old)
        return PrimitiveLibrary(
            self.startprob, self.transmat, self.means,
            np.maximum(self.variances, np.asarray(new, dtype=np.float64)),
            labels=self._meta["labels"], conditions=self._meta["conditions"],
            seeds=self._meta["seeds"], frame=self.frame, dt=self.dt,
            variance_floor=merged_meta, info=info)

    # ---------------------------------------------------------------- scoring precomputation
    # Layout for the kernels: states-major (S, M), so that the band recursion's shift along
    # states is a contiguous row offset and sums over states vectorise across models.

    @cached_property
    def stay_prob(self) -> np.ndarray:
        """(S, M) a_ii."""
        s = np.arange(self.n_states)
        return _readonly(self.transmat[:, s, s].T)

    @cached_property
    def advance_prob(self) -> np.ndarray:
        """(S, M): row s holds a_{s-1,s} (the probability of entering s); row 0 is 0."""
        out = np.zeros((self.n_states, self.n_primitives))
        s = np.arange(1, self.n_states)
        out[1:] = self.transmat[:, s - 1, s].T
        return _readonly(out)

    @cached_property
    def log_stay(self) -> np.ndarray:
        """(S, M) log a_ii, with a_ii floored at 1e-300."""
        return _readonly(np.log(np.maximum(self.stay_prob, MIN_STAY)))

    @cached_property
    def log_advance(self) -> np.ndarray:
        """(S, M) log a_{s-1,s}; LOG_ZERO where the probability is 0 (and on row 0)."""
        a = self.advance_prob
        with np.errstate(divide="ignore"):
            out = np.where(a > 0, np.log(a), LOG_ZERO)
        out[0] = LOG_ZERO
        return _readonly(out)

    @cached_property
    def log_advance_rel(self) -> np.ndarray:
        """(S, M) log a_{s-1,s} - log a_{s-1,s-1}; row 0 is 0. The forward kernel carries
        ``delta + log a_ii`` per state, so entering s from s-1 adds this."""
        out = np.zeros((self.n_states, self.n_primitives))
        out[1:] = self.log_advance[1:] - self.log_stay[:-1]
        out[1:] = np.maximum(out[1:], LOG_ZERO)
        return _readonly(out)

    @cached_property
    def log_startprob(self) -> np.ndarray:
        """(S, M) log startprob; LOG_ZERO where 0."""
        with np.errstate(divide="ignore"):
            out = np.where(self.startprob.T > 0, np.log(self.startprob.T), LOG_ZERO)
        return _readonly(out)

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
        return _readonly(p)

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
            rows = _readonly(rows)
            if len(self._param_cache) >= _PARAM_CACHE_SIZE:
                self._param_cache.pop(next(iter(self._param_cache)))
            self._param_cache[key] = rows
        return rows

    # ---------------------------------------------------------------- persistence
    def _json_dict(self, npz_name: str, npz_size: int, sha: str) -> dict[str, Any]:
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "npz": npz_name,
            "npz_bytes": npz_size,
            "npz_sha256": sha,
            "n_primitives": self.n_primitives,
            "n_states": self.n_states,
            "n_dims": self.n_dims,
            "frame": self.frame,
            "dt": self.dt,
            "variance_floor": self.variance_floor,
            "labels": self.labels,
            "conditions": self.conditions,
            "seeds": self.seeds,
            "info": self._meta["info"],
        }

    def save(self, path) -> tuple[Path, Path]:
        """Write ``<path>.npz`` and ``<path>.json`` (``path`` with or without either extension;
        parent directories must exist). Each file is replaced atomically, the npz first.
        Returns the two paths."""
        npz_path, json_path = _paths(path)
        data = _npz_bytes(self._arrays)
        sha = hashlib.sha256(data).hexdigest()
        self._checksum = sha
        meta = self._json_dict(npz_path.name, len(data), sha)
        text = json.dumps(meta, indent=1, allow_nan=False) + "\n"
        _atomic_write(npz_path, data)
        _atomic_write(json_path, text.encode("utf-8"))
        return npz_path, json_path

    @classmethod
    def load(cls, path) -> PrimitiveLibrary:
        """Read and validate ``<path>.npz`` + ``<path>.json`` (``path`` with or without either
        extension). Raises :class:`LibraryFormatError` naming the file and the problem:
        missing file, corrupt json, unsupported version, truncated or corrupt npz, checksum
        mismatch, missing / unexpected / non-float64 arrays, bad shapes, non-finite values,
        non-positive variances, non-stochastic rows, transitions outside the left-to-right band,
        metadata of the wrong length."""
        npz_path, json_path = _paths(path)

        def fail(file: Path, msg: str):
            raise LibraryFormatError(f"{file}: {msg}")

        for p in (json_path, npz_path):
            if not p.is_file():
                fail(p, "missing file (a library is a pair <name>.npz + <name>.json)")
        try:
            text = json_path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            fail(json_path, f"cannot read metadata: {exc}")
        try:
            meta = json.loads(text)
        except json.JSONDecodeError as exc:
            fail(json_path, f"corrupt JSON: {exc.msg} at line {exc.lineno} column {exc.colno}")
        except RecursionError:
            fail(json_path, "corrupt JSON: nested too deeply")
        if not isinstance(meta, dict):
            fail(json_path, f"corrupt metadata: top level is a {type(meta).__name__}, "
                            "expected an object")
        if meta.get("format") != FORMAT_NAME:
            fail(json_path, f"not a primitive library: 'format' is {meta.get('format')!r}, "
                            f"expected {FORMAT_NAME!r}")
        version = meta.get("format_version")
        if isinstance(version, bool) or not isinstance(version, int):
            fail(json_path, f"format_version must be an int, got {version!r}")
        if version not in SUPPORTED_VERSIONS:
            newer = " (written by a newer recursive-crowd)" if version > FORMAT_VERSION else ""
            fail(json_path, f"unsupported format_version {version}{newer}; "
                            f"this code reads {list(SUPPORTED_VERSIONS)}")
        required = ("npz_bytes", "npz_sha256", "n_primitives", "n_states", "n_dims", "frame",
                    "dt", "variance_floor", "labels", "conditions", "seeds", "info")
        for key in required:
            if key not in meta:
                fail(json_path, f"missing key {key!r}")

        if isinstance(meta["npz_bytes"], bool) or not isinstance(meta["npz_bytes"], int):
            fail(json_path, f"npz_bytes must be an int, got {meta['npz_bytes']!r}")
        if not isinstance(meta["npz_sha256"], str):
            fail(json_path, f"npz_sha256 must be a string, got {meta['npz_sha256']!r}")
        try:
            data = npz_path.read_bytes()
        except OSError as exc:
            fail(npz_path, f"cannot read: {exc}")
        expected_size = meta["npz_bytes"]
        if len(data) < expected_size:
            fail(npz_path, f"truncated: {len(data)} bytes, the json expects {expected_size}")
        sha = hashlib.sha256(data).hexdigest()
        mismatch = len(data) != expected_size or sha != meta["npz_sha256"]
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                names = list(npz.files)
                arrays = {n: npz[n] for n in ARRAY_NAMES if n in names}
        except Exception as exc:  # zipfile, format and pickle errors all mean "corrupt"
            also = (f"; its sha256 {sha} does not match the json's {meta['npz_sha256']}"
                    if mismatch else "")
            fail(npz_path, f"corrupt npz ({type(exc).__name__}: {exc}){also}")
        if mismatch:
            fail(npz_path, f"checksum mismatch: the json expects sha256 {meta['npz_sha256']} "
                           f"({expected_size} bytes), the file has {sha} ({len(data)} bytes); "
                           "the npz was modified or the json belongs to another build")
        missing = [n for n in ARRAY_NAMES if n not in names]
        extra = sorted(set(names) - set(ARRAY_NAMES))
        if missing:
            fail(npz_path, f"missing array(s) {missing}")
        if extra:
            fail(npz_path, f"unexpected array(s) {extra}")
        try:
            _check_arrays(**arrays)
        except ValueError as exc:
            fail(npz_path, str(exc))
        m, s = arrays["startprob"].shape
        d = arrays["means"].shape[2]
        for key, value in (("n_primitives", m), ("n_states", s), ("n_dims", d)):
            if meta[key] != value:
                fail(json_path, f"{key} is {meta[key]!r} but the npz arrays have {value}")
        try:
            lib = cls(arrays["startprob"], arrays["transmat"], arrays["means"],
                      arrays["variances"], labels=meta["labels"], conditions=meta["conditions"],
                      seeds=meta["seeds"], frame=meta["frame"], dt=meta["dt"],
                      variance_floor=meta["variance_floor"], info=meta["info"])
        except ValueError as exc:
            fail(json_path, f"bad metadata: {exc}")
        lib._checksum = sha
        return lib


def synthetic_library(n_primitives: int = 200, n_states: int = 30, n_dims: int = 26,
                      seed: int = 0, frame: str = "reference", dt: float = 0.01,
                      variance_range: tuple[float, float] = (1e-3, 3e-2)) -> PrimitiveLibrary:
    """A random library with plausible parameters, for tests and benchmarks (not trained).

    Means follow smooth random walks over the states around a per-primitive offset (about
    unit scale), variances are log-uniform in ``variance_range``, self-transitions uniform in
    [0.85, 0.97] (expected stays of 7-33 frames), the last state absorbing, start in state 0.
    Labels are ``{"self": "synthetic", "other": "synthetic"}``.
    """
    rng = np.random.default_rng(seed)
    m, s, d = n_primitives, n_states, n_dims
    means = np.cumsum(rng.normal(0.0, 0.05, (m, s, d)), axis=1) + rng.normal(0.0, 1.0, (m, 1, d))
    lo, hi = np.log(variance_range[0]), np.log(variance_range[1])
    variances = np.exp(rng.uniform(lo, hi, (m, s, d)))
    stay = rng.uniform(0.85, 0.97, (m, s))
    stay[:, -1] = 1.0
    transmat = np.zeros((m, s, s))
    i = np.arange(s)
    transmat[:, i, i] = stay
    transmat[:, i[:-1], i[:-1] + 1] = 1.0 - stay[:, :-1]
    startprob = np.zeros((m, s))
    startprob[:, 0] = 1.0
    return PrimitiveLibrary(
        startprob, transmat, means, variances,
        labels=[{"self": "synthetic", "other": "synthetic"}] * m,
        conditions=[{"synthetic_seed": seed, "index": k} for k in range(m)],
        seeds=[seed] * m, frame=frame, dt=dt, variance_floor=variance_range[0],
        info={"synthetic": True, "seed": seed})
