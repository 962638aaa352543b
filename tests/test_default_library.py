"""The shipped primitive library, its build command, and its regeneration from a seed."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest

import policies.primitives as prim
from policies.primitives.__main__ import main as cli_main


@pytest.fixture(scope="module")
def library():
    return prim.load_default_library()


def test_default_library_loads_with_200_reference_primitives(library):
    assert library.n_primitives == 200
    assert library.n_states == 30 and library.n_dims == 26
    assert library.frame == "reference"
    assert prim.load_default_library() is library                    # cached
    gen = library.info["generator"]
    assert (gen["seed"], gen["n_recordings"], gen["n_frames"]) == (0, 100, 400)
    assert np.all(library.startprob[:, 0] == 1.0)


def test_label_mix(library):
    selves = Counter(lab["self"] for lab in library.labels)
    assert set(selves) == set(prim.LABELS)
    assert selves["swerve_left"] == selves["swerve_right"] == 28
    assert selves["straight"] == 110                                # 90 conflict + 20 no-conflict
    assert selves["slow"] + selves["pass_behind"] == 34
    pairs = Counter(tuple(sorted(lab.values())) for lab in library.labels)
    assert pairs[("straight", "straight")] == 20                    # 10 % no-conflict recordings


def _assert_same_up_to_last_bits(got, want, path="conditions"):
    """Equal, floats to within a few ulps: the generator's small dot products go through BLAS,
    whose kernels (FMA, vector width) differ in the last bit from one CPU to another."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), path
        for key in want:
            _assert_same_up_to_last_bits(got[key], want[key], f"{path}.{key}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), path
        for k, (g, w) in enumerate(zip(got, want, strict=True)):
            _assert_same_up_to_last_bits(g, w, f"{path}[{k}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-12, abs=1e-15), path
    else:
        assert got == want, path


def test_metadata_matches_the_generator(library):
    """The shipped library was built from what the generator makes today (else rebuild it)."""
    recordings = prim.generate_recordings(100, seed=0)
    for k, (lab, cond) in enumerate(zip(library.labels, library.conditions, strict=True)):
        r = recordings[k // 2]
        i = k % 2
        assert lab == {"self": r.labels[i], "other": r.labels[1 - i]}
        expected = json.loads(json.dumps(dict(r.conditions[i], frame="reference")))
        _assert_same_up_to_last_bits(cond, expected)
    # Spot-check the trained means against the demonstrations they were trained on.
    for k in (0, 101, 199):
        seq = recordings[k // 2].state_sequence(k % 2, "reference")
        assert abs(library.means[k, 0, 0] - seq[:13, 0].mean()) < 0.1


def test_import_is_light():
    """Loading the shipped library pulls in none of the heavy scientific stack (the start-up
    time itself is a target of ``recursive-crowd-bench perf --only startup``)."""
    code = ("import sys; import policies.primitives as p; p.load_default_library(); "
            "print(sorted(m for m in ('hmmlearn', 'sklearn', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


@pytest.fixture(scope="module")
def small():
    return prim.build_library(seed=3, n_recordings=1, n_jobs=1, progress=False, n_iter=5)


def test_rebuild_is_bit_for_bit_whatever_the_jobs(small, tmp_path):
    a = small
    b = prim.build_library(seed=3, n_recordings=1, n_jobs=2, progress=False, n_iter=5)
    for name in ("startprob", "transmat", "means", "variances"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert a.checksum == b.checksum and a.labels == b.labels and a.conditions == b.conditions
    assert a.n_primitives == 2
    a.save(tmp_path / "lib")
    again = prim.PrimitiveLibrary.load(tmp_path / "lib")
    assert again.checksum == a.checksum
    other = prim.build_library(seed=4, n_recordings=1, n_jobs=1, progress=False, n_iter=5)
    assert other.checksum != a.checksum


def test_cli_builds_a_library(tmp_path, capsys):
    assert cli_main(["build", "--seed", "3", "--recordings", "1", "--jobs", "1", "--quiet",
                     "--frame", "trunk", "--out", str(tmp_path / "cli")]) == 0
    lib = prim.PrimitiveLibrary.load(tmp_path / "cli")
    assert lib.n_primitives == 2 and lib.frame == "trunk"
    assert "2 primitives" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ["build", "--recordings", "0", "--out", "x"],
    ["build", "--seed", "-1", "--out", "x"],
    ["build", "--frame", "world", "--out", "x"],
    ["build", "--jobs", "two", "--out", "x"],
    ["build"],
    ["train", "--out", "x"],
    [],
])
def test_cli_bad_arguments_exit_2_with_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli_main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err


def test_cli_bad_output_path(tmp_path, capsys):
    for out in (tmp_path / "missing" / "lib", tmp_path):
        with pytest.raises(SystemExit) as exc:
            cli_main(["build", "--out", str(out)])
        assert exc.value.code == 2
        assert capsys.readouterr().err.count("\n") == 1


def test_quality_benchmark_runs(small, tmp_path, capsys):
    from benchmarks import primitive_quality

    small.save(tmp_path / "small")
    out = tmp_path / "quality.json"
    assert primitive_quality.main([
        "--library", str(tmp_path / "small"), "--test-recordings", "2", "--stride", "100",
        "--dims", "v+p", "--score-floors", "own,0.01", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert len(result["rows"]) == 2
    a = result["rows"][0]["self_recognition"]
    assert a["n_windows"] == 2 * 4 and 0.0 <= a["top1"] <= 1.0
    assert result["rows"][0]["label_recognition"]["n"] == 4
    assert "confusion" in capsys.readouterr().out
