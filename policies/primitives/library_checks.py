"""Validation of a primitive library's arrays and metadata.

The constructor of :class:`~policies.primitives.library.PrimitiveLibrary` and the loader of the
files (:mod:`.library_files`) run the same checks, so that a library in memory and one read from
disk obey the same rules. Each check raises ValueError naming the first problem found; the
loader prefixes the file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = [
    "DT_RANGE",
    "FRAMES",
    "MAX_ABS_MEAN",
    "MAX_VARIANCE",
    "MIN_VARIANCE",
    "STOCHASTIC_TOL",
    "check_arrays",
    "check_metadata",
    "check_variance_floor",
    "json_default",
]

FRAMES = ("reference", "trunk")
"""The partner frames a library can be built in (see :attr:`PrimitiveLibrary.frame`)."""

STOCHASTIC_TOL = 1e-6
"""Tolerance on the row sums of ``startprob`` and ``transmat``."""

MIN_VARIANCE = 1e-12
MAX_VARIANCE = 1e12
"""Range of an output variance (state-vector units squared); also of the variance floor."""

MAX_ABS_MEAN = 1e6
"""Largest magnitude of an output mean (state-vector units: m, rad, m/s)."""

DT_RANGE = (1e-4, 10.0)
"""Range of the library's sampling step, s."""

_VALID_RANGE = {"variances": f"[{MIN_VARIANCE:g}, {MAX_VARIANCE:g}]",
                "means": f"[{-MAX_ABS_MEAN:g}, {MAX_ABS_MEAN:g}]"}


def _first_index(bad: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(bad)[0])


def check_arrays(startprob, transmat, means, variances) -> None:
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


def check_variance_floor(vf, n_dims: int):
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


def check_metadata(n: int, n_dims: int, labels, conditions, seeds, frame, dt, variance_floor,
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
    out["variance_floor"] = check_variance_floor(variance_floor, n_dims)
    if info is None:
        info = {}
    if not isinstance(info, Mapping):
        raise ValueError(f"info must be a dict, got {type(info).__name__}")
    out["info"] = _jsonable(dict(info), "info")
    return out
