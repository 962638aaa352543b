"""Files whose values are well-formed but can only produce NaN or nothing: each loader refuses
them with a ``ValueError`` (the subclass it already raises) naming the file and the field.
The hostile file formats themselves are in test_hostile_files.py."""

from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from policies.learned import load_learned_policy, save_mlp_npz
from policies.primitives.library import LibraryFormatError, PrimitiveLibrary, synthetic_library

# -- learned-policy models ----------------------------------------------------------------------

SPEC = {"activation": "tanh",
        "observation": {"kind": "paper", "dim": 26, "clip": 10.0, "epsilon": 1e-8},
        "action": {"network_low": [-1.0] * 3, "network_high": [1.0] * 3,
                   "low": [-0.5, -0.5, -2.0], "high": [2.0, 0.5, 2.0], "repeat": 1}}


def _model(tmp_path: Path, spec: dict) -> Path:
    rng = np.random.default_rng(0)
    good = save_mlp_npz(tmp_path / "good.npz", [rng.normal(size=(8, 26)), rng.normal(size=(3, 8))],
                        [np.zeros(8), np.zeros(3)], SPEC)
    with np.load(good) as f:
        arrays = {k: f[k] for k in f.files}
    full = json.loads(str(arrays["spec"]))
    for part in ("observation", "action"):
        full[part].update(spec.get(part, {}))
    arrays["spec"] = np.array(json.dumps(full))
    path = tmp_path / "hostile.npz"
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


@pytest.mark.parametrize("spec, field", [
    ({"observation": {"epsilon": math.nan}}, "epsilon"),
    ({"observation": {"epsilon": math.inf}}, "epsilon"),
    ({"observation": {"clip": math.nan}}, "clip"),
    ({"observation": {"clip": 0.0}}, "clip"),
    ({"action": {"low": [-1e308] * 3, "high": [1e308] * 3}}, "low"),
    ({"action": {"high": [1e308] * 3}}, "high"),
    ({"action": {"network_low": [0.0] * 3, "network_high": [5e-324] * 3}}, "network"),
    ({"action": {"network_low": [-1e308] * 3, "network_high": [1e308] * 3}}, "network"),
])
def test_learned_model_with_parameters_that_give_nan_is_refused(tmp_path, spec, field):
    path = _model(tmp_path, spec)
    with pytest.raises(ValueError) as caught:
        load_learned_policy(path)
    assert path.name in str(caught.value) and field in str(caught.value), caught.value


def test_learned_model_at_its_extremes_still_loads(tmp_path):
    spec = {"observation": {"clip": None, "epsilon": 0.0},
            "action": {"network_low": [-1e6] * 3, "network_high": [1e6] * 3}}
    load_learned_policy(_model(tmp_path, spec))


# -- primitive library --------------------------------------------------------------------------

@pytest.fixture
def saved_lib(tmp_path):
    synthetic_library(n_primitives=3, n_states=4, n_dims=26, seed=0).save(tmp_path / "lib")
    return tmp_path / "lib.npz", tmp_path / "lib.json"


def _rewrite(npz: Path, js: Path, arrays: dict | None = None, **meta_changes) -> None:
    """Replace arrays and metadata, with the json's size and checksum fixed to match."""
    if arrays:
        with np.load(npz) as f:
            all_arrays = {k: f[k] for k in f.files}
        all_arrays.update(arrays)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            for name, arr in all_arrays.items():
                member = io.BytesIO()
                np.save(member, arr)
                zf.writestr(f"{name}.npy", member.getvalue())
        npz.write_bytes(buf.getvalue())
    data = npz.read_bytes()
    meta = json.loads(js.read_text())
    meta.update(meta_changes, npz_bytes=len(data), npz_sha256=hashlib.sha256(data).hexdigest())
    js.write_text(json.dumps(meta))


def _arrays(npz: Path) -> dict:
    with np.load(npz) as f:
        return {k: f[k].copy() for k in f.files}


@pytest.mark.parametrize("name, value", [("variances", 5e-324), ("variances", 1e-310),
                                         ("variances", 1e300), ("means", 1e200),
                                         ("means", -1e200)])
def test_library_array_that_makes_a_primitive_never_score_is_refused(saved_lib, name, value):
    npz, js = saved_lib
    arrays = _arrays(npz)
    arrays[name][1, 2, 5] = value
    _rewrite(npz, js, {name: arrays[name]})
    with pytest.raises(LibraryFormatError) as caught:
        PrimitiveLibrary.load(npz)
    message = str(caught.value)
    assert npz.name in message and name in message and "primitive 1" in message, message


@pytest.mark.parametrize("field, value", [("dt", 1e-300), ("dt", 1e300),
                                          ("variance_floor", 1e-320),
                                          ("variance_floor", [1e-320] * 26)])
def test_library_metadata_that_can_only_give_nothing_is_refused(saved_lib, field, value):
    npz, js = saved_lib
    _rewrite(npz, js, **{field: value})
    with pytest.raises(LibraryFormatError) as caught:
        PrimitiveLibrary.load(npz)
    assert js.name in str(caught.value) or npz.name in str(caught.value), caught.value
    assert field in str(caught.value), caught.value


def test_library_round_trips_after_the_checks(saved_lib):
    PrimitiveLibrary.load(saved_lib[0])
