"""The level-estimation threshold: its calibration command and the shipped file's checks."""

import json

import numpy as np
import pytest

from policies.calibration import best_threshold, main
from policies.estimating import DEFAULT_ESTIMATE_WINDOW, LevelEstimatingPolicy, default_threshold


def test_best_threshold_separates_the_two_levels():
    errors = np.array([0.0, 0.001, 0.002, 0.04, 0.05])
    labels = np.array([0, 0, 0, 1, 1])
    threshold, accuracy = best_threshold(errors, labels)
    assert 0.002 < threshold < 0.04 and accuracy == 1.0
    with pytest.raises(ValueError, match="both"):
        best_threshold(errors[:3], labels[:3])


def test_calibration_command_writes_the_threshold_and_its_window(tmp_path):
    out = tmp_path / "calibration.json"
    assert main(["--episodes", "2", "--seed", "3", "--estimate-window", "50",
                 "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["estimate_window_frames"] == 50 and data["threshold_m"] > 0
    assert data["windows"]["level_0"] > 0 and data["windows"]["level_1"] > 0
    assert data["command"].endswith("--estimate-window 50")
    # The file is for 50-frame windows: read for them, refused for others.
    assert default_threshold(50, path=out) == data["threshold_m"]
    with pytest.raises(ValueError, match="50-frame windows.*--estimate-window 100"):
        default_threshold(100, path=out)


def test_shipped_threshold_is_for_the_default_window():
    assert default_threshold() > 0
    with pytest.raises(ValueError, match="estimate_window=50"):
        LevelEstimatingPolicy(estimate_window=50)
    # With its own threshold any window is fine; the Bayesian estimator does not use it.
    assert LevelEstimatingPolicy(estimate_window=50, threshold=0.01).threshold == 0.01
    assert LevelEstimatingPolicy(estimator="bayes", estimate_window=50).estimate_window == 50
    assert DEFAULT_ESTIMATE_WINDOW == LevelEstimatingPolicy().estimate_window


@pytest.mark.parametrize("window", [0, -100, 55])
def test_a_bad_estimate_window_is_named(window, capsys):
    with pytest.raises(ValueError, match="estimate_window must be a positive multiple"):
        LevelEstimatingPolicy(estimate_window=window, threshold=0.01)
    with pytest.raises(SystemExit):
        main(["--estimate-window", str(window)])
    assert "--estimate-window: estimate_window must be" in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [
    ("{", "corrupt"), ('{"threshold_m": "x"}', "corrupt"), ("[]", "corrupt"),
    ('{"threshold_m": -1}', "positive"), ('{"threshold_m": NaN}', "positive"),
])
def test_a_corrupt_calibration_file_is_named(tmp_path, text, message):
    path = tmp_path / "calibration.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        default_threshold(path=path)
