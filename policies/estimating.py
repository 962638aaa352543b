"""Estimating the target's level and acting one above it (paper 5.3, docs/method.md, section 7).

Two estimators, chosen by the constructor's ``estimator`` argument:

- ``"threshold"`` (the paper's eq. 3): predict the target's path as level 0, observe its actual
  path over the following ``estimate_window`` frames, and compare the mean distance between
  the two with a threshold: below, level 0; above, level 1. The default threshold is
  calibrated on seeded encounters by ``python -m policies.calibration``.
- ``"bayes"`` (ours): a posterior over levels 0 ... ``max_level``, updated at every decision by
  the likelihood of the observed path under each level's prediction made ``estimate_window``
  frames earlier (isotropic Gaussian errors of ``path_noise`` m per point), with a small
  probability ``switch_probability`` per update that the target changed level.

Before the target has been observed for a whole window, its level is taken as 0 (it has given
no sign of responding), so the agent first acts at level 1.

With ``remember_responses`` (the default), a walker once estimated at level 1 or above is not
taken for level 0 again: a level-0 walker never responds, and an estimating walker that has
responded acts at its estimate plus one from then on, so a straight path seen afterwards says
that it has finished or does not need a maneuver, not that it stopped reasoning. The paper's
estimator is memoryless (``remember_responses=False``).
"""

from __future__ import annotations

import json
from importlib import resources

import numpy as np

from .levels import MAX_LEVEL
from .observing import SequentialEstimation
from .prediction import straight_lines
from .recursive import SELF, RecursiveLevelPolicy
from .sequential import RESPONSE_DELAY, DeviationTest

ESTIMATORS = ("threshold", "bayes")


DEFAULT_ESTIMATE_WINDOW = 100  # frames: 1.0 s, the paper's observation window


