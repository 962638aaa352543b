"""The paper's figures from a ``paper`` directory: trajectories and the level-table heat map."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .intervals import wilson_interval
from .paper import ROLES, plan
from .paper_report import level_table
from .plots import episode_title, level_heatmap, trajectory_png, wrap_title
from .rundir import load_episodes, read_json


def _representative(episodes: dict[int, dict[str, Any]]) -> int | None:
    """The first episode with the run's most common collision outcome."""
    order = [i for i in sorted(episodes) if episodes[i].get("record")]
    if not order:
        return None
    hits = [bool((episodes[i].get("metrics") or {}).get("collision")) for i in order]
    common = sum(hits) * 2 >= len(hits)
    return next(i for i, h in zip(order, hits, strict=True) if h == common)


def plot_paper(directory: Path, n_episodes: int = 2) -> list[Path]:
    """The paper's figures from a ``paper`` directory: trajectories of a representative
    episode of each experiment (Figures 6-10 style) and the level-table heat map."""
    directory = Path(directory)
    config = read_json(directory / "config.json")
    the_plan = plan(episodes=config["episodes"], seed=config["seed"],
                    max_cycles=config.get("max_cycles"), groups=config["groups"])
    summaries = {}
    for key in the_plan.runs:
        path = directory / "runs" / key / "summary.json"
        if path.exists():
            summaries[key] = read_json(path)
    out: list[Path] = []
    plots = directory / "plots"
    if "levels" in config["groups"]:
        table = level_table(the_plan, summaries)

        def grid(name):
            return np.array([[np.nan if v is None else v for v in row] for row in table[name]],
                            dtype=float)

        if np.isfinite(grid("collision")).any():
            out.append(level_heatmap(grid("collision"), plots / "level_table.png",
                                     grid("yield_A"), grid("yield_B"),
                                     paper_collision=np.array(table["paper_collision"]),
                                     title=f"head-on collision rate, {the_plan.episodes} "
                                           "episodes per cell"))
    figure = {"cases": "figure6", "figure7": "figure7", "estimation": "figure8",
              "six": "figure9-10"}
    for e in the_plan.experiments:
        if e.group not in figure:
            continue
        run = directory / "runs" / e.run_key()
        episodes = load_episodes(run / "episodes.jsonl")
        index = _representative(episodes)
        if index is None:
            continue
        ep = episodes[index]
        summary = summaries.get(e.run_key()) or {"label": e.title, "scenario": e.scenario,
                                                 "policies": e.policies}
        agents = ep["record"]["agents"]
        names = ep["record"].get("policy_names", {})
        roles = {a: ROLES[k] if k < len(ROLES) else a for k, a in enumerate(agents)}
        labels = [f"{roles[a]} ({names.get(a, '?')})" for a in agents]
        paper = "paper: " + ("collision" if e.paper.get("collision") else "no collision")
        title = episode_title({**summary, "label": f"{e.section}: {e.title}"}, ep, roles)
        title = title.replace("\n", f" [{paper}]\n", 1)
        name = e.key if e.key.startswith(figure[e.group]) else f"{figure[e.group]}_{e.key}"
        out.append(trajectory_png(ep, plots / f"{name}.png",
                                  title=wrap_title(title), labels=labels))
        if e.group == "estimation":
            out.append(estimate_timeline_png(ep, plots / f"{name}_estimates.png", roles,
                                             title=wrap_title(title)))
    return out


def estimate_timeline(ep: dict[str, Any], roles: dict[str, str] | None = None):
    """Who estimated what, and when, in one episode (its compact record and yield rows):
    per walker, ``(step, level acted at, estimated level of its target or None)`` at every
    published decision about a target, and the step of its closest approach."""
    record, rows = ep["record"], ep.get("agents") or {}
    out = {}
    for agent in record["agents"]:
        decisions = [(int(d["step"]), d.get("level"), d.get("estimated_level"))
                     for d in record["decisions"].get(agent, []) if d.get("target")]
        approach = (rows.get(agent) or {}).get("closest_approach") or {}
        t = approach.get("time")
        out[(roles or {}).get(agent, agent)] = {
            "decisions": decisions,
            "closest_approach_step": None if t is None else round(t / record["dt"]) - 1}
    return out


def estimate_timeline_png(ep: dict[str, Any], path: Path, roles: dict[str, str],
                          title: str = "") -> Path:
    """Figure 8 as a timeline: per walker the level it acted at (line) and its estimates of
    its target (markers, labelled), against its closest approach (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    timeline = estimate_timeline(ep, roles)
    dt = float(ep["record"]["dt"])
    fig, axes = plt.subplots(len(timeline), 1, figsize=(7, 1.6 + 1.3 * len(timeline)),
                             sharex=True, squeeze=False)
    for ax, (who, row) in zip(axes[:, 0], timeline.items(), strict=True):
        steps = [s * dt for s, _, _ in row["decisions"]]
        ax.step(steps, [lv for _, lv, _ in row["decisions"]], where="post",
                label="level acted at")
        seen = None
        for s, _, est in row["decisions"]:
            if est is not None and est != seen:
                ax.plot(s * dt, est, "o", color="C1")
                ax.annotate(f"est. {est}", (s * dt, est), textcoords="offset points",
                            xytext=(3, 4), fontsize=8)
                seen = est
        if row["closest_approach_step"] is not None:
            ax.axvline(row["closest_approach_step"] * dt, ls="--", color="k",
                       label="closest approach")
        ax.set_ylabel(who)
        ax.set_ylim(-0.5, 3.5)
    axes[0, 0].legend(loc="upper left", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    return _save(fig, path, title, 8)


def sequence_share_png(panels: dict[str, list[tuple[str, dict[str, Any]]]], path: Path,
                       title: str = "") -> Path:
    """The paper's-sequence share and the collision rate (Wilson 95 % intervals) of runs side
    by side: one panel per ``{title: [(label, summary.json), ...]}``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
    for ax, (heading, rows) in zip(axes[0], panels.items(), strict=True):
        x = np.arange(len(rows))
        for offset, (name, count) in ((-0.15, ("the paper's sequence", _sequences)),
                                      (0.15, ("collision", _collisions))):
            shares, lows, highs = [], [], []
            for _, summary in rows:
                k, n = count(summary), summary["episodes"]
                lo, hi = wilson_interval(k, n)
                shares.append(k / n)
                lows.append(k / n - lo)
                highs.append(hi - k / n)
            ax.errorbar(x + offset, shares, yerr=[lows, highs], fmt="o", capsize=3,
                        label=name)
        ax.set_xticks(x, [label for label, _ in rows])
        ax.set_ylim(0, 1)
        ax.set_title(heading, fontsize=9)
    axes[0, 0].set_ylabel("share of episodes")
    axes[0, 0].legend(fontsize=8)
    return _save(fig, path, title, 9)


def _save(fig, path: Path, title: str, fontsize: int) -> Path:
    """Title, lay out, write and close ``fig``; returns ``path``."""
    import matplotlib.pyplot as plt

    fig.suptitle(title, fontsize=fontsize)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _sequences(summary: dict[str, Any]) -> int:
    return int(summary["paper_sequence"]["episodes"])


def _collisions(summary: dict[str, Any]) -> int:
    return int(round(summary["metrics"]["collision"]["mean"] * summary["episodes"]))
