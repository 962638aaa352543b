"""Primitives learned from windows shaped like the prediction task, as corrections to constant
velocity.

A *window* is what the field's protocol predicts: 8 observed steps (3.2 s at 0.4 s per step)
of a person and 12 future ones, with the person the interaction test found (the one whose
constant-velocity future comes closest). Each window is put in the **constant-velocity
frame**: origin at the last observed position, x along the last observed step, lengths in
units of that step (at least ``min_step`` m), so that a primitive is time-warped to the
person's observed speed. It is mirrored so that the other person is on the left.

- *Features* (18): the 7 earlier observed positions, and the other person's position and last
  step, in that frame.
- *Correction*: the future minus the constant-velocity prediction, in that frame. Only its
  lateral part (``target="lateral"``) by default: the along-track part is dominated by how fast
  each scene's people slow down against their last step, which does not carry over from one
  scene to another.
- *Primitives*: ``n_primitives`` clusters of the training windows (k-means on the standardised
  features, seeded), each an isotropic Gaussian over the features with its prior (the share of
  windows) and its mean correction: several demonstrations each, from every window of every
  training scene with an interaction partner.
- *Prediction*: the posterior-weighted mean correction of the primitives (``mode="argmax"``:
  the most likely one's), turned back into the world and added to constant velocity.
  ``constant_velocity_primitive=True`` adds constant velocity (zero correction) as one more
  primitive, centred on a straight walker.
"""

from __future__ import annotations

import numpy as np

N_FEATURES = 18


def cv_frame(observed: np.ndarray, partners: np.ndarray, min_step: float):
    """``(features (W, 18), rotation (W, 2, 2) world to frame, scale (W,), mirror (W,) +-1)``
    of observations ``observed`` (W, 8, 2) and the interaction partners' ``partners`` (W, 8, 2,
    the last two steps used, NaN-free there)."""
    observed = np.asarray(observed, float)
    step = observed[:, -1] - observed[:, -2]
    scale = np.maximum(np.hypot(step[:, 0], step[:, 1]), min_step)
    angle = np.arctan2(step[:, 1], step[:, 0])
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], 1)
    own = np.einsum("wij,wkj->wki", rotation, observed[:, :-1] - observed[:, -1:])
    other = np.stack([partners[:, -1] - observed[:, -1], partners[:, -1] - partners[:, -2]], 1)
    other = np.einsum("wij,wkj->wki", rotation, other)
    mirror = np.where(other[:, 0, 1] < 0, -1.0, 1.0)
    own[..., 1] *= mirror[:, None]
    other[..., 1] *= mirror[:, None]
    features = np.concatenate([own.reshape(len(own), -1), other.reshape(len(own), -1)], 1)
    return features / scale[:, None], rotation, scale, mirror


def constant_velocity(observed: np.ndarray, n_pred: int) -> np.ndarray:
    """(W, n_pred, 2): the last observed step of ``observed`` (W, N, 2) repeated."""
    step = observed[:, -1] - observed[:, -2]
    return observed[:, -1:] + np.arange(1, n_pred + 1)[None, :, None] * step[:, None]


