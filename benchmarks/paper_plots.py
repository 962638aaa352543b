"""The paper's figures from a ``paper`` directory: trajectories and the level-table heat map."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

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
    return out
