"""The on-disk format of a primitive library: a ``<path>.npz`` + ``<path>.json`` pair.

The npz holds the four arrays (no pickles); the json holds the metadata, the format version and
the byte size and sha256 of the npz. The npz is written deterministically (fixed zip timestamps,
fixed order), so a library rebuilt from the same seeds has the same checksum. Reading validates
everything and raises :class:`LibraryFormatError` naming the file and the problem.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .library_checks import check_arrays

__all__ = [
    "ARRAY_NAMES",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "SUPPORTED_VERSIONS",
    "LibraryFormatError",
    "library_paths",
    "npz_bytes",
    "read_library",
    "write_library",
]

FORMAT_VERSION = 1
"""Version of the on-disk format written by :meth:`PrimitiveLibrary.save`."""

SUPPORTED_VERSIONS = (1,)
FORMAT_NAME = "recursive-crowd/primitive-library"
ARRAY_NAMES = ("startprob", "transmat", "means", "variances")

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class LibraryFormatError(ValueError):
    """A library file pair is missing, unreadable or inconsistent; the message says which file
    and what is wrong."""


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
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


def library_paths(path) -> tuple[Path, Path]:
    """``(<path>.npz, <path>.json)``, ``path`` given with or without either extension."""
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


def _fail(file: Path, msg: str):
    raise LibraryFormatError(f"{file}: {msg}")


def write_library(path, arrays: Mapping[str, np.ndarray],
                  fields: Mapping[str, Any]) -> tuple[Path, Path, str]:
    """Write ``arrays`` as ``<path>.npz`` and ``fields`` (the library's metadata, in the order
    they appear in the json) after the format header as ``<path>.json``; each file replaced
    atomically, the npz first. Returns the two paths and the npz's sha256."""
    npz_path, json_path = library_paths(path)
    data = npz_bytes(arrays)
    sha = hashlib.sha256(data).hexdigest()
    meta = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "npz": npz_path.name,
        "npz_bytes": len(data),
        "npz_sha256": sha,
        **fields,
    }
    text = json.dumps(meta, indent=1, allow_nan=False) + "\n"
    _atomic_write(npz_path, data)
    _atomic_write(json_path, text.encode("utf-8"))
    return npz_path, json_path, sha


def read_library(path) -> tuple[dict[str, np.ndarray], dict[str, Any], str, Path]:
    """Read and validate the file pair of ``path`` (with or without either extension).

    Returns the four arrays (checked), the json's metadata (its keys present and its sizes
    consistent with the arrays; the metadata itself is checked when the library is built from
    it), the npz's sha256 and the json's path. Raises :class:`LibraryFormatError` naming the
    file and the problem.
    """
    npz_path, json_path = library_paths(path)
    for p in (json_path, npz_path):
        if not p.is_file():
            _fail(p, "missing file (a library is a pair <name>.npz + <name>.json)")
    try:
        text = json_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        _fail(json_path, f"cannot read metadata: {exc}")
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        _fail(json_path, f"corrupt JSON: {exc.msg} at line {exc.lineno} column {exc.colno}")
    except RecursionError:
        _fail(json_path, "corrupt JSON: nested too deeply")
    if not isinstance(meta, dict):
        _fail(json_path, f"corrupt metadata: top level is a {type(meta).__name__}, "
                         "expected an object")
    if meta.get("format") != FORMAT_NAME:
        _fail(json_path, f"not a primitive library: 'format' is {meta.get('format')!r}, "
                         f"expected {FORMAT_NAME!r}")
    version = meta.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int):
        _fail(json_path, f"format_version must be an int, got {version!r}")
    if version not in SUPPORTED_VERSIONS:
        newer = " (written by a newer recursive-crowd)" if version > FORMAT_VERSION else ""
        _fail(json_path, f"unsupported format_version {version}{newer}; "
                         f"this code reads {list(SUPPORTED_VERSIONS)}")
    required = ("npz_bytes", "npz_sha256", "n_primitives", "n_states", "n_dims", "frame",
                "dt", "variance_floor", "labels", "conditions", "seeds", "info")
    for key in required:
        if key not in meta:
            _fail(json_path, f"missing key {key!r}")

    if isinstance(meta["npz_bytes"], bool) or not isinstance(meta["npz_bytes"], int):
        _fail(json_path, f"npz_bytes must be an int, got {meta['npz_bytes']!r}")
    if not isinstance(meta["npz_sha256"], str):
        _fail(json_path, f"npz_sha256 must be a string, got {meta['npz_sha256']!r}")
    try:
        data = npz_path.read_bytes()
    except OSError as exc:
        _fail(npz_path, f"cannot read: {exc}")
    expected_size = meta["npz_bytes"]
    if len(data) < expected_size:
        _fail(npz_path, f"truncated: {len(data)} bytes, the json expects {expected_size}")
    sha = hashlib.sha256(data).hexdigest()
    mismatch = len(data) != expected_size or sha != meta["npz_sha256"]
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            names = list(npz.files)
            arrays = {n: npz[n] for n in ARRAY_NAMES if n in names}
    except Exception as exc:  # zipfile, format and pickle errors all mean "corrupt"
        also = (f"; its sha256 {sha} does not match the json's {meta['npz_sha256']}"
                if mismatch else "")
        _fail(npz_path, f"corrupt npz ({type(exc).__name__}: {exc}){also}")
    if mismatch:
        _fail(npz_path, f"checksum mismatch: the json expects sha256 {meta['npz_sha256']} "
                        f"({expected_size} bytes), the file has {sha} ({len(data)} bytes); "
                        "the npz was modified or the json belongs to another build")
    missing = [n for n in ARRAY_NAMES if n not in names]
    extra = sorted(set(names) - set(ARRAY_NAMES))
    if missing:
        _fail(npz_path, f"missing array(s) {missing}")
    if extra:
        _fail(npz_path, f"unexpected array(s) {extra}")
    try:
        check_arrays(**arrays)
    except ValueError as exc:
        _fail(npz_path, str(exc))
    m, s = arrays["startprob"].shape
    d = arrays["means"].shape[2]
    for key, value in (("n_primitives", m), ("n_states", s), ("n_dims", d)):
        if meta[key] != value:
            _fail(json_path, f"{key} is {meta[key]!r} but the npz arrays have {value}")
    return arrays, meta, sha, json_path
