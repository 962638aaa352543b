"""The HMM predictions (level 0 and level 1) on the field's windows, fast enough for all of them.

- ``hmm_level0_<library>``: :class:`policies.prediction.HmmPredictor`'s prediction: self-only
  recognition of the person's trunk velocities over the last ``window`` 100 Hz frames, Viterbi
  to the current node, expected-mode synthesis of ``horizon`` frames, integrated into a path
  and continued at the synthesised path's final velocity (as the encounter protocol does).
- ``hmm_level1_<library>``: on an ``interacting`` window, the level-1 prediction of
  :class:`policies.reasoner.RecursiveReasoner` (reference-policy defaults): the person
  responds to the one the interaction test found (the other whose constant-velocity future
  comes closest), whom it predicts at level 0 by constant velocity. Elsewhere nobody is
  there to respond to and the prediction is the level-0 one.

The 100 Hz views come from :func:`benchmarks.realdata_cases.observed_views` fitted to the
observation only. The interaction partner's missing early observed steps (tracked for fewer
than 8) are extrapolated backwards from its first tracked step at that step's velocity, so
that the spline has 8 samples.

Three things make every window affordable, none of which changes a prediction (the tests
compare with the slow path): the views skip the gait model (the joints are not scored);
recognition is :func:`policies.primitives.kernels.recognise` (the forward's argmax without the
forward of every primitive) instead of the forward of every primitive; and a primitive's
synthesis from a node is computed once per (primitive, node).
"""

from __future__ import annotations

import numpy as np

from .realdata_cases import N_OBS, N_PRED, observed_views

LEVELS = ("hmm_level0", "hmm_level1")


def method_names(library_name: str) -> list[str]:
    """``["hmm_level0_<library>", "hmm_level1_<library>"]``."""
    return [f"{level}_{library_name}" for level in LEVELS]


def sample_future(path: np.ndarray, start: np.ndarray, t_gap: float, step_dt: float,
                  n_pred: int = N_PRED) -> np.ndarray:
    """The ``n_pred`` future positions (n_pred, 2) at ``step_dt`` intervals of a 100 Hz
    ``path`` (H, 2) whose first frame is one frame after a smoothed last position that lies
    ``t_gap`` s before the last observation, moved by ``start``, continued at its final
    velocity past its end."""
    from recursive_crowd_env.constants import DT

    path = np.asarray(path, float)
    ahead = (np.arange(1, n_pred + 1) * step_dt + t_gap) / DT - 1.0
    index = np.rint(ahead)
    total = int(np.ceil(ahead[-1])) + 2
    if path.shape[0] < total:
        velocity = (path[-1] - path[-2]) / DT if len(path) >= 2 else np.zeros(2)
        k = np.arange(1, total - path.shape[0] + 1)[:, None] * DT
        path = np.concatenate([path, path[-1] + k * velocity])
    if np.allclose(ahead, index, atol=1e-6):
        return path[index.astype(int)] + start
    frames = np.arange(path.shape[0])
    return np.stack([np.interp(ahead, frames, path[:, c]) for c in (0, 1)], axis=-1) + start


def filled_observation(observed: np.ndarray, step_dt: float) -> np.ndarray:
    """``observed`` (N, 2) with its leading untracked (NaN) steps extrapolated backwards from
    the first tracked step at that step's velocity; needs the last two steps tracked."""
    out = np.array(observed, float)
    tracked = np.flatnonzero(np.isfinite(out[:, 0]))
    first = int(tracked[0])
    if first:
        step = out[first + 1] - out[first]
        out[:first] = out[first] - np.arange(first, 0, -1)[:, None] * step
    return out


class FastLevel0:
    """:class:`policies.prediction.HmmPredictor` (default dims, ``"expected"`` synthesis) with
    recognition by :func:`~policies.primitives.kernels.recognise` and the synthesis cached per
    (primitive, node): the same paths."""

    def __init__(self, library, horizon: int):
        self.library = library
        self.horizon = int(horizon)
        self._plans: dict[tuple[int, int], np.ndarray] = {}

    def predict(self, window):
        """``(positions (H, 2), headings (H,))`` after the window's last frame."""
        from policies.prediction import VELOCITY_DIMS, integrate_plan
        from policies.primitives import kernels

        x = np.zeros((len(window), self.library.means.shape[2]))
        x[:, 0:3] = window.trunk_velocities
        mask = np.zeros(x.shape, dtype=bool)
        mask[:, VELOCITY_DIMS] = True
        found = kernels.recognise(self.library, x, mask=mask, start="uniform")
        key = (int(found.primitive), int(found.states[-1]))
        plan = self._plans.get(key)
        if plan is None:
            _, outputs = kernels.synthesize(self.library, key[0], key[1], self.horizon,
                                            mode="expected")
            plan = self._plans[key] = outputs[:, 0:3].copy()
        return integrate_plan(window.positions[-1], window.headings[-1], plan)


class FieldHmm:
    """Level-0 and level-1 predictions of one library on the field's windows.

    Args:
        library: a :class:`~policies.primitives.PrimitiveLibrary` in the reference frame.
        horizon: frames the primitives synthesise (then their final velocity).
        window: 100 Hz frames of the observation scored.
        floor: the per-dim variance floor (26,) the library is scored with (None: the
            reference policies' :func:`policies.recursive.scoring_floor`).
        fast: False runs the slow path (the gait model in the views, ``HmmPredictor``'s
            forward of every primitive), which the tests compare with.
    """

    def __init__(self, library, horizon: int = 200, window: int = 100, floor=None,
                 fast: bool = True):
        from policies.prediction import HmmPredictor
        from policies.recursive import RecursiveReasoner, floor_variances, scoring_floor

        scored = floor_variances(library, scoring_floor() if floor is None else floor)
        self.window, self.fast = int(window), bool(fast)
        self.level0 = FastLevel0(scored, horizon) if fast else HmmPredictor(scored)
        self.horizon = int(horizon)
        self.reasoner = RecursiveReasoner(scored, horizon=self.horizon)

    def predict(self, positions: np.ndarray, interacting: np.ndarray, partners: np.ndarray,
                step_dt: float) -> dict[str, np.ndarray]:
        """``{"hmm_level0": (W, 12, 2), "hmm_level1": (W, 12, 2)}`` for windows ``positions``
        (W, >= 8, 2) with their ``interacting`` flags (W,) and interaction partners'
        observations ``partners`` (W, 8, 2), at ``step_dt`` s per step."""
        from recursive_crowd_env.constants import DT

        out = {level: np.zeros((len(positions), N_PRED, 2)) for level in LEVELS}
        for i in range(len(positions)):
            obs = positions[i, :N_OBS]
            other = filled_observation(partners[i], step_dt) if interacting[i] else \
                obs + np.array([0.0, 5.0])
            person, observer = observed_views(np.stack([obs, other]), self.window,
                                              joints=not self.fast, step_dt=step_dt)
            start = obs[-1] - person.window.positions[-1]
            t_gap = (N_OBS - 1) * step_dt - person.window.steps[-1] * DT
            if self.fast:
                path0, _ = self.level0.predict(person.window)
            else:
                path0, _ = self.level0.predict(person.window, self.horizon)
            out["hmm_level0"][i] = sample_future(path0, start, t_gap, step_dt)
            if interacting[i]:
                path1, _, _ = self.reasoner.predict(person, observer, level=1)
                out["hmm_level1"][i] = sample_future(path1, start, t_gap, step_dt)
            else:
                out["hmm_level1"][i] = out["hmm_level0"][i]
        return out
