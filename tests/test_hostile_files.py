"""Hostile files: every loader rejects damaged input with a clear message and runs nothing.

The promise checked for each loader (primitive library, learned-policy model, saved benchmark
results via ``load_episodes`` / ``read_json``, real-data tracks): a truncated, corrupt,
wrong-typed, hugely nested or binary file, a directory in its place, or a symlink to
``/dev/zero`` ends in a ``ValueError`` (or, for a path that cannot be opened, an ``OSError``)
whose message names the file; never another exception, never a hang, never a memory blow-up,
and never code executed from the file (a pickled payload that would create a marker file).

What the other test files already cover is not repeated here: ``tests/test_library.py`` (missing,
truncated, corrupt npz/json, checksum, versions, bad arrays and metadata),
``tests/test_learned.py`` (missing, garbage, truncated, object array, no spec, bad spec,
wrong format and version, bad shapes, NaN, SB3 zip), ``tests/test_harness.py`` (a truncated
last line of ``episodes.jsonl``), ``tests/test_realdata.py`` (malformed lines).

Cases where a loader broke the promise (deep nesting, wrong-typed metadata, overflowing
numbers, /dev/zero symlinks, binary garbage) were found here and fixed in the loaders.
"""

from __future__ import annotations

import builtins
import hashlib
import io
import json
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from benchmarks.rundir import load_episodes, read_json
from policies.learned import load_learned_policy, read_mlp_npz, save_mlp_npz
from policies.primitives.library import LibraryFormatError, PrimitiveLibrary, synthetic_library
from policies.realdata.loaders import load_tracks

ROOT = Path(__file__).resolve().parents[1]
DEEP = "[" * 200_000 + "]" * 200_000  # far beyond the json module's recursion limit
HAS_DEV_ZERO = os.path.exists("/dev/zero")


def rejects(call, path: Path, kinds=(ValueError, OSError)):
    """``call()`` raises one of ``kinds`` whose message names ``path``; returns the error."""
    with pytest.raises(BaseException) as err:  # noqa: PT011 - the type is checked below
        call()
    exc = err.value
    assert isinstance(exc, kinds), f"{type(exc).__name__}: {exc}"
    assert path.name in str(exc), f"the message does not name {path.name}: {exc}"
    return exc


class _Payload:
    """Unpickling this creates ``marker`` (through ``open``): proof that code ran."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (builtins.open, (self.marker, "w"))


def _pickled_array(marker: Path) -> np.ndarray:
    arr = np.empty(1, dtype=object)
    arr[0] = _Payload(marker)
    return arr


def _in_subprocess(code: str, timeout: float = 60.0) -> dict:
    """Run ``code`` (which sets ``call``) in a fresh interpreter limited to 1.5 GiB of address
    space; returns ``{"type", "message"}`` of what ``call()`` raised (or ``"type": None``)."""
    script = textwrap.dedent("""
        import json, resource, sys
        resource.setrlimit(resource.RLIMIT_AS, (1536 * 2**20, 1536 * 2**20))
        sys.path.insert(0, {root!r})
    """).format(root=str(ROOT)) + textwrap.dedent(code) + textwrap.dedent("""
        try:
            call()
            out = {"type": None, "message": ""}
        except BaseException as exc:  # noqa: BLE001
            out = {"type": type(exc).__name__, "message": str(exc)[:500],
                   "value_or_os": isinstance(exc, (ValueError, OSError))}
        print(json.dumps(out))
    """)
    try:
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              timeout=timeout, cwd=ROOT)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the loader did not return within {timeout} s")
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"the loader process died (status {done.returncode}): {done.stderr[-500:]}"
    return json.loads(lines[-1])


def _assert_dev_zero_rejected(code: str, link: Path):
    out = _in_subprocess(code)
    assert out["type"] is not None, "a symlink to /dev/zero was accepted"
    assert out["value_or_os"], f"{out['type']}: {out['message']}"
    assert link.name in out["message"], out


# -- primitive library --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def lib():
    return synthetic_library(n_primitives=3, n_states=4, n_dims=26, seed=0)


@pytest.fixture
def saved_lib(lib, tmp_path):
    lib.save(tmp_path / "lib")
    return tmp_path / "lib.npz", tmp_path / "lib.json"


def _rewrite_npz_consistently(npz: Path, json_path: Path, arrays: dict) -> None:
    """Write ``arrays`` (pickles allowed) as the npz and fix size and checksum in the json, so
    that the loader gets past the checksum to the arrays themselves."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, arr in arrays.items():
            member = io.BytesIO()
            np.save(member, arr, allow_pickle=True)
            zf.writestr(f"{name}.npy", member.getvalue())
    data = buf.getvalue()
    npz.write_bytes(data)
    meta = json.loads(json_path.read_text())
    meta["npz_bytes"] = len(data)
    meta["npz_sha256"] = hashlib.sha256(data).hexdigest()
    json_path.write_text(json.dumps(meta))


