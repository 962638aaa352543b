"""How well a primitive library recognises interactions (docs/method.md, section 4).

Two measures, each for several dimension subsets and variance floors:

(a) **Self-recognition.** Every primitive scores sliding 1 s windows (100 frames, a new one every
    ``--stride`` frames) of its own demonstration, with every state allowed at the start
    (``start="uniform"``); a window counts when the primitive itself has the largest forward
    log-likelihood among all primitives (top-1). Wanted: >= 95 %. Also reported: the share of
    windows whose best primitive has the same self label.
(b) **Label recognition on fresh demonstrations.** 100 recordings (200 points of view) from
    another seed; each is scored over the first 1.5 s of its interaction, and the self label of
    the best primitive is compared with the true one. Wanted: >= 90 %, with the confusion
    matrix. The *interaction start* is ``conditions["interaction_start"]``: 0.5 s before the
    maneuver onset (for no-conflict pairs, 0.5 s before they first come within the onset
    distance, 2.5-3 m), so the window holds the last 0.5 s of the approach and the first 1 s
    of the resolution; the partner is then about 3-3.5 m away, 2.5 m at onset.

Dimension subsets: ``all`` (26) and ``v+p`` (own velocity 0-2 and partner 23-25: the gait-phase
joints, whose phase depends on how long each walker has walked, are a nuisance for
recognition). Variance floors: the library's own, and, applied at scoring time only, larger
floors ``max(variance, floor)`` (``--score-floors``); ``--train-floors`` also trains libraries
with other floors (about a minute each per 200 primitives on two cores).

    python -m benchmarks.primitive_quality --out results/primitive_quality.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from policies.primitives import (
    LABELS,
    PrimitiveLibrary,
    build_library,
    demonstrations_of,
    generate_recordings,
    load_default_library,
)
from policies.primitives.kernels import forward_loglik

DIM_SETS = {
    "all": np.arange(26),
    "v+p": np.r_[0:3, 23:26],
}
WINDOW = 100
"""Frames of a self-recognition window (1 s)."""
LENGTH = 150
"""Frames scored from the interaction start in measure (b) (1.5 s)."""
TARGET_SELF = 0.95
TARGET_LABEL = 0.90


def with_floor(library: PrimitiveLibrary, floor: float | None) -> PrimitiveLibrary:
    """The same library with every output variance raised to at least ``floor`` (units^2)."""
    if floor is None:
        return library
    return PrimitiveLibrary(
        library.startprob, library.transmat, library.means,
        np.maximum(library.variances, floor), labels=library.labels,
        conditions=library.conditions, seeds=library.seeds, frame=library.frame, dt=library.dt,
        variance_floor=np.maximum(np.asarray(library.variance_floor, float), floor).tolist()
        if np.ndim(library.variance_floor) else max(float(library.variance_floor), floor),
        info=library.info)


def training_demonstrations(library: PrimitiveLibrary):
    """The demonstrations ``library`` was trained on, regenerated from its build info."""
    gen = library.info.get("generator")
    if not gen:
        raise ValueError("the library records no generator settings; cannot regenerate its "
                         "demonstrations")
    demos = demonstrations_of(generate_recordings(gen["n_recordings"], gen["seed"]), library.frame)
    if len(demos) != library.n_primitives or any(
            d.conditions["recording"] != c["recording"] or d.conditions["walker"] != c["walker"]
            for d, c in zip(demos, library.conditions, strict=True)):
        raise ValueError("regenerated demonstrations do not match the library's metadata")
    return demos


def self_recognition(library, demos, dims, window=WINDOW, stride=20):
    """Measure (a): shares of sliding windows recognised as their own primitive / label."""
    hits, label_hits, total = 0, 0, 0
    per_primitive = []
    labels = [lab["self"] for lab in library.labels]
    for m, d in enumerate(demos):
        own = 0
        starts = range(0, d.sequence.shape[0] - window + 1, stride)
        for s in starts:
            best = int(np.argmax(forward_loglik(library, d.sequence[s:s + window], dims)))
            own += best == m
            label_hits += labels[best] == labels[m]
            total += 1
        hits += own
        per_primitive.append(own / len(starts))
    worst = np.argsort(per_primitive)[:5]
    return {
        "top1": hits / total,
        "label_top1": label_hits / total,
        "n_windows": total,
        "worst": [{"primitive": int(i), "top1": float(per_primitive[i]),
                   "label": labels[i]} for i in worst],
    }


def label_recognition(library, demos, dims, length=LENGTH):
    """Measure (b): self-label accuracy of the best primitive over the interaction's start."""
    labels = [lab["self"] for lab in library.labels]
    others = [lab["other"] for lab in library.labels]
    confusion = {t: dict.fromkeys(LABELS, 0) for t in LABELS}
    correct = other_correct = 0
    by_encounter: dict[str, Counter] = {}
    for d in demos:
        s = int(round(d.conditions["interaction_start"] / library.dt))
        x = d.sequence[s:s + length]
        best = int(np.argmax(forward_loglik(library, x, dims)))
        truth, guess = d.labels["self"], labels[best]
        confusion[truth][guess] += 1
        correct += truth == guess
        other_correct += d.labels["other"] == others[best]
        enc = by_encounter.setdefault(d.conditions["kind"], Counter())
        enc["n"] += 1
        enc["correct"] += truth == guess
    return {
        "accuracy": correct / len(demos),
        "other_accuracy": other_correct / len(demos),
        "n": len(demos),
        "confusion": confusion,
        "by_kind": {k: v["correct"] / v["n"] for k, v in sorted(by_encounter.items())},
    }


