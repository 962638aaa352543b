"""Window primitives (policies/realdata/window_primitives.py) and the field tables built from
realdata.json (benchmarks/realdata_field_tables.py)."""

from __future__ import annotations

import numpy as np
import pytest

from policies.realdata.window_primitives import WindowPrimitives, cv_frame


def _cv(observed):
    step = observed[:, -1] - observed[:, -2]
    return observed[:, -1:] + np.arange(1, 13)[None, :, None] * step[:, None]


def _windows(n, rng, swerve=0.0, heading=0.0, noise=0.01):
    """``n`` windows of a walker at 1 m per 0.4 s step along ``heading`` with someone ahead
    on its left, who steps ``swerve`` m per future step to the right (0: straight on)."""
    c, s = np.cos(heading), np.sin(heading)
    rot = np.array([[c, -s], [s, c]])
    speed = rng.uniform(0.8, 1.2, n)
    t = np.arange(20)[None, :] * speed[:, None]
    local = np.stack([t, np.zeros_like(t)], -1)
    local[:, 8:, 1] -= swerve * np.arange(1, 13)[None, :]
    local += rng.normal(0, noise, local.shape)
    partner = np.stack([10 - 0.5 * np.arange(8)[None, :].repeat(n, 0),
                        np.full((n, 8), 1.0) + rng.uniform(0, 1, (n, 1))], -1)
    world = local @ rot.T
    return world[:, :8], world[:, 8:], partner @ rot.T


def test_straight_walkers_give_constant_velocity():
    rng = np.random.default_rng(0)
    obs, fut, partners = _windows(200, rng, noise=0.0)
    model = WindowPrimitives(n_primitives=8).fit(obs, fut, partners)
    test_obs, test_fut, test_partners = _windows(20, rng, heading=1.0, noise=0.0)
    pred = model.predict(test_obs, test_partners)
    cv = _cv(test_obs)
    assert pred.shape == (20, 12, 2)
    assert np.max(np.hypot(*(pred - cv).transpose(2, 0, 1))) < 1e-9


def test_a_learned_swerve_is_turned_with_the_walker_and_mirrored_with_the_partner():
    rng = np.random.default_rng(1)
    obs, fut, partners = _windows(300, rng, swerve=0.1)
    model = WindowPrimitives(n_primitives=8).fit(obs, fut, partners)
    # a walker heading another way, partner on its left: swerves to its right
    test_obs, test_fut, test_partners = _windows(10, rng, swerve=0.1, heading=2.0)
    pred = model.predict(test_obs, test_partners)
    err = np.hypot(*(pred - test_fut).transpose(2, 0, 1)).mean()
    cv = _cv(test_obs)
    assert err < 0.5 * np.hypot(*(cv - test_fut).transpose(2, 0, 1)).mean()
    # the mirror image (partner on the right): the predicted correction is mirrored
    flip = np.array([1.0, -1.0])
    mirrored = model.predict(test_obs * flip, test_partners * flip)
    assert np.allclose(mirrored, pred * flip, atol=1e-9)
    features, _, _, mirror = cv_frame(test_obs * flip, test_partners * flip, 0.2)
    assert np.all(mirror == -1.0) and np.all(features[:, 15] >= 0)


def test_posterior_weights_sum_to_one_and_settings_are_checked():
    rng = np.random.default_rng(2)
    obs, fut, partners = _windows(100, rng, swerve=0.05)
    model = WindowPrimitives(n_primitives=4, constant_velocity_primitive=True).fit(
        obs, fut, partners)
    post = np.exp(model.log_posterior(obs[:5], partners[:5]))
    assert post.shape[1] == len(model.corrections_)
    assert np.allclose(post.sum(axis=1), 1.0)
    assert np.all(model.corrections_[-1] == 0.0)  # constant velocity competes
    with pytest.raises(ValueError):
        WindowPrimitives(mode="mean")


def test_readme_table_names_the_best_primitive_method():
    from benchmarks.realdata_field_tables import best_primitive_method, readme_table

    def cell(ade, diff=None):
        m = {"ade": ade, "fde": 2 * ade, "ade_ci95": [ade - 0.1, ade + 0.1]}
        if diff is not None:
            m.update(ade_minus_cv=diff, ade_minus_cv_ci95=[diff - 0.01, diff + 0.01])
        return m

    def subset(methods):
        return {"n_windows": 10, "n_people": 3, "methods": methods}

    methods = {"constant_velocity": cell(0.5), "constant_velocity_mean4": cell(0.6, 0.1),
               "orca": cell(0.55, 0.05), "hmm_level0_real": cell(0.9, 0.4),
               "window_primitives_cv_correction": cell(0.49, -0.01)}
    scene = {"all": subset(methods), "interacting": subset(methods)}
    report = {"scenes": {"hotel": scene, "zara1": scene,
                         "mean": {"interacting": subset(methods)}}}
    assert best_primitive_method(report) == "window_primitives_cv_correction"
    table = readme_table(report)
    assert "| method | hotel | zara1 |" in table
    assert "`window_primitives_cv_correction` | 0.49 / 0.49 | 0.49 / 0.49 |" in table
    assert "-0.010 [-0.020, +0.000]" in table
