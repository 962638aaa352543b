"""PNG plots of saved results: trajectories in the paper's style, the level heat map, bars.

Everything here reads only what a results directory holds (``config.json``, ``summary.json``,
``episodes.jsonl``), so ``recursive-crowd-bench plot DIR`` redraws any of them later.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .rundir import load_episodes, read_json


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def chosen_episodes(episodes: dict[int, dict[str, Any]], n: int = 2) -> list[int]:
    """Indices to draw: the first episode, then the first with the other collision outcome,
    then the next ones in order, ``n`` in all (episodes without a record are skipped)."""
    order = [i for i in sorted(episodes) if episodes[i].get("record")]
    if n <= 0 or not order:
        return []
    chosen = [order[0]]
    first = bool((episodes[order[0]].get("metrics") or {}).get("collision"))
    other = [i for i in order if bool((episodes[i].get("metrics") or {}).get("collision"))
             != first]
    if other and len(chosen) < n:
        chosen.append(other[0])
    chosen += [i for i in order if i not in chosen][:max(0, n - len(chosen))]
    return chosen[:n]


def trajectory_png(episode: dict[str, Any], path: Path, title: str | None = None,
                   labels: Sequence[str] | None = None) -> Path:
    """One episode's paths (open circles every 0.1 s), goals, contacts, and the paths
    walkers predicted for their targets (filled circles, in the predicted walker's colour);
    where walkers attended to several partners, also the partners' predicted paths of the
    decision that weighed the most of them, named in the title."""
    from recursive_crowd_env.rendering import save_paths_png

    record = episode["record"]
    agents = list(record["agents"])
    positions = np.asarray(record["positions"], dtype=float)
    active = np.asarray(record["active"], dtype=bool)
    predicted = [(agents.index(p["target"]), np.asarray(p["path"], dtype=float))
                 for p in record.get("predicted", ()) if p.get("target") in agents]
    view = record.get("partner_view")
    if view:
        # The decision that weighed the most partners: each partner's predicted path as the
        # deciding walker saw it, so the plot shows why it chose what it chose.
        predicted += [(agents.index(p["name"]), np.asarray(p["path"], dtype=float))
                      for p in view["partners"] if p["name"] in agents]
        dt = float(record.get("dt", 0.01))
        when = f" at {view['step'] * dt:.1f} s" if isinstance(view.get("step"), int) else ""
        note = (f"partners of {view['agent']}{when}: "
                + ", ".join(f"{p['name']} (level {p['level']})" for p in view["partners"]))
        title = wrap_title(note) if not title else f"{title}\n{wrap_title(note)}"
    if labels is None:
        names = record.get("policy_names", {})
        labels = [f"{a} ({names.get(a, '?')})" for a in agents]
    collisions = [(c[3], c[4]) for c in record.get("collisions", ())]
    collisions += [(c[2], c[3]) for c in record.get("obstacle_contacts", ())]
    goals = np.asarray(record["goals"], dtype=float)
    obstacles = record.get("obstacles", ())
    points = np.concatenate([positions[active], goals] + [p for _, p in predicted]
                            + [np.asarray(p, dtype=float) for p in obstacles])
    span = np.ptp(points, axis=0)
    # Paths are drawn to scale (equal aspect), so a head-on encounter, 10 m long and 1 m wide,
    # would be a thin strip: widen the narrow axis with matplotlib's own margin setting.
    margins = {}
    for axis, k in (("x", 0), ("y", 1)):
        wanted = 0.35 * float(span.max())
        if span[k] < wanted:
            margins[f"axes.{axis}margin"] = min(50.0, (wanted - span[k]) / (2 * max(span[k],
                                                                                    0.05)))
    import matplotlib

    with matplotlib.rc_context({**margins, "axes.titlesize": "medium"}):
        # Rows are 0.1 s apart already; predicted paths are drawn from their own points.
        return save_paths_png(path, positions, active=active, goals=goals, labels=list(labels),
                              predicted=predicted, collisions=collisions, title=title, every=1,
                              obstacles=obstacles, doors=record.get("doors", ()))


def episode_title(summary: dict[str, Any], episode: dict[str, Any],
                  names: dict[str, str] | None = None) -> str:
    """Run, episode, seed, outcome and who yielded how, for a plot's title."""
    coll = "collision" if (episode.get("metrics") or {}).get("collision") else "no collision"
    short = {"swerve_left": "left", "swerve_right": "right", "slow": "slowed"}
    moves = [f"{(names or {}).get(a, a)} {short[row['maneuver']]}"
             for a, row in (episode.get("agents") or {}).items() if row["maneuver"] in short]
    head = summary.get("label") or f"{summary['scenario']} · {summary['policies']}"
    return (f"{head}\nepisode {episode['index']} (seed {episode['seed']}): {coll}; "
            f"yielded: {', '.join(moves) or 'nobody'}")


def plot_run(directory: Path, n_episodes: int = 2) -> list[Path]:
    """Trajectory PNGs of chosen episodes of one run, in ``DIR/plots``."""
    directory = Path(directory)
    episodes = load_episodes(directory / "episodes.jsonl")
    summary_path = directory / "summary.json"
    summary = read_json(summary_path) if summary_path.exists() else read_json(
        directory / "config.json")
    paths = []
    for index in chosen_episodes(episodes, n_episodes):
        ep = episodes[index]
        title = episode_title(summary, ep)
        paths.append(trajectory_png(ep, directory / "plots" / f"episode_{index:04d}.png",
                                    title=wrap_title(title)))
    return paths


def wrap_title(title: str, width: int = 64) -> str:
    out = []
    for line in title.split("\n"):
        while len(line) > width:
            cut = line.rfind(" ", 0, width)
            cut = width if cut <= 0 else cut
            out.append(line[:cut])
            line = line[cut:].lstrip()
        out.append(line)
    return "\n".join(out)


def level_heatmap(collision: np.ndarray, path: Path, yield_a: np.ndarray | None = None,
                  yield_b: np.ndarray | None = None, title: str | None = None,
                  paper_collision: np.ndarray | None = None) -> Path:
    """The level table as a heat map: collision rate per (level of A, level of B).

    Each cell prints the collision rate and, below it, how often A and B yielded; a cell
    the paper reports as a collision carries a black triangle.
    """
    plt = _pyplot()
    collision = np.asarray(collision, dtype=float)
    n_a, n_b = collision.shape
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    image = ax.imshow(np.ma.masked_invalid(collision), cmap="Reds", vmin=0.0, vmax=1.0,
                      origin="upper")
    for i in range(n_a):
        for j in range(n_b):
            value = collision[i, j]
            text = "-" if not np.isfinite(value) else f"{value:.0%}"
            if yield_a is not None and yield_b is not None and np.isfinite(yield_a[i, j]):
                text += f"\nA {yield_a[i, j]:.0%} B {yield_b[i, j]:.0%}"
            colour = "white" if np.isfinite(value) and value > 0.6 else "black"
            ax.text(j, i, text, ha="center", va="center", fontsize=8, color=colour)
            if paper_collision is not None and paper_collision[i, j]:
                ax.plot(j - 0.36, i - 0.34, marker="^", ms=7, color="black", mec="white")
    ax.set_xticks(range(n_b))
    ax.set_yticks(range(n_a))
    ax.set_xlabel("level of B (walker_1)")
    ax.set_ylabel("level of A (walker_0)")
    ax.set_title(title or "head-on collision rate (yield rates of A and B)", fontsize=10)
    fig.colorbar(image, ax=ax, label="collision rate")
    fig.tight_layout()
    if paper_collision is not None:
        fig.subplots_adjust(bottom=0.14)
        fig.text(0.02, 0.015, "\u25b2: the paper reports (Figure 7) or its odd/even rule "
                 "(Table 1) predicts a collision", fontsize=8)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def bars_png(rows: Sequence[tuple[str, dict[str, Any]]], metrics: Sequence[str],
             path: Path, title: str | None = None) -> Path:
    """Means with 95 % intervals of a few metrics (one panel each), one bar per row."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.2 * len(metrics) + 1.5,
                                                       0.35 * len(rows) + 2.0), squeeze=False)
    labels = [label for label, _ in rows]
    for ax, metric in zip(axes[0], metrics, strict=True):
        means, lo, hi = [], [], []
        for _, summary in rows:
            stat = summary.get(metric)
            if stat is None or stat.get("mean") is None:
                means.append(np.nan)
                lo.append(0.0)
                hi.append(0.0)
                continue
            means.append(stat["mean"])
            lo.append(stat["mean"] - stat["ci95"][0])
            hi.append(stat["ci95"][1] - stat["mean"])
        y = np.arange(len(rows))
        ax.barh(y, means, xerr=[lo, hi], color="#4c72b0", alpha=0.8, capsize=3)
        ax.set_yticks(y)
        ax.set_yticklabels(labels if ax is axes[0][0] else [""] * len(rows), fontsize=8)
        ax.invert_yaxis()
        ax.set_title(metric, fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def plot_compare(directory: Path, n_episodes: int = 2) -> list[Path]:
    """Bars of the compare table and each row's trajectory plots."""
    directory = Path(directory)
    config = read_json(directory / "config.json")
    rows, paths = [], []
    for rel in config["runs"]:
        run = directory / rel
        if not (run / "summary.json").exists():
            continue
        summary = read_json(run / "summary.json")
        rows.append((summary.get("label") or summary["policies"], summary["metrics"]))
        paths += plot_run(run, n_episodes)
    if rows:
        paths.insert(0, bars_png(rows, ("collision", "success", "min_distance"),
                                 directory / "plots" / "compare.png", title="compare"))
    return paths
