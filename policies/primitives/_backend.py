"""Which implementation the kernels run: numpy, or the numba-compiled recursions.

Chosen by :func:`set_backend` or the environment variable ``RECURSIVE_CROWD_KERNELS`` =
``auto`` | ``numpy`` | ``numba``; ``auto`` (default) uses numba when it can be imported, else
numpy. numba is imported and the kernels compiled (or loaded from the on-disk cache) on the first
kernel call, not at import, so that importing the kernels stays cheap.
"""

from __future__ import annotations

import os

import numpy as np

from ._numba_kernels import compile_kernels

BACKENDS = ("auto", "numpy", "numba")
BACKEND_ENV = "RECURSIVE_CROWD_KERNELS"

_requested = os.environ.get(BACKEND_ENV, "auto").strip().lower() or "auto"
_compiled = None  # the compiled kernels once built; False when numba is unavailable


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
    imports numba on the first call)."""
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
    """The compiled kernels (a dict by name), or False when numba cannot be imported."""
    global _compiled
    if _compiled is None:
        try:
            import numba
        except ImportError:
            _compiled = False
        except Exception as exc:  # a broken numba install must not break the agents
            import warnings

            warnings.warn(f"numba failed to import ({type(exc).__name__}: {exc}); the "
                          "recognition kernels use the pure-numpy path", RuntimeWarning,
                          stacklevel=2)
            _compiled = False
        else:
            _compiled = compile_kernels(numba)
    return _compiled


def _writable(a) -> np.ndarray:
    """A C-contiguous, writable float64 copy: numba compiles read-only arrays (the library's)
    as another type, so a copy keeps one specialisation per kernel."""
    return np.array(a, dtype=np.float64, order="C")


def _contiguous(a) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a if a.flags.writeable else a.copy()
