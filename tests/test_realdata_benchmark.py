"""The real-data prediction benchmark (benchmarks/realdata.py): synthetic scene folders end to
end, the shared ETH/UCY data when present, errors, and the geometry helpers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import realdata as rd
from benchmarks import realdata_cases

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "pedestrians"
TINY = ["--max-pairs", "2", "--train-states", "5", "--train-iter", "3", "--jobs", "1"]


def write_scene(folder: Path, n_pairs: int, seed: int, steps: int = 30) -> None:
    """``n_pairs`` pairs of perfectly straight, constant-velocity walkers that cross within
    0.4-0.9 m of each other, 40 m apart from the next pair, in the Social-GAN text format."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for k in range(n_pairs):
        theta = rng.uniform(0.0, 2.0 * np.pi)
        cross = np.deg2rad(rng.uniform(70.0, 180.0))
        speeds = rng.uniform(0.9, 1.4, 2)
        meet = np.array([40.0 * k, 0.0])
        t_meet = 0.4 * rng.integers(12, 18)
        offset = rng.uniform(0.4, 0.9)
        for j, (h, v, lat) in enumerate(((theta, speeds[0], 0.0),
                                         (theta + cross, speeds[1], offset))):
            d = np.array([np.cos(h), np.sin(h)])
            n = np.array([-d[1], d[0]])
            for i in range(steps):
                p = meet + lat * n + (0.4 * i - t_meet) * v * d
                rows.append((10 * i, 2 * k + j + 1, p[0], p[1]))
    rows.sort()
    with open(folder / f"{folder.name}.txt", "w", encoding="utf-8") as fh:
        for frame, pid, x, y in rows:
            fh.write(f"{frame}\t{pid:.1f}\t{x:.6f}\t{y:.6f}\n")


@pytest.fixture(scope="module")
def tiny_library(tmp_path_factory):
    from policies.primitives import build_library

    path = tmp_path_factory.mktemp("lib") / "tiny"
    build_library(seed=0, n_recordings=2, n_jobs=1, progress=False, n_states=5,
                  n_iter=3).save(path)
    return str(path)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    root = tmp_path_factory.mktemp("pedestrians")
    for i, name in enumerate(("plaza", "mall", "train_only")):
        write_scene(root / name, 3, i)
    return root


def _finite_entries(methods):
    for method, libs in methods.items():
        for lib, entry in libs.items():
            assert np.isfinite(entry["ade"]) and np.isfinite(entry["fde"]), (method, lib)
            assert entry["ade"] >= 0 and entry["fde"] >= 0


def test_synthetic_scenes_end_to_end(scenes, tiny_library, tmp_path, capsys):
    out = tmp_path / "out"
    rc = rd.main(["--data", str(scenes), "--out", str(out), "--synthetic-library",
                  tiny_library, "--plots", "2", *TINY])
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "| constant velocity | - |" in stdout and "level 1" in stdout
    report = json.loads((out / "realdata.json").read_text())
    # train_only only ever trains; scene names the project has never seen are fine.
    assert sorted(report["scenes"]) == ["mall", "plaza"]
    for name, scene in report["scenes"].items():
        assert scene["pairs"] == 3 and scene["cases"] == 6
        assert set(scene["methods"]) == {"constant_velocity", "hmm_level0", "level1"}
        assert set(scene["methods"]["constant_velocity"]) == {"none"}
        for method in ("hmm_level0", "level1"):
            assert set(scene["methods"][method]) == {"synthetic", "realdata"}
            entry = scene["methods"][method]["realdata"]
            assert 0.0 <= entry["closer_than_cv"] <= 1.0
        _finite_entries(scene["methods"])
        # Straight walkers at constant velocity: constant velocity is exact.
        cv = scene["methods"]["constant_velocity"]["none"]
        assert cv["ade"] < 1e-4 and cv["fde"] < 1e-4
        lib = scene["realdata_library"]
        assert lib["primitives"] == 4 and not lib["cached"]
        assert name not in lib["train_scenes"] and "train_only" in lib["train_scenes"]
        assert (out / f"paths_{name}.png").stat().st_size > 0
    assert report["verdict"] and report["command"].startswith("python -m benchmarks.realdata")

    # A second run reuses the cached libraries (keyed by training scenes and seed).
    cached = sorted((out / "libraries").glob("*.npz"))
    assert len(cached) == 2
    mtimes = [p.stat().st_mtime_ns for p in cached]
    rc = rd.main(["--data", str(scenes), "--out", str(out), "--synthetic-library",
                  tiny_library, "--test-scene", "mall", "--plots", "0", *TINY])
    assert rc == 0
    again = json.loads((out / "realdata.json").read_text())
    assert list(again["scenes"]) == ["mall"]
    assert again["scenes"]["mall"]["realdata_library"]["cached"]
    assert [p.stat().st_mtime_ns for p in cached] == mtimes
    assert again["scenes"]["mall"]["methods"] == report["scenes"]["mall"]["methods"]


