"""Synthesis: the nodes and outputs a primitive generates from a given node on.

The outputs are the nodes' means (the policies steer towards them); the nodes follow the
left-to-right chain, drawn from its transitions or kept for their expected durations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .emissions import _model_index

if TYPE_CHECKING:
    from .library import PrimitiveLibrary

SYNTH_MODES = ("sample", "expected")


def synthesize(library: PrimitiveLibrary, m: int, state: int, n_frames: int, rng=None,
               mode: str = "sample"):
    """Nodes and outputs that primitive ``m`` generates after node ``state`` (paper section 2).

    Returns ``(states (n_frames,) int, outputs (n_frames, D))``: ``states[k]`` is the node at
    k + 1 frames after the current one, ``outputs[k]`` its output mean (state-vector units).

    - ``mode="sample"``: each next node is drawn from the transition row of the previous one
      (stay with probability a_ii, else advance), with ``rng`` (a ``numpy.random.Generator``;
      a fresh unseeded one if None). One uniform is drawn per frame.
    - ``mode="expected"``: deterministic; every following node is kept for its expected
      duration ``1 / (1 - a_ii)`` frames (rounded half up, at least 1). The current node,
      already occupied for an unknown time, is kept for its expected *remaining* duration
      ``a_ii / (1 - a_ii)`` (rounded half up, may be 0), since durations are geometric.

    The last node is absorbing: once reached it is kept.
    """
    s_count = library.n_states
    m = _model_index(library, m)
    state = int(state)
    if not 0 <= state < s_count:
        raise ValueError(f"state {state} out of range for {s_count} states")
    n_frames = int(n_frames)
    if n_frames < 0:
        raise ValueError("n_frames must be >= 0")
    stay = library.stay_prob[:, m].tolist()
    last = s_count - 1
    out = []
    if mode == "sample":
        if rng is None:
            rng = np.random.default_rng()
        cur = state
        for u in rng.random(n_frames).tolist():
            if cur < last and u >= stay[cur]:
                cur += 1
            out.append(cur)
    elif mode == "expected":
        # one np.repeat of the nodes state..last by their durations: a Python loop over the
        # frames would cost more than the rest of a fallback response
        a = library.stay_prob[state:, m]
        with np.errstate(divide="ignore"):
            keep = np.maximum(1.0, np.floor(1.0 / (1.0 - a) + 0.5))
            if len(a):
                keep[0] = np.floor(a[0] / (1.0 - a[0]) + 0.5)
        keep[(a >= 1.0) | (np.arange(state, s_count) == last)] = n_frames
        keep = np.minimum(keep, n_frames).astype(np.intp)
        states = np.repeat(np.arange(state, s_count, dtype=np.intp), keep)[:n_frames]
        return states, library.means[m][states]
    else:
        raise ValueError(f"mode must be one of {SYNTH_MODES}, got {mode!r}")
    states = np.asarray(out, dtype=np.intp).reshape(n_frames)
    return states, library.means[m][states]
