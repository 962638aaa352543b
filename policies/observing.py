"""Watching before acting: the sequential estimation of :class:`policies.estimating.
LevelEstimatingPolicy` (``sequential``, ``watch``, ``committed_prediction``; docs/method.md,
section 7).

A watching walker feeds every walker in sight to a :class:`policies.sequential.DeviationTest`
from first sight, walks on until it has an estimate of its target (and its reaction time has
passed) or its deadline comes, and with ``committed_prediction`` predicts a target seen to have
begun a response as committed to the response it chose then.
"""

from __future__ import annotations

import numpy as np

from recursive_crowd_env.constants import DT

from .history import SELF, Window
from .reasoner import View
from .sequential import DeviationTest, committed_path

DEADLINE_NOISE_MARGIN = 3.0
"""Perception-noise standard deviations added to the contact distance a watching walker's
delayed response must keep."""


class SequentialEstimation:
    """The sequential half of the estimating policy; it holds the estimator's options and
    bookkeeping (``_tests``, ``_estimates``, ``_posterior``, ...) and the reference policy's
    ``memory``, ``reasoner``, ``clock`` and views."""

    def deadline_clearance(self) -> float:
        # A path predicted from noisy perception may be off by a few noise levels.
        return super().deadline_clearance() + DEADLINE_NOISE_MARGIN * self.sensor_noise[0]

    def _watches(self, target) -> bool:
        # A watching walker acts on an estimate once its reaction time has passed.
        if not self.watch:
            return False
        since = self._estimated_at.get(target)
        return since is None or self.memory.step < since + self.clock.reaction_steps

    def _update_tests(self, info, step) -> None:
        """Feed every walker in sight to its sequential test; publish what the tests (and,
        for the Bayesian estimator's target, the posterior) have decided."""
        names = list(info.get("neighbours", {}))
        for name in [n for n in self._tests if n not in names]:
            del self._tests[name]
            self._level_paths.pop(name, None)
        for name in names:
            test = self._tests.get(name)
            if test is None:
                test = self._tests[name] = DeviationTest(
                    *self.sensor_noise, self.decision_period, self.response_delay)
            before = test.last_step
            test.update(self.memory.tracks[name])
            verdict = test.verdict
            if self.estimator == "bayes" and name == self.target:
                self._update_posterior(name, test, before, step)
                post = self._posterior.get(name)
                if verdict == 1 and post is not None:
                    # The test says a response has begun; the posterior says at which level,
                    # and a level above 1 needs stop_probability.
                    best = 1 + int(np.argmax(post[1:]))
                    if best > 1 and post[best] < self.stop_probability:
                        best = 1
                    self._set_estimate(name, best, test.window())
                continue
            if verdict is None:
                continue
            if verdict == 0 and self.remember_responses and name in self._responded:
                verdict = 1
            if self._estimates.get(name, (None, None))[0] != verdict or verdict == 1:
                self._set_estimate(name, verdict, test.window())

    def _update_posterior(self, name, test, before: int, step: int) -> None:
        """One Bayesian update from the frames of ``name`` perceived since step ``before``,
        against the level-0 line and each level's predicted path."""
        if test.reference is None:
            return
        paths = self._level_paths.setdefault(name, {})
        paths[step] = [self.reasoner.predict(self.view(name), self.view(SELF), level)[0]
                       for level in range(1, self.max_level + 1)]
        for old in [s for s in paths if s < step - 4 * self.horizon]:
            del paths[old]
        track = self.memory.tracks[name]
        k = track.count
        idx = np.flatnonzero(track.steps[:k] > max(before, int(test.reference[2])))
        if not idx.size:
            return
        steps, observed = track.steps[idx], track.positions[idx]
        # the level-0 prediction and, per level, the prediction made at the onset of the
        # target's deviation (committed) or at this decision's predecessor (fresh)
        if self.committed_prediction:
            made = max([s for s in paths if s <= test.onset], default=min(paths))
        else:
            made = max([s for s in paths if s < step], default=step)
        start, shift = made, np.zeros(2)
        if self.committed_prediction and test.onset > made:
            # the plan chosen then, begun where and when the target began to deviate
            at = track.steps[:k]
            shift = track.positions[np.searchsorted(at, test.onset)] - \
                track.positions[np.searchsorted(at, made)]
            start = test.onset
        predicted = [test.predicted(steps)] + [
            committed_path(path + shift, start, steps, self.commitment) for path in paths[made]]
        scale = test.scale((float(steps.mean()) - test.reference[2]) * DT, idx.size)
        sd2 = scale ** 2 + self.path_noise ** 2
        if self.committed_prediction:
            # How far aside the target steps tells its level; to which side, and how fast
            # it walks on (the plans' speeds are the demonstrations'), do not.
            v = test.reference[1]
            normal = np.array([-v[1], v[0]]) / max(float(np.hypot(*v)), 1e-9)
            base = test.predicted(steps)
            aside = np.abs((observed - base) @ normal)
            gaps = np.array([np.mean(aside - np.abs((p - base) @ normal)) ** 2
                             for p in predicted])
        else:
            gaps = np.array([np.sum((p - observed).mean(axis=0) ** 2) for p in predicted])
        loglik = -gaps / (2 * sd2)
        n = len(predicted)
        prior = self._posterior.get(name, np.full(n, 1.0 / n))
        prior = (1 - self.switch_probability) * prior + self.switch_probability / n
        # The test's alarm settles level 0 against the rest; the posterior tells those apart.
        if test.alarm_step is not None or (self.remember_responses and name in self._responded):
            prior[0] = 0.0
        with np.errstate(divide="ignore"):
            post = np.log(prior) + loglik
        post = np.exp(post - post.max())
        post /= post.sum()
        self._posterior[name] = post
        best = int(np.argmax(post))
        if test.verdict is not None and (post[best] >= self.stop_probability or best == 0):
            self._set_estimate(name, best, test.window())

    def _known_partner(self, target, level):
        """With ``committed_prediction``, a target whose response the sequential test has
        seen start is predicted as committed to it: the level-``level - 1`` response it would
        have chosen at the onset, followed from there."""
        test = self._tests.get(target)
        if not (self.committed_prediction and level >= 2 and test is not None
                and test.alarm_step is not None and test.onset is not None):
            return None
        onset, now = int(test.onset), self.memory.step
        if any(self.memory.tracks[n].steps[0] > onset for n in (target, SELF)):
            return None  # the onset is older than the frames remembered
        path, _, primitive = self.reasoner.predict(self._view_at(target, onset),
                                                   self._view_at(SELF, onset), level - 1)
        steps = np.arange(now + 1, now + 1 + self.horizon)
        positions = committed_path(path, onset, steps, self.commitment)
        delta = np.diff(np.vstack([self.memory.tracks[target].positions[
            self.memory.tracks[target].count - 1], positions]), axis=0)
        headings = np.arctan2(delta[:, 1], delta[:, 0])
        return positions, headings, primitive

    def _view_at(self, name, step: int) -> View:
        """:meth:`view` of ``name`` as it was at ``step``."""
        track = self.memory.tracks[name]
        k = int(np.searchsorted(track.steps[:track.count], step, side="right"))
        lo = max(0, k - self.window)
        window = Window(track.steps[lo:k].copy(), track.positions[lo:k].copy(),
                        track.headings[lo:k].copy(), track.velocities[lo:k].copy(),
                        track.trunk[lo:k].copy(), track.joints[lo:k].copy())
        anchor = self.anchors.get(name, window.positions[-1].copy())
        return View(window, anchor, np.asarray(track.goal, float), track.preferred_speed)