def test_library_pickled_payload_is_refused_without_running(lib, saved_lib, tmp_path):
    npz, js = saved_lib
    marker = tmp_path / "executed"
    with np.load(npz) as f:
        arrays = {k: f[k] for k in f.files}
    arrays["means"] = _pickled_array(marker)
    _rewrite_npz_consistently(npz, js, arrays)
    exc = rejects(lambda: PrimitiveLibrary.load(npz), npz, LibraryFormatError)
    assert "corrupt npz" in str(exc)
    assert not marker.exists(), "loading the library unpickled (and ran) the payload"


def test_library_directory_in_place_of_either_file(saved_lib):
    npz, js = saved_lib
    for target in (npz, js):
        data = target.read_bytes()
        target.unlink()
        target.mkdir()
        rejects(lambda: PrimitiveLibrary.load(npz), target, LibraryFormatError)
        target.rmdir()
        target.write_bytes(data)
    PrimitiveLibrary.load(npz)  # restored: loads again


@pytest.mark.skipif(not HAS_DEV_ZERO, reason="no /dev/zero")
@pytest.mark.parametrize("which", ["npz", "json"])
def test_library_symlink_to_dev_zero(saved_lib, which):
    npz, js = saved_lib
    link = npz if which == "npz" else js
    link.unlink()
    link.symlink_to("/dev/zero")
    _assert_dev_zero_rejected(f"""
        from policies.primitives.library import PrimitiveLibrary
        call = lambda: PrimitiveLibrary.load({str(npz)!r})
    """, link)


def test_library_binary_garbage_json(saved_lib):
    npz, js = saved_lib
    js.write_bytes(bytes(range(256)) * 8)
    rejects(lambda: PrimitiveLibrary.load(npz), js, LibraryFormatError)


def test_library_hugely_nested_json(saved_lib):
    npz, js = saved_lib
    js.write_text(DEEP)
    rejects(lambda: PrimitiveLibrary.load(npz), js, LibraryFormatError)


def test_library_wrong_typed_metadata(saved_lib):
    npz, js = saved_lib
    meta = json.loads(js.read_text())
    meta["npz_bytes"] = "12"
    js.write_text(json.dumps(meta))
    rejects(lambda: PrimitiveLibrary.load(npz), js, LibraryFormatError)


# -- learned-policy models ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    rng = np.random.default_rng(0)
    spec = {"activation": "tanh",
            "observation": {"kind": "paper", "dim": 26, "clip": 10.0, "epsilon": 1e-8},
            "action": {"network_low": [-1.0] * 3, "network_high": [1.0] * 3,
                       "low": [-0.5, -0.5, -2.0], "high": [2.0, 0.5, 2.0], "repeat": 1}}
    path = tmp_path_factory.mktemp("model") / "model.npz"
    save_mlp_npz(path, [rng.normal(size=(8, 26)), rng.normal(size=(3, 8))],
                 [np.zeros(8), np.zeros(3)], spec)
    return path


def test_learned_model_loads(model_path):
    load_learned_policy(model_path)


def test_learned_pickled_payload_is_refused_without_running(model_path, tmp_path):
    marker = tmp_path / "executed"
    with np.load(model_path) as f:
        arrays = {k: f[k] for k in f.files}
    arrays["W0"] = _pickled_array(marker)
    bad = tmp_path / "payload.npz"
    with open(bad, "wb") as fh:
        np.savez(fh, **arrays)
    rejects(lambda: load_learned_policy(bad), bad, ValueError)
    assert not marker.exists(), "loading the model unpickled (and ran) the payload"


def test_learned_directory(tmp_path):
    d = tmp_path / "model.npz"
    d.mkdir()
    rejects(lambda: load_learned_policy(d), d, ValueError)


@pytest.mark.skipif(not HAS_DEV_ZERO, reason="no /dev/zero")
def test_learned_symlink_to_dev_zero(tmp_path):
    link = tmp_path / "zero.npz"
    link.symlink_to("/dev/zero")
    _assert_dev_zero_rejected(f"""
        from policies.learned import load_learned_policy
        call = lambda: load_learned_policy({str(link)!r})
    """, link)


def test_learned_hugely_nested_spec(tmp_path):
    bad = tmp_path / "deep.npz"
    with open(bad, "wb") as fh:
        np.savez(fh, spec=np.array(DEEP))
    rejects(lambda: read_mlp_npz(bad), bad, ValueError)


def test_learned_spec_with_absurd_layer_sizes(model_path, tmp_path):
    with np.load(model_path) as f:
        arrays = {k: f[k] for k in f.files}
    spec = json.loads(str(arrays["spec"]))
    spec["layers"] = [26, 10**12, 3]  # must be refused from the shapes, not allocated
    arrays["spec"] = np.array(json.dumps(spec))
    bad = tmp_path / "absurd.npz"
    with open(bad, "wb") as fh:
        np.savez(fh, **arrays)
    rejects(lambda: read_mlp_npz(bad), bad, ValueError)


# -- saved benchmark results: episodes.jsonl ----------------------------------------------------

GOOD_LINE = json.dumps({"index": 0, "seed": 1, "metrics": {}, "error": None})


