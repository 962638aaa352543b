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

On disk a library is a pair ``<path>.npz`` + ``<path>.json`` (:mod:`.library_files`, which
also says how the pair is made reproducible); the constructor and :meth:`PrimitiveLibrary.load`
run the same checks (:mod:`.library_checks`), and ``load`` raises :class:`LibraryFormatError`
naming the file and the problem.

The scoring kernels (:mod:`.kernels`) read lazily cached, precomputed views of the parameters
(``log_stay``, ``param_matrix``, ...), which the library inherits from
:class:`.scoring_views.ScoringViews`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .library_checks import (
    FRAMES,
    check_arrays,
    check_metadata,
    check_variance_floor,
    json_default,
)
from .library_files import (
    FORMAT_VERSION,
    LibraryFormatError,
    npz_bytes,
    read_library,
    write_library,
)
from .scoring_views import LOG_ZERO, ScoringViews, readonly

__all__ = [
    "FORMAT_VERSION",
    "FRAMES",
    "LOG_ZERO",
    "LibraryFormatError",
    "PrimitiveLibrary",
    "json_default",
    "synthetic_library",
]


class PrimitiveLibrary(ScoringViews):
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
                arrays[name] = readonly(value)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{name} is not a numeric array: {exc}") from None
        check_arrays(**arrays)
        meta = check_metadata(arrays["startprob"].shape[0], arrays["means"].shape[2], labels,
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
            self._checksum = hashlib.sha256(npz_bytes(self._arrays)).hexdigest()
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
        new = check_variance_floor(floor, self.n_dims)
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

    # ---------------------------------------------------------------- persistence
    def _json_fields(self) -> dict[str, Any]:
        """The metadata the json holds after the format header, in its order."""
        return {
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
        npz_path, json_path, self._checksum = write_library(path, self._arrays,
                                                            self._json_fields())
        return npz_path, json_path

    @classmethod
    def load(cls, path) -> PrimitiveLibrary:
        """Read and validate ``<path>.npz`` + ``<path>.json`` (``path`` with or without either
        extension). Raises :class:`LibraryFormatError` naming the file and the problem:
        missing file, corrupt json, unsupported version, truncated or corrupt npz, checksum
        mismatch, missing / unexpected / non-float64 arrays, bad shapes, non-finite values,
        non-positive variances, non-stochastic rows, transitions outside the left-to-right band,
        metadata of the wrong length."""
        arrays, meta, sha, json_path = read_library(path)
        try:
            lib = cls(arrays["startprob"], arrays["transmat"], arrays["means"],
                      arrays["variances"], labels=meta["labels"], conditions=meta["conditions"],
                      seeds=meta["seeds"], frame=meta["frame"], dt=meta["dt"],
                      variance_floor=meta["variance_floor"], info=meta["info"])
        except ValueError as exc:
            raise LibraryFormatError(f"{json_path}: bad metadata: {exc}") from None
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