class WindowPrimitives:
    """Primitives of task-shaped windows predicting a correction to constant velocity (see the
    module's docstring).

    Args:
        n_primitives: clusters (primitives) of the training windows.
        min_step: m; a step shorter than this is taken as this long for the frame's unit, so
            that standing people's jitter does not blow up their features.
        target: ``"lateral"`` (the correction across the walking direction) or ``"full"``.
        mode: ``"posterior"`` (weighted mean) or ``"argmax"``.
        constant_velocity_primitive: add constant velocity as one more primitive.
        seed: seeds the k-means initialisation.
    """

    def __init__(self, n_primitives: int = 64, min_step: float = 0.2, target: str = "lateral",
                 mode: str = "posterior", constant_velocity_primitive: bool = False,
                 seed: int = 0):
        if target not in ("lateral", "full") or mode not in ("posterior", "argmax"):
            raise ValueError(f"unknown target {target!r} or mode {mode!r}")
        self.n_primitives, self.min_step = int(n_primitives), float(min_step)
        self.target, self.mode = target, mode
        self.constant_velocity_primitive = bool(constant_velocity_primitive)
        self.seed = int(seed)

    def fit(self, observed: np.ndarray, future: np.ndarray, partners: np.ndarray):
        """Learn the primitives from windows: ``observed`` (N, 8, 2), ``future`` (N, 12, 2)
        and their interaction partners' observations ``partners`` (N, 8, 2)."""
        from scipy.cluster.vq import kmeans2

        features, rotation, scale, mirror = cv_frame(observed, partners, self.min_step)
        cv = constant_velocity(observed, future.shape[1])
        correction = np.einsum("wij,wkj->wki", rotation, future - cv) / scale[:, None, None]
        correction[..., 1] *= mirror[:, None]
        if self.target == "lateral":
            correction[..., 0] = 0.0
        self.mean_, self.sd_ = features.mean(0), features.std(0) + 1e-9
        z = (features - self.mean_) / self.sd_
        k = min(self.n_primitives, len(z))
        centres, labels = kmeans2(z, k, seed=self.seed, minit="++")
        counts = np.bincount(labels, minlength=k)
        used = counts > 0
        self.centres_ = centres[used]
        self.corrections_ = np.stack([correction[labels == j].mean(0)
                                      for j in np.flatnonzero(used)])
        self.variances_ = np.array([((z[labels == j] - centres[j]) ** 2).mean()
                                    if counts[j] > 1 else 1.0 for j in np.flatnonzero(used)])
        self.log_prior_ = np.log(counts[used] / counts.sum())
        if self.constant_velocity_primitive:
            straight = np.zeros(N_FEATURES)
            straight[0:14:2] = -np.arange(7, 0, -1)
            self.centres_ = np.r_[self.centres_, ((straight - self.mean_) / self.sd_)[None]]
            self.corrections_ = np.r_[self.corrections_, np.zeros((1,) + correction.shape[1:])]
            self.variances_ = np.r_[self.variances_, z.var(0).mean()]
            self.log_prior_ = np.r_[self.log_prior_, np.log(1.0 / k)]
        return self

    def log_posterior(self, observed: np.ndarray, partners: np.ndarray) -> np.ndarray:
        """(W, K) log posterior of each primitive given each window's observation."""
        features, _, _, _ = cv_frame(observed, partners, self.min_step)
        z = (features - self.mean_) / self.sd_
        d2 = ((z[:, None, :] - self.centres_[None]) ** 2).sum(-1)
        ll = (self.log_prior_[None] - 0.5 * d2 / self.variances_[None]
              - 0.5 * z.shape[1] * np.log(self.variances_[None]))
        return ll - np.logaddexp.reduce(ll, axis=1, keepdims=True)

    def predict(self, observed: np.ndarray, partners: np.ndarray, n_pred: int = 12):
        """(W, n_pred, 2) predicted positions of windows ``observed`` (W, 8, 2) with their
        interaction partners ``partners`` (W, 8, 2)."""
        if not len(observed):
            return np.zeros((0, n_pred, 2))
        _, rotation, scale, mirror = cv_frame(observed, partners, self.min_step)
        log_post = self.log_posterior(observed, partners)
        if self.mode == "argmax":
            correction = self.corrections_[np.argmax(log_post, axis=1)].copy()
        else:
            correction = np.einsum("wk,kjc->wjc", np.exp(log_post), self.corrections_)
        correction = correction[:, :n_pred]
        correction[..., 1] *= mirror[:, None]
        world = np.einsum("wji,wkj->wki", rotation, correction) * scale[:, None, None]
        return constant_velocity(observed, n_pred) + world
