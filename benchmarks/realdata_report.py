"""The real-data benchmark's report: the markdown table, the verdict and the path plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .realdata_cases import (
    LIBRARY_TITLES,
    METHOD_TITLES,
    N_OBS,
    N_PRED,
    REALDATA,
    STEP_DT,
    SYNTHETIC,
)


def _keys(report) -> list[tuple[str, str]]:
    keys = [("constant_velocity", "none")]
    for method in ("hmm_level0", "level1"):
        for lib in (SYNTHETIC, REALDATA):
            if any(lib in s["methods"].get(method, {}) for s in report["scenes"].values()):
                keys.append((method, lib))
    return keys


def _entry(scene_report, method, lib):
    return scene_report["methods"].get(method, {}).get(lib)


def format_report(report) -> str:
    scenes = list(report["scenes"])
    keys = _keys(report)
    head = "| method | library | " + " | ".join(scenes) + " | mean |"
    sep = "|---|---|" + "---|" * (len(scenes) + 1)
    lines = [f"ADE / FDE, m ({N_OBS} observed steps, {N_PRED} predicted, {STEP_DT} s per step; "
             f"primitives synthesise {report['protocol']['horizon_frames'] / 100:g} s, then "
             "constant velocity)", "", head, sep]
    for method, lib in keys:
        cells, ades, fdes = [], [], []
        for s in scenes:
            e = _entry(report["scenes"][s], method, lib)
            if e is None or e["ade"] is None:
                cells.append("n/a")
                continue
            cells.append(f"{e['ade']:.2f} / {e['fde']:.2f}")
            ades.append(e["ade"])
            fdes.append(e["fde"])
        mean = f"{np.mean(ades):.2f} / {np.mean(fdes):.2f}" if len(ades) == len(scenes) \
            else "n/a"
        lines.append(f"| {METHOD_TITLES[method]} | {LIBRARY_TITLES[lib]} | "
                     + " | ".join(cells) + f" | {mean} |")
    lines.append("| encounters (cases) | | " + " | ".join(
        f"{report['scenes'][s]['pairs']} ({report['scenes'][s]['cases']})" for s in scenes)
        + " | |")
    lines += ["", "ADE minus constant velocity, m [95 % bootstrap interval]; share of cases "
              "closer than constant velocity", "", head, sep]
    for method, lib in keys[1:]:
        cells = []
        for s in scenes:
            e = _entry(report["scenes"][s], method, lib)
            if e is None or e.get("ade_minus_cv") is None:
                cells.append("n/a")
                continue
            lo, hi = e["ade_minus_cv_ci95"]
            ci = f" [{lo:+.2f}, {hi:+.2f}]" if lo is not None else ""
            cells.append(f"{e['ade_minus_cv']:+.2f}{ci}; {100 * e['closer_than_cv']:.0f} %")
        lines.append(f"| {METHOD_TITLES[method]} | {LIBRARY_TITLES[lib]} | "
                     + " | ".join(cells) + " | |")
    lines += ["", *verdict_lines(report)]
    if report["notes"]:
        lines += ["", "Notes: " + "; ".join(report["notes"]) + "."]
    return "\n".join(lines) + "\n"


def verdict_lines(report) -> list[str]:
    """Where each HMM prediction beats constant velocity on ADE (the 95 % interval of the
    paired difference below zero), where it loses (above zero) and where it is a tie."""
    out = []
    for method, lib in _keys(report)[1:]:
        better, worse, tie = [], [], []
        for s, sr in report["scenes"].items():
            e = _entry(sr, method, lib)
            if e is None or e.get("ade_minus_cv") is None:
                continue
            lo, hi = e["ade_minus_cv_ci95"]
            if hi is not None and hi < 0:
                better.append(s)
            elif lo is not None and lo > 0:
                worse.append(s)
            else:
                tie.append(s)
        parts = [f"beats constant velocity on {', '.join(better)}" if better else
                 "beats constant velocity on no scene"]
        if worse:
            parts.append(f"is worse on {', '.join(worse)}")
        if tie:
            parts.append(f"no clear difference on {', '.join(tie)}")
        out.append(f"- {METHOD_TITLES[method]}, {LIBRARY_TITLES[lib]} library: "
                   + "; ".join(parts) + ".")
    return out


def plot_cases(path: Path, scene: str, cases, preds, errors, n: int):
    """Up to ``n`` cases, chosen at quantiles of the constant-velocity error (typical to hard,
    not the ones that flatter a method), their real and predicted paths; the file written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cv = errors[("constant_velocity", "none")].mean(axis=1)
    order = np.argsort(cv)
    quantiles = np.linspace(0.25, 0.95, n) if n > 1 else np.array([0.5])
    picks = list(dict.fromkeys(int(order[int(q * (len(order) - 1))]) for q in quantiles))
    styles = {("constant_velocity", "none"): ("tab:gray", "--"),
              ("hmm_level0", SYNTHETIC): ("tab:blue", "-"),
              ("hmm_level0", REALDATA): ("tab:cyan", "-"),
              ("level1", SYNTHETIC): ("tab:red", "-"),
              ("level1", REALDATA): ("tab:orange", "-")}
    fig, axes = plt.subplots(1, len(picks), figsize=(4.2 * len(picks), 4.4), squeeze=False)
    for ax, i in zip(axes[0], picks, strict=True):
        c = cases[i]
        obs, fut = c.positions[:, :N_OBS], c.positions[:, N_OBS:]
        ax.plot(*obs[0].T, "k.-", label="partner, observed")
        ax.plot(*np.vstack([obs[0, -1:], fut[0]]).T, "g.-", label="partner, real future")
        other = c.positions[1]
        ax.plot(*other[np.isfinite(other[:, 0])].T, ".:", color="0.6", label="observer")
        for key, pred in preds.items():
            colour, ls = styles.get(key, ("k", "-"))
            lib = "" if key[1] == "none" else f" ({LIBRARY_TITLES[key[1]]})"
            ax.plot(*np.vstack([obs[0, -1:], pred[i]]).T, ls, color=colour, lw=1.2,
                    label=f"{METHOD_TITLES[key[0]]}{lib}")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{c.source} {c.ids[0]} (vs {c.ids[1]}): CV ADE {cv[i]:.2f} m",
                     fontsize=9)
        ax.set_xlabel("x, m")
    axes[0, 0].set_ylabel("y, m")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle(f"{scene}: predicted versus real paths (8 observed, 12 predicted steps)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.12, 1, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

