"""Interaction primitives learned from real people (ETH and UCY pedestrian tracks).

ETH: S. Pellegrini, A. Ess, K. Schindler, L. van Gool, "You'll never walk alone: modeling social
behavior for multi-target tracking", ICCV 2009. UCY: A. Lerner, Y. Chrysanthou, D. Lischinski,
"Crowds by Example", Computer Graphics Forum 26(3), 2007. The data are not shipped with the
project; point the functions at a directory holding them (``../shared/data/pedestrians``).

- :mod:`.loaders`: read Social-GAN text files and ETH ``obsmat.txt`` into tracks;
- :mod:`.pairs`: cut two-person passing encounters into 100 Hz, 26-dim training sequences;
- :mod:`.smoothing`: the smoothing splines and headings it resamples the tracks with;
- :mod:`.encounter`: one encounter (:class:`Pair`) and its two points of view;
- :mod:`.library`: train a primitive library on them.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "CONVENTIONAL_DT": "loaders", "ETH_BIWI_DT": "loaders", "Track": "loaders",
    "TrackFile": "loaders", "TrackFormatError": "loaders", "default_dt": "loaders",
    "load_tracks": "loaders", "resolve_scene": "loaders", "scene_files": "loaders",
    "LABELS": "pairs", "Pair": "encounter", "PairParams": "pairs", "PairStats": "pairs",
    "RawWindow": "encounter", "count_pairs": "pairs", "extract_pairs": "pairs",
    "scene_pairs": "pairs", "training_views": "pairs",
    "build_realdata_library": "library",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    # Lazy, so that ``python -m policies.realdata.pairs`` does not import pairs twice and the
    # training code (hmmlearn, slow to import) loads only when a library is built.
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