def evaluate(library, train_demos, test_demos, dim_sets, floors, stride, label=""):
    rows = []
    for floor in floors:
        lib = with_floor(library, floor)
        for name in dim_sets:
            dims = DIM_SETS[name]
            t0 = time.perf_counter()
            a = self_recognition(lib, train_demos, dims, stride=stride)
            b = label_recognition(lib, test_demos, dims)
            rows.append({
                "library": label,
                "train_floor": library.variance_floor,
                "score_floor": floor,
                "dims": name,
                "self_recognition": a,
                "label_recognition": b,
                "seconds": time.perf_counter() - t0,
            })
            print(_row(rows[-1]), flush=True)
    return rows


def _row(r) -> str:
    a, b = r["self_recognition"], r["label_recognition"]
    floor = "-" if r["score_floor"] is None else f"{r['score_floor']:g}"
    return (f"| {r['library']:<10} | {r['train_floor']!s:<8} | {floor:<6} | {r['dims']:<4} | "
            f"{100 * a['top1']:6.1f} | {100 * a['label_top1']:6.1f} | "
            f"{100 * b['accuracy']:6.1f} | {100 * b['other_accuracy']:6.1f} | "
            f"{r['seconds']:5.0f} |")


HEADER = ("| library    | train vf | score  | dims | (a) %  | (a) lab| (b) %  | (b) oth|   s   |\n"
          "|------------|----------|--------|------|--------|--------|--------|--------|-------|")


def _confusion_table(conf) -> str:
    lines = ["true \\ predicted".ljust(16) + "".join(f"{lab[:12]:>13}" for lab in LABELS)]
    for t in LABELS:
        lines.append(f"{t:<16}" + "".join(f"{conf[t][p]:>13d}" for p in LABELS))
    return "\n".join(lines)


def _floats(text: str) -> list[float | None]:
    out = []
    for part in text.split(","):
        part = part.strip()
        out.append(None if part in ("", "own", "none", "-") else float(part))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="primitive_quality", description=__doc__.split("\n")[0])
    parser.add_argument("--library", type=Path, default=None,
                        help="library stem (default: the shipped default library)")
    parser.add_argument("--test-seed", type=int, default=1)
    parser.add_argument("--test-recordings", type=int, default=100)
    parser.add_argument("--stride", type=int, default=20, help="frames between windows in (a)")
    parser.add_argument("--dims", default="all,v+p", help=f"of {sorted(DIM_SETS)}")
    parser.add_argument("--score-floors", type=_floats, default=[None, 1e-2, 3e-2],
                        help="variance floors applied at scoring ('own': the library's own)")
    parser.add_argument("--train-floors", type=_floats, default=[],
                        help="also train libraries with these floors and score them")
    parser.add_argument("--jobs", type=int, default=None)
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    args = parser.parse_args(argv)
    dim_sets = [d.strip() for d in args.dims.split(",")]
    unknown = [d for d in dim_sets if d not in DIM_SETS]
    if unknown:
        parser.error(f"unknown dims {unknown}; known: {sorted(DIM_SETS)}")

    library = load_default_library() if args.library is None else PrimitiveLibrary.load(
        args.library)
    train_demos = training_demonstrations(library)
    test_demos = demonstrations_of(generate_recordings(args.test_recordings, args.test_seed),
                                library.frame)
    print(f"library: {library!r}; test: {len(test_demos)} views from seed {args.test_seed}")
    print(HEADER)
    rows = evaluate(library, train_demos, test_demos, dim_sets, args.score_floors, args.stride,
                    label="given")
    gen = library.info["generator"]
    for floor in args.train_floors:
        t0 = time.perf_counter()
        lib = build_library(seed=gen["seed"], n_recordings=gen["n_recordings"],
                            frame=library.frame, n_jobs=args.jobs, progress=False,
                            variance_floor=floor)
        print(f"(trained floor {floor:g} in {time.perf_counter() - t0:.0f} s)")
        rows += evaluate(lib, train_demos, test_demos, dim_sets, [None], args.stride,
                         label=f"vf={floor:g}")
    first = rows[0]
    best = max(rows, key=lambda r: r["label_recognition"]["accuracy"])
    for what, r in (("given library, all dims", first), ("best setting", best)):
        floor = "own" if r["score_floor"] is None else f"{r['score_floor']:g}"
        print(f"\nconfusion of (b), {what}: library {r['library']}, score floor {floor}, "
              f"dims {r['dims']} (rows: true self label)")
        print(_confusion_table(r["label_recognition"]["confusion"]))
        if r is best:
            break
    a, b = first["self_recognition"]["top1"], first["label_recognition"]["accuracy"]
    print(f"\ntargets: (a) >= {100 * TARGET_SELF:.0f} %: {100 * a:.1f} %; "
          f"(b) >= {100 * TARGET_LABEL:.0f} %: {100 * b:.1f} % (given library, all dims)")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({
            "library": repr(library), "checksum": library.checksum,
            "test_seed": args.test_seed, "test_views": len(test_demos),
            "window": WINDOW, "length": LENGTH, "stride": args.stride,
            "interaction_start": "conditions['interaction_start'] = maneuver onset - 0.5 s",
            "rows": rows}, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