def test_single_scene_has_no_realdata_library(tmp_path, tiny_library, capsys):
    write_scene(tmp_path / "data" / "square", 2, 5)
    rc = rd.main(["--data", str(tmp_path / "data"), "--out", str(tmp_path / "out"),
                  "--synthetic-library", tiny_library, "--plots", "0", *TINY])
    assert rc == 0
    report = json.loads((tmp_path / "out" / "realdata.json").read_text())
    methods = report["scenes"]["square"]["methods"]
    assert set(methods["level1"]) == {"synthetic"}
    assert any("no other scene" in n for n in report["notes"])
    assert "n/a" not in capsys.readouterr().out.split("\n\n")[1]


@pytest.mark.parametrize("setup, args, message", [
    ("missing", [], "no pedestrian data directory"),
    ("empty", [], "no scene folder"),
    ("only_train", [], "no test scene"),
    ("scenes", ["--test-scene", "train_only"], "only ever trains"),
    ("scenes", ["--test-scene", "nowhere"], "no test scene 'nowhere'"),
])
def test_bad_data_dirs_exit_2(tmp_path, capsys, setup, args, message):
    data = tmp_path / "data"
    if setup != "missing":
        data.mkdir()
    if setup == "only_train":
        write_scene(data / "train_only", 1, 0)
    if setup == "scenes":
        write_scene(data / "plaza", 1, 0)
        write_scene(data / "train_only", 1, 1)
    rc = rd.main(["--data", str(data), "--out", str(tmp_path / "out"), *args])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert message in err and len(err.splitlines()) == 1


def test_constant_velocity_and_extension_on_a_straight_line():
    observed = np.array([[1.0, 2.0]]) + np.arange(8)[:, None] * np.array([[0.3, -0.4]])
    pred = realdata_cases.constant_velocity(observed)
    expected = observed[-1] + np.arange(1, 13)[:, None] * np.array([0.3, -0.4])
    np.testing.assert_allclose(pred, expected)
    # A 100 Hz path of 200 frames at 1 m/s, continued at its final velocity to 4.8 s.
    velocity = np.array([0.6, 0.8])
    path = np.arange(1, 201)[:, None] * 0.01 * velocity
    sampled = realdata_cases.extend_and_sample(path, np.array([5.0, 5.0]))
    np.testing.assert_allclose(sampled, 5.0 + np.arange(1, 13)[:, None] * 0.4 * velocity,
                               atol=1e-9)


def test_observed_views_of_straight_walkers():
    t = np.arange(8) * 0.4
    partner = np.stack([1.2 * t, np.zeros(8)], axis=1)
    observer = np.stack([np.full(8, 5.0), -4.0 + 1.0 * t], axis=1)
    p, o = realdata_cases.observed_views(np.stack([partner, observer]), window=100)
    assert len(p.window) == 100 and np.array_equal(p.window.steps, o.window.steps)
    np.testing.assert_allclose(p.window.trunk_velocities[:, 0], 1.2, atol=1e-6)
    np.testing.assert_allclose(p.window.trunk_velocities[:, 1:], 0.0, atol=1e-6)
    np.testing.assert_allclose(p.window.positions[-1], partner[-1], atol=1e-6)
    np.testing.assert_allclose(p.goal - p.anchor, [10.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(o.window.headings, np.pi / 2, atol=1e-6)


@pytest.mark.skipif(not SHARED.is_dir(), reason=f"the shared ETH/UCY data are not at {SHARED}")
def test_shared_data_one_scene(tmp_path, tiny_library, capsys):
    out = tmp_path / "out"
    rc = rd.main(["--data", str(SHARED), "--out", str(out), "--test-scene", "zara1",
                  "--max-test-pairs", "5", "--no-realdata-library", "--synthetic-library",
                  tiny_library, "--plots", "1"])
    assert rc == 0
    report = json.loads((out / "realdata.json").read_text())
    scene = report["scenes"]["zara1"]
    assert scene["pairs"] == 5 and scene["cases"] > 0
    _finite_entries(scene["methods"])
    assert 0.0 < scene["methods"]["constant_velocity"]["none"]["ade"] < 3.0
    assert any("eth_original" in n for n in report["notes"])
    assert (out / "paths_zara1.png").exists()
    assert "zara1" in capsys.readouterr().out


def test_malformed_track_file_exit_2(tmp_path, capsys):
    write_scene(tmp_path / "data" / "plaza", 1, 0)
    (tmp_path / "data" / "mall").mkdir()
    (tmp_path / "data" / "mall" / "mall.txt").write_text("0\t1.0\t0.0\n")
    rc = rd.main(["--data", str(tmp_path / "data"), "--out", str(tmp_path / "out"),
                  "--test-scene", "mall"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "mall.txt, line 1" in err and len(err.splitlines()) == 1