def default_threshold(estimate_window: int = DEFAULT_ESTIMATE_WINDOW, path=None) -> float:
    """The calibrated threshold (m) shipped in ``policies/data/calibration.json`` (or ``path``).

    A threshold holds for the window length it was calibrated with (the mean distance from a
    straight line grows with the window); asking for another one is an error that says how to
    calibrate for it.
    """
    if path is None:
        path = resources.files("policies").joinpath("data/calibration.json")
    try:
        data = json.loads(path.read_text())
        value = float(data["threshold_m"])
        calibrated_window = int(data.get("estimate_window_frames", DEFAULT_ESTIMATE_WINDOW))
    except FileNotFoundError:
        return 0.05
    except (KeyError, ValueError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: corrupt calibration file ({exc})") from None
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{path}: threshold_m must be a positive number, got {value!r}")
    if calibrated_window != estimate_window:
        raise ValueError(
            f"{path} holds a threshold for {calibrated_window}-frame windows, not "
            f"estimate_window={estimate_window}: pass threshold= (run python -m "
            f"policies.calibration --estimate-window {estimate_window} --out FILE and use its "
            "threshold_m)")
    return value


class LevelEstimatingPolicy(SequentialEstimation, RecursiveLevelPolicy):
    """Estimates its target's recursive level and responds at the estimate plus one.

    Args:
        estimator: ``"threshold"`` (the paper's) or ``"bayes"``.
        threshold: error threshold of the paper's estimator, m (default: the shipped one,
            calibrated for the default window; another window needs its own).
        estimate_window: frames of observed path compared with the prediction (100 = 1.0 s,
            the paper's observation window); a multiple of ``decision_period``.
        max_level: highest level the Bayesian estimator considers.
        path_noise: standard deviation of a predicted position, m (Bayesian estimator).
        switch_probability: per-update probability that the target changed level (Bayesian).
        remember_responses: a walker once estimated at level >= 1 is never estimated at
            level 0 again (False: each window is judged on its own, as in the paper).
        sequential: estimate from a sequential test started at first sight
            (:class:`policies.sequential.DeviationTest`), ready as soon as the evidence is,
            instead of after fixed windows. The Bayesian estimator then updates its posterior
            at every decision; once the test has a verdict it publishes the posterior's most
            probable level if that is 0 or has ``stop_probability``, and at the test's alarm
            at once the most probable level above 0.
        watch: before it has an estimate of its target, walk on (at level 0) for as long as
            a response started one decision later would still clear the target (the
            deadline), instead of acting at once on an assumed level 0.
        sensor_noise, sensor_heading_noise: standard deviations (m, rad) of the perception
            noise the sequential test allows for (the environment's ``observation_noise``).
        response_delay: s after first sight by which the sequential test expects a responding
            walker to have started its response; level 0 is accepted a little after it
            (:meth:`policies.sequential.DeviationTest.acceptance_time`).
        stop_probability: posterior probability of the most probable level at which the
            sequential Bayesian estimator publishes its estimate.
        committed_prediction: the Bayesian estimator predicts a target at level >= 1 as
            committed to the response it chose when it decided (the prediction made at the
            onset of its deviation, or at first sight), not as a fresh response from each
            moment of prediction.
        **kwargs: as :class:`RecursiveLevelPolicy` (the ``level`` is estimated, not given).
    """

    def __init__(self, estimator: str = "threshold", threshold: float | None = None,
                 estimate_window: int = DEFAULT_ESTIMATE_WINDOW, max_level: int = 2,
                 path_noise: float = 0.1, switch_probability: float = 0.05,
                 remember_responses: bool = True, sequential: bool = False,
                 watch: bool = False, sensor_noise: float = 0.0,
                 sensor_heading_noise: float = 0.0, stop_probability: float = 0.9,
                 committed_prediction: bool = False, response_delay: float = RESPONSE_DELAY,
                 **kwargs):
        if estimator not in ESTIMATORS:
            raise ValueError(f"unknown estimator {estimator!r}; expected one of {ESTIMATORS}")
        if "level" in kwargs:
            raise ValueError("an estimating policy chooses its level; do not pass level=")
        self.estimator = estimator
        self.estimate_window = int(estimate_window)
        if threshold is not None:
            self.threshold = float(threshold)
        elif estimator == "threshold":
            self.threshold = default_threshold(self.estimate_window)
        else:  # the Bayesian estimator does not use it: the shipped value, for reference
            self.threshold = default_threshold()
        if not self.threshold > 0:
            raise ValueError(f"threshold must be > 0 m, got {threshold!r}")
        self.max_level = int(max_level)
        if not 1 <= self.max_level <= MAX_LEVEL - 1:  # it acts one level above its estimate
            raise ValueError(f"max_level must be in 1..{MAX_LEVEL - 1}, got {max_level!r}")
        self.path_noise = float(path_noise)
        self.switch_probability = float(switch_probability)
        self.remember_responses = bool(remember_responses)
        self.sequential, self.watch = bool(sequential), bool(watch)
        self.sensor_noise = (float(sensor_noise), float(sensor_heading_noise))
        if not all(np.isfinite(v) and v >= 0 for v in self.sensor_noise):
            raise ValueError(f"sensor noise must be finite and >= 0, got {self.sensor_noise}")
        self.stop_probability = float(stop_probability)
        if not 0.5 <= self.stop_probability < 1:
            raise ValueError(f"stop_probability must be in [0.5, 1), got {stop_probability!r}")
        self.committed_prediction = bool(committed_prediction)
        self.response_delay = float(response_delay)
        if not 0 <= self.response_delay < np.inf:
            raise ValueError(f"response_delay must be a finite number >= 0 s, got "
                             f"{response_delay!r}")
        super().__init__(level=1, **kwargs)
        if self.estimate_window <= 0 or self.estimate_window % self.decision_period:
            raise ValueError(f"estimate_window must be a positive multiple of decision_period "
                             f"({self.decision_period} frames), got {estimate_window!r}")
        self.name = "estimating" if estimator == "threshold" else "estimating:bayes"

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self.acting_level = 0
        self._predictions: dict[str, dict[int, list[np.ndarray]]] = {}
        self._posterior: dict[str, np.ndarray] = {}
        self._estimates: dict[str, tuple[int, list[int] | None]] = {}
        self._responded: set[str] = set()  # walkers once estimated at level >= 1
        # (step, target, mean distance between the level-0 prediction and the observed path, m)
        # for every scored window: what the calibration of the threshold reads.
        self.errors: list[tuple[int, str, float]] = []
        self._tests: dict[str, DeviationTest] = {}
        self._estimated_at: dict[str, int] = {}  # the step of each walker's first estimate
        # per walker: {decision step: [path at level 1, ..., max_level] from that step}
        self._level_paths: dict[str, dict[int, list[np.ndarray]]] = {}

    def act(self, observation, info):
        if self.explanation is None:
            self.explanation = {"level": 0, "target": None, "estimated_level": None}
        return super().act(observation, info)

    # The level-0 walker this agent is before its first response walks to its goal too, so
    # only the bookkeeping of predictions happens at every decision.
    def decide(self, info, step) -> None:
        if self.sequential:
            self._update_tests(info, step)
        else:
            self._update_estimates(info, step)
        super().decide(info, step)

    def level_for(self, target, info) -> int:
        estimate, _ = self._estimates.get(target, (0, None))
        return min(estimate + 1, MAX_LEVEL)

    @property
    def estimates(self) -> dict[str, int]:
        """The latest estimate of every walker's level that a scored window supports."""
        return {name: level for name, (level, _) in self._estimates.items()}

    @property
    def posteriors(self) -> dict[str, list[float]]:
        """The Bayesian estimator's current posterior over levels 0..max_level, per walker."""
        return {name: post.tolist() for name, post in self._posterior.items()}

    def _estimate_fields(self, target):
        # Before a whole window of the target has been observed there is no estimate, only the
        # assumption that it walks at level 0: published as such, and not scored as an estimate.
        if target not in self._estimates:
            return {"estimated_level": None, "assumed_level": 0, "estimate_window": None}
        estimate, window = self._estimates[target]
        fields = {"estimated_level": estimate, "estimate_window": window}
        if self.estimator == "bayes" and target in self._posterior:
            fields["level_posterior"] = np.round(self._posterior[target], 4).tolist()
        return fields

    def _update_estimates(self, info, step) -> None:
        window = self.estimate_window
        names = list(info.get("neighbours", {}))
        tracks = [self.memory.tracks[name] for name in names]
        scored = []  # (name, predictions made a window ago, the path observed since)
        for name, track in zip(names, tracks, strict=True):
            stored = self._predictions.setdefault(name, {})
            past = stored.pop(step - window, None)
            if past is not None and track.count >= window + 1 and \
                    track.steps[track.count - window - 1] == step - window:
                scored.append((name, past, track.positions[track.count - window:track.count]))
        if scored:
            # one array operation for every walker in range (the numbers of one per walker)
            gaps = np.stack([past[0] for _, past, _ in scored]) - \
                np.stack([actual for _, _, actual in scored])
            errors = np.hypot(gaps[..., 0], gaps[..., 1]).mean(axis=-1).tolist()
            for (name, past, actual), error in zip(scored, errors, strict=True):
                self._score(name, past, actual, step, error)
        if names:
            level0 = straight_lines(np.array([t.positions[t.count - 1] for t in tracks]),
                                    np.array([t.velocities[t.count - 1] for t in tracks]),
                                    window)
            for name, cv in zip(names, level0, strict=True):
                stored = self._predictions[name]
                stored[step] = self._predict_levels(name, cv)
                for old in [s for s in stored if s <= step - window]:
                    del stored[old]
        for name in [n for n in self._predictions if n not in names]:
            del self._predictions[name]

    def _predict_levels(self, name, cv) -> list[np.ndarray]:
        """The paths predicted for ``name`` over the next window, at level 0 (``cv``, straight
        on) and, for the Bayesian estimator's target, at every level up to ``max_level``."""
        if self.estimator == "threshold" or name != self.target:
            return [cv]
        paths = [cv]
        for level in range(1, self.max_level + 1):
            path, _, _ = self.reasoner.predict(self.view(name), self.view(SELF), level)
            paths.append(path[:self.estimate_window])
        return paths

    def _score(self, name, past, actual, step, error: float) -> None:
        """Update the estimate of ``name`` from the paths predicted a window ago (``past``),
        the path observed since (``actual``) and the mean distance of the level-0 one to it
        (``error``, m)."""
        window = [step - self.estimate_window, step]
        self.errors.append((step, name, error))
        remembered = self.remember_responses and name in self._responded
        if self.estimator == "threshold" or len(past) == 1:
            if self.estimator == "threshold":
                estimate = 0 if error < self.threshold and not remembered else 1
                self._set_estimate(name, estimate, window)
            return
        errors = np.array([np.sum((p - actual) ** 2) for p in past])
        # Points along one path are strongly correlated; count the window as a few
        # independent observations rather than one per frame.
        loglik = -errors / (2 * self.path_noise ** 2) / (self.estimate_window / 5)
        prior = self._posterior.get(name)
        n = len(past)
        if prior is None:
            prior = np.full(n, 1.0 / n)
        prior = (1 - self.switch_probability) * prior + self.switch_probability / n
        if remembered:
            prior[0] = 0.0
        with np.errstate(divide="ignore"):  # log 0 = -inf: level 0 ruled out
            post = np.log(prior) + loglik
        post = np.exp(post - post.max())
        post /= post.sum()
        self._posterior[name] = post
        self._set_estimate(name, int(np.argmax(post)), window)

    def _set_estimate(self, name, estimate: int, window: list[int]) -> None:
        self._estimates[name] = (estimate, window)
        self._estimated_at.setdefault(name, self.memory.step)
        if estimate >= 1:
            self._responded.add(name)