def test_episodes_binary_garbage_lines_are_skipped(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_bytes(GOOD_LINE.encode() + b"\n" + os.urandom(4096).replace(b"\n", b"") + b"\n")
    assert list(load_episodes(path)) == [0]
    load_episodes(path, repair=True)
    assert path.read_bytes() == GOOD_LINE.encode() + b"\n"  # the good line is kept


def test_episodes_wrong_typed_lines_are_skipped(tmp_path):
    path = tmp_path / "episodes.jsonl"
    junk = ['[1, 2]', '"text"', '{"index": "seven"}', '{"index": null}', '{"index": NaN}',
            '{"no_index": 1}']
    path.write_text("\n".join([GOOD_LINE, *junk]) + "\n")
    assert list(load_episodes(path)) == [0]


def test_episodes_hugely_nested_line_is_skipped(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text(GOOD_LINE + "\n" + '{"index": 1, "x": ' + DEEP + "}\n")
    assert list(load_episodes(path)) == [0]


def test_episodes_overflowing_index_is_skipped(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text(GOOD_LINE + '\n{"index": 1e400}\n')
    assert list(load_episodes(path)) == [0]


def test_episodes_directory(tmp_path):
    d = tmp_path / "episodes.jsonl"
    d.mkdir()
    rejects(lambda: load_episodes(d), d)


@pytest.mark.skipif(not HAS_DEV_ZERO, reason="no /dev/zero")
def test_episodes_symlink_to_dev_zero(tmp_path):
    link = tmp_path / "episodes.jsonl"
    link.symlink_to("/dev/zero")
    _assert_dev_zero_rejected(f"""
        from benchmarks.rundir import load_episodes
        call = lambda: load_episodes({str(link)!r})
    """, link)


# -- saved benchmark results: summary.json / config.json via read_json --------------------------

def _summary(tmp_path) -> Path:
    path = tmp_path / "summary.json"
    path.write_text(json.dumps({"scenario": "head_on", "policies": "straight",
                                "episodes": 1, "metrics": {}}))
    return path


def test_read_json_reads_a_summary(tmp_path):
    assert read_json(_summary(tmp_path))["scenario"] == "head_on"


def test_read_json_directory(tmp_path):
    d = tmp_path / "summary.json"
    d.mkdir()
    rejects(lambda: read_json(d), d)


@pytest.mark.parametrize("damage", ["truncated", "binary", "nested", "not_an_object"])
def test_read_json_damaged_summary(tmp_path, damage):
    path = _summary(tmp_path)
    if damage == "truncated":
        path.write_text(path.read_text()[:20])
    elif damage == "binary":
        path.write_bytes(os.urandom(2048) + b"\xff")
    elif damage == "nested":
        path.write_text(DEEP)
    elif damage == "not_an_object":
        path.write_text("[1, 2, 3]")
    rejects(lambda: read_json(path), path, ValueError)


@pytest.mark.skipif(not HAS_DEV_ZERO, reason="no /dev/zero")
def test_read_json_symlink_to_dev_zero(tmp_path):
    link = tmp_path / "summary.json"
    link.symlink_to("/dev/zero")
    _assert_dev_zero_rejected(f"""
        from benchmarks.rundir import read_json
        call = lambda: read_json({str(link)!r})
    """, link)


# -- real-data tracks ---------------------------------------------------------------------------

def test_tracks_directory(tmp_path):
    d = tmp_path / "scene.txt"
    d.mkdir()
    rejects(lambda: load_tracks(d), d)


def test_tracks_nul_bytes_and_truncated_last_line(tmp_path):
    path = tmp_path / "scene.txt"
    path.write_text("10\t1\t1.0\t2.0\n20\t1\t1.5\t2.\x00\n")
    exc = rejects(lambda: load_tracks(path), path, ValueError)
    assert "line 2" in str(exc)
    path.write_text("10\t1\t1.0\t2.0\n20\t1\t1.5")  # cut mid-row
    exc = rejects(lambda: load_tracks(path), path, ValueError)
    assert "line 2" in str(exc)


def test_tracks_binary_garbage(tmp_path):
    path = tmp_path / "scene.txt"
    path.write_bytes(b"\xff\xfe" + os.urandom(2048))
    rejects(lambda: load_tracks(path), path, ValueError)


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast:RuntimeWarning")
def test_tracks_frame_beyond_int64(tmp_path):
    path = tmp_path / "scene.txt"
    path.write_text("1e300\t1\t1.0\t2.0\n2e300\t1\t1.5\t2.0\n")
    rejects(lambda: load_tracks(path), path, ValueError)


@pytest.mark.skipif(not HAS_DEV_ZERO, reason="no /dev/zero")
def test_tracks_symlink_to_dev_zero(tmp_path):
    link = tmp_path / "scene.txt"
    link.symlink_to("/dev/zero")
    _assert_dev_zero_rejected(f"""
        from policies.realdata.loaders import load_tracks
        call = lambda: load_tracks({str(link)!r})
    """, link)
