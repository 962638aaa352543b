"""The primitive libraries of the real-pedestrian benchmarks: the synthetic one and real-data
ones trained on the other scenes, cached under ``OUT/libraries``.

The cache is keyed by the training scenes, seed, ``--max-pairs``, training options and the
files' names and sizes (not by the training code: delete ``OUT/libraries`` after changing it).
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path


def _fingerprint(files: list[Path]) -> list[list]:
    return [[f"{p.parent.name}/{p.name}", p.stat().st_size] for p in files]


def realdata_library(out_dir: Path, data_dir: Path, scenes: list[str], files: dict, args,
                     log):
    """The real-data library trained on ``scenes``, from the cache under ``out_dir`` or
    trained (and cached); ``(library, seconds, cached)``."""
    from policies.primitives.library import PrimitiveLibrary
    from policies.realdata import build_realdata_library

    training = {}
    if args.train_states is not None:
        training["n_states"] = args.train_states
    if args.train_iter is not None:
        training["n_iter"] = args.train_iter
    spec = {"scenes": scenes, "seed": args.seed, "max_pairs": args.max_pairs or None,
            "training": training,
            "files": _fingerprint([p for s in scenes for p in files[s]])}
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:10]
    stem = (f"real_{'+'.join(scenes)}_seed{args.seed}_pairs{args.max_pairs or 'all'}_"
            f"{digest}")
    path = out_dir / "libraries" / stem
    if path.with_suffix(".npz").exists() and path.with_suffix(".json").exists():
        t0 = time.perf_counter()
        return PrimitiveLibrary.load(path), time.perf_counter() - t0, True
    path.parent.mkdir(parents=True, exist_ok=True)
    log(f"training a real-data library on {', '.join(scenes)} "
        f"(at most {args.max_pairs or 'all'} encounters) ...")
    t0 = time.perf_counter()
    library = build_realdata_library(data_dir, scenes, seed=args.seed,
                                     max_pairs=args.max_pairs or None, n_jobs=args.jobs,
                                     training=training or None, path=path)
    return library, time.perf_counter() - t0, False


def synthetic_library(path):
    """The shipped synthetic library, or the one saved at ``path``."""
    from policies.primitives import load_default_library
    from policies.primitives.library import PrimitiveLibrary

    return load_default_library() if path is None else PrimitiveLibrary.load(path)
