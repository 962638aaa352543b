"""The field's protocol on real people (benchmarks/realdata_windows.py, realdata_field.py):
window extraction, subsets on constructed tracks, baselines, the bootstrap, the JSON schema,
and the published constant-velocity figures on the shared ETH/UCY data when present."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import realdata as rd
from benchmarks import realdata_windows as rw
from benchmarks.realdata_crowd import CROWD_METHODS
from benchmarks.realdata_hmm import method_names
from policies.realdata import load_tracks

HMM_METHODS = tuple(method_names("synthetic")) + ("window_primitives_cv_correction",)
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "pedestrians"


def write_tracks(path: Path, tracks: dict[int, tuple[int, np.ndarray]]) -> Path:
    """Write ``{id: (first step, positions (T, 2))}`` in the Social-GAN format, 10 frames a
    step."""
    rows = []
    for pid, (first, pos) in tracks.items():
        rows += [(10 * (first + i), pid, x, y) for i, (x, y) in enumerate(pos)]
    rows.sort()
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        for frame, pid, x, y in rows:
            fh.write(f"{frame}\t{pid:.1f}\t{x:.6f}\t{y:.6f}\n")
    return path


def straight(start, velocity, steps, dt=0.4):
    return np.asarray(start, float) + np.arange(steps)[:, None] * dt * np.asarray(velocity, float)


def test_every_window_once_and_only_full_ones(tmp_path):
    # 25, 20 and 19 steps: 6, 1 and 0 windows of 20 steps at stride 1.
    path = write_tracks(tmp_path / "s" / "s.txt", {
        1: (0, straight([0, 0], [1, 0], 25)),
        2: (3, straight([0, 50], [1, 0], 20)),
        3: (0, straight([0, 100], [1, 0], 19))})
    windows = rw.extract_windows(load_tracks(path, dt=0.4))
    assert len(windows) == 7
    assert sorted(np.unique(windows.people, return_counts=True)[1].tolist()) == [1, 6]
    keys = set(zip(windows.people.tolist(), windows.frames.tolist(), strict=True))
    assert len(keys) == len(windows)
    assert windows.positions.shape == (7, 20, 2)


def test_constant_velocity_on_a_straight_walker_is_exact(tmp_path):
    path = write_tracks(tmp_path / "s" / "s.txt", {1: (0, straight([2, 3], [1.2, -0.5], 30))})
    windows = rw.extract_windows(load_tracks(path, dt=0.4))
    preds = rw.baseline_predictions(windows.positions[:, :rw.N_OBS])
    for method, pred in preds.items():
        ade, fde = rw.displacement_errors(pred, windows.positions[:, rw.N_OBS:])
        assert np.max(ade) < 1e-5 and np.max(fde) < 1e-5, method


def test_linear_fit_and_mean_velocity_differ_from_the_last_step():
    # The walker turns at the last observed step: CV (last step) follows the turn, the mean of
    # four steps and the least-squares line do not.
    obs = np.zeros((1, 8, 2))
    obs[0, :, 0] = np.arange(8.0)
    obs[0, 7] = [6.0, 1.0]
    cv = rw.constant_velocity(obs)
    assert np.allclose(cv[0, 0], [6.0, 2.0])
    mean4 = obs[0, 7] + (obs[0, 7] - obs[0, 3]) / 4
    assert np.allclose(rw.constant_velocity(obs, k=4)[0, 0], mean4)
    line = rw.linear_fit(obs)
    slope_y = np.polyfit(np.arange(8.0), obs[0, :, 1], 1)
    assert np.allclose(line[0, :, 1], np.polyval(slope_y, np.arange(8.0, 20.0)))


def test_moving_subset_is_decided_by_observed_speed(tmp_path):
    path = write_tracks(tmp_path / "s" / "s.txt", {
        1: (0, straight([0, 0], [0.2, 0], 20)),      # slow: not moving
        2: (0, straight([0, 100], [1.0, 0], 20))})   # walking
    windows = rw.extract_windows(load_tracks(path, dt=0.4))
    moving = dict(zip(windows.people.tolist(), windows.moving.tolist(), strict=True))
    assert moving == {1: False, 2: True}
    # At a longer step the same positions are slower.
    slow = rw.extract_windows(load_tracks(path, dt=4.0))
    assert not slow.moving.any()


def test_interacting_from_the_observation_only_and_groups_excluded(tmp_path):
    dt = 0.4
    # 1 and 2 head at each other (1 m/s each, 8 m apart when the observation ends): their CV
    # predictions meet within 4.8 s. 3 and 4 walk side by side 1 m apart, far from everyone:
    # a group. 5 walks alone, and 6 crosses far ahead of the horizon.
    head_on_a = straight([-4 - 7 * 0.4, 0], [1, 0], 20)
    head_on_b = straight([4 + 7 * 0.4, 0.3], [-1, 0], 20)
    group_a = straight([0, 100], [1, 0], 20)
    group_b = straight([0, 101], [1, 0], 20)
    alone = straight([0, 200], [1, 0], 20)
    far = straight([30, 190], [0, 1], 20)
    path = write_tracks(tmp_path / "s" / "s.txt", {
        1: (0, head_on_a), 2: (0, head_on_b), 3: (0, group_a), 4: (0, group_b),
        5: (0, alone), 6: (0, far)})
    windows = rw.extract_windows(load_tracks(path, dt=dt))
    interacting = dict(zip(windows.people.tolist(), windows.interacting.tolist(), strict=True))
    assert interacting == {1: True, 2: True, 3: False, 4: False, 5: False, 6: False}
    # A future swerve that avoids the meeting does not change the label.
    swerved = head_on_b.copy()
    swerved[8:, 1] += np.linspace(1, 5, 12)
    path = write_tracks(tmp_path / "t" / "t.txt", {1: (0, head_on_a), 2: (0, swerved)})
    windows = rw.extract_windows(load_tracks(path, dt=dt))
    assert windows.interacting.all()


def test_group_needs_the_whole_observation_close_and_alike():
    dt = 0.4
    a = straight([0, 0], [1, 0], 8)
    assert rw.is_group(a, straight([0, 1], [1, 0], 8), dt)
    assert not rw.is_group(a, straight([0, 1], [-1, 0], 8), dt)      # passing, not together
    assert not rw.is_group(a, straight([0, 3], [1, 0], 8), dt)       # too far apart
    partly = straight([0, 1], [1, 0], 8)
    partly[0] = np.nan
    assert not rw.is_group(a, partly, dt)


def test_cluster_bootstrap_resamples_people_not_windows():
    # One person with many identical windows and one with a single window: resampling people
    # gives the two people's means as the extremes; resampling windows would stay near 0.
    values = np.r_[np.zeros(99), 10.0]
    people = np.r_[np.zeros(99, int), 1]
    lo, hi = rw.cluster_bootstrap(values, people, seed=0)
    assert lo == pytest.approx(0.0) and hi > 1.0
    lo, hi = rw.cluster_bootstrap(np.full(5, 2.0), np.arange(5), seed=0)
    assert lo == pytest.approx(2.0) and hi == pytest.approx(2.0)


def test_field_report_schema(tmp_path, capsys):
    root = tmp_path / "pedestrians"
    rng = np.random.default_rng(0)
    for name in ("plaza", "mall", "train_only"):
        tracks = {}
        for k in range(6):
            v = rng.uniform(0.5, 1.5) * np.array([np.cos(k), np.sin(k)])
            tracks[k + 1] = (int(rng.integers(0, 5)), straight(rng.uniform(-3, 3, 2), v, 24)
                             + rng.normal(0, 0.02, (24, 2)))
        write_tracks(root / name / f"{name}.txt", tracks)
    out = tmp_path / "out"
    assert rd.main(["--protocol", "field", "--data", str(root), "--out", str(out),
                    "--no-realdata-library", "--jobs", "1"]) == 0
    report = json.loads((out / "realdata.json").read_text())
    assert set(report) >= {"protocol", "scenes"}
    assert set(report["scenes"]) == {"plaza", "mall", "mean"}
    assert report["scenes"]["mean"]["scenes"] == ["mall", "plaza"]
    for scene in ("plaza", "mall"):
        cells = report["scenes"][scene]
        assert set(cells) == {"all", "moving", "interacting", "encounters"}
        assert cells["all"]["n_windows"] == 6 * 5
        assert cells["all"]["n_people"] == 6
        for subset, cell in cells.items():
            assert isinstance(cell["n_windows"], int) and isinstance(cell["n_people"], int)
            assert cell["n_windows"] <= cells["all"]["n_windows"]
            assert set(cell["methods"]) == set(rw.BASELINES + CROWD_METHODS + HMM_METHODS), \
                subset
            for method, m in cell["methods"].items():
                if not cell["n_windows"]:
                    continue
                assert set(m) >= {"ade", "fde", "ade_ci95"}
                assert m["ade_ci95"][0] <= m["ade"] <= m["ade_ci95"][1]
                if method != "constant_velocity":
                    lo, hi = m["ade_minus_cv_ci95"]
                    assert lo <= m["ade_minus_cv"] <= hi
                    cv = cell["methods"]["constant_velocity"]["ade"]
                    assert m["ade_minus_cv"] == pytest.approx(m["ade"] - cv, abs=2e-4)
    assert "constant_velocity" in capsys.readouterr().out


@pytest.mark.skipif(not SHARED.is_dir(), reason=f"the shared ETH/UCY data are not at {SHARED}")
def test_constant_velocity_matches_the_published_figures():
    from benchmarks.realdata_field import field_report

    report = field_report(SHARED, ["hotel", "zara1"], encounters=False)
    # Schoeller et al., RA-L 2020, constant velocity on the full scenes.
    for scene, published in (("hotel", 0.32), ("zara1", 0.43)):
        ade = report["scenes"][scene]["all"]["methods"]["constant_velocity"]["ade"]
        assert abs(ade - published) <= 0.03, (scene, ade)


def test_crowd_models_keep_a_lone_walker_straight_and_swerve_for_a_head_on_one():
    from benchmarks.realdata_crowd import simulate

    observed = straight([0, 0], [1.0, 0], 8)
    no_one = np.zeros((0, 2, 2))
    expected = observed[-1] + np.arange(1, 13)[:, None] * (observed[-1] - observed[-2])
    for method in CROWD_METHODS:
        assert np.allclose(simulate(method, observed, no_one, 0.4, 12), expected), method
    # Someone 4 m ahead walking straight at the person, 0.1 m off the line.
    ahead = np.array([[[observed[-1, 0] + 4.4, 0.1], [observed[-1, 0] + 4.0, 0.1]]])
    for method in CROWD_METHODS:
        path = simulate(method, observed, ahead, 0.4, 12)
        assert np.abs(path[:, 1]).max() > 0.1, method
    with pytest.raises(ValueError, match="unknown crowd method"):
        simulate("magic", observed, ahead, 0.4, 12)


def test_primitive_variants_reduce_to_constant_velocity_on_a_straight_synthesis():
    from benchmarks.realdata_primitives import cv_correction, extend_at

    dt = 0.01
    observed = straight([0, 0], [1.0, 0.5], 8)
    cv = rw.constant_velocity(observed[None])[0]
    # A synthesis at another speed and heading, but straight: no correction to add.
    last = np.array([3.0, -2.0])
    path = last + np.arange(1, 201)[:, None] * dt * np.array([0.2, -0.7])
    assert np.allclose(cv_correction(path, last, observed, dt), cv)
    # A sideways swerve of the synthesis turns into one across the observed direction.
    bent = path + np.c_[np.zeros(200), np.linspace(0, 0.3, 200)] @ np.array([[0, 0], [0, 1]])
    delta = cv_correction(bent, last, observed, dt) - cv
    assert np.abs(delta).max() > 0.01
    # Past its end the path continues at the velocity given.
    tail = extend_at(path - last, observed[-1], np.array([1.0, 0.5]))
    assert np.allclose(tail[-1], observed[-1] + (path[-1] - last) + 2.8 * np.array([1.0, 0.5]))


@pytest.mark.skipif(not SHARED.is_dir(), reason=f"the shared ETH/UCY data are not at {SHARED}")
@pytest.mark.parametrize("dt", [0.4, 0.4 * 10 / 6])
def test_fast_hmm_path_predicts_what_the_slow_one_does(dt):
    # The field protocol's HMM predictions skip the gait model, recognise without the forward
    # of every primitive and cache the synthesis: on real windows, interacting or not, at
    # both eth steps, every predicted position must be the slow path's.
    from benchmarks.realdata_hmm import FieldHmm
    from policies.primitives import load_default_library

    windows = rw.extract_windows(load_tracks(SHARED / "zara1" / "crowds_zara01.txt", dt=dt))
    pick = np.r_[np.flatnonzero(windows.interacting)[:5], np.flatnonzero(~windows.interacting)[:3]]
    args = (windows.positions[pick], windows.interacting[pick], windows.partners[pick], dt)
    library = load_default_library()
    fast = FieldHmm(library).predict(*args)
    slow = FieldHmm(library, fast=False).predict(*args)
    assert set(fast) == {"hmm_level0", "hmm_level1"}
    for level in fast:
        assert np.all(np.isfinite(fast[level]))
        assert np.array_equal(fast[level], slow[level]), level
    # level 1 responds where the interaction test fires and is level 0 elsewhere
    n = 5
    assert np.array_equal(fast["hmm_level1"][n:], fast["hmm_level0"][n:])
    assert not np.array_equal(fast["hmm_level1"][:n], fast["hmm_level0"][:n])


def test_interaction_partner_is_the_closest_constant_velocity_approach():
    observed = straight([0, 0], [1.0, 0], 8)
    # two others on a collision course, the second closer; one far away
    far = straight([0, 50], [1.0, 0], 8)
    near = straight([12, 1.0], [-1.0, 0], 8)
    nearer = straight([12, 0.2], [-1.0, 0], 8)
    others = np.stack([far, near, nearer], axis=1)
    assert rw.interaction_partner(observed, others, 0.4) == 2
    assert rw.interaction_partner(observed, others[:, :1], 0.4) is None
    assert rw.is_interacting(observed, others, 0.4)
