"""Tables of the field protocol's ``realdata.json``: the markdown tables the command prints, and
the README's real-pedestrian table.

``python -m benchmarks.realdata_field_tables OUT/realdata.json [--readme]`` prints them from a
saved report.
"""

from __future__ import annotations

from .realdata_field import SUBSETS

README_SCENES = ("eth", "hotel", "univ", "zara1")
README_BASELINES = (
    ("constant_velocity", "constant velocity"),
    ("constant_velocity_mean4", "mean velocity of the last 4 steps"),
    ("orca", "ORCA among people moving at constant velocity"),
)
PRIMITIVE_PREFIXES = ("hmm_", "window_primitives")


def format_field_table(report: dict) -> str:
    """Markdown: ADE / FDE (m) per method and scene, one table per subset, with windows and
    people per cell."""
    names = list(report["scenes"])
    lines = []
    for subset in SUBSETS:
        present = [s for s in names if subset in report["scenes"][s]]
        if not present:
            continue
        lines += [f"**{subset}** (ADE / FDE, m; [95 % interval of ADE])", "",
                  "| method | " + " | ".join(present) + " |",
                  "|---|" + "---|" * len(present)]
        methods = list(dict.fromkeys(m for s in present
                                     for m in report["scenes"][s][subset]["methods"]))
        for method in methods:
            row = []
            for s in present:
                m = report["scenes"][s][subset]["methods"].get(method)
                if not m or m["ade"] is None:
                    row.append("-")
                    continue
                text = f"{m['ade']:.2f} / {m['fde']:.2f}"
                if m.get("ade_ci95"):  # the mean over scenes has none
                    text += f" [{m['ade_ci95'][0]:.2f}, {m['ade_ci95'][1]:.2f}]"
                row.append(text)
            lines.append(f"| {method} | " + " | ".join(row) + " |")
        lines.append("| windows (people) | " + " | ".join(
            f"{report['scenes'][s][subset]['n_windows']} "
            f"({report['scenes'][s][subset]['n_people']})" for s in present) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def best_primitive_method(report: dict) -> str | None:
    """The primitive-based method (HMM or window primitives) of lowest mean ADE over the
    scenes on ``interacting``."""
    methods = report["scenes"].get("mean", {}).get("interacting", {}).get("methods", {})
    ranked = sorted((m["ade"], name) for name, m in methods.items()
                    if name.startswith(PRIMITIVE_PREFIXES) and m["ade"] is not None)
    return ranked[0][1] if ranked else None


def readme_table(report: dict) -> str:
    """The README's table: ADE on ``all`` / on ``interacting`` windows per scene for the
    baselines and the best primitive-based method, with its paired difference to constant
    velocity on ``interacting`` (m, 95 % interval)."""
    scenes = [s for s in README_SCENES if s in report["scenes"]]
    rows = list(README_BASELINES)
    best = best_primitive_method(report)
    if best:
        rows.append((best, f"best primitive-based: `{best}`"))
    lines = ["| method | " + " | ".join(scenes) + " |", "|---|" + "---|" * len(scenes)]
    for method, label in rows:
        cells = []
        for s in scenes:
            a = report["scenes"][s]["all"]["methods"].get(method)
            i = report["scenes"][s]["interacting"]["methods"].get(method)
            if not a or not i or a["ade"] is None or i["ade"] is None:
                cells.append("-")
                continue
            cells.append(f"{a['ade']:.2f} / {i['ade']:.2f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if best:
        cells = []
        for s in scenes:
            m = report["scenes"][s]["interacting"]["methods"][best]
            lo, hi = m["ade_minus_cv_ci95"]
            cells.append(f"{m['ade_minus_cv']:+.3f} [{lo:+.3f}, {hi:+.3f}]")
        lines.append("| its `interacting` ADE minus constant velocity [95 %] | "
                     + " | ".join(cells) + " |")
    lines.append("| windows: all / interacting | " + " | ".join(
        f"{report['scenes'][s]['all']['n_windows']} / "
        f"{report['scenes'][s]['interacting']['n_windows']}" for s in scenes) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    """Print the tables of a saved field-protocol ``realdata.json``."""
    import argparse
    import json
    import sys

    parser = argparse.ArgumentParser(prog="python -m benchmarks.realdata_field_tables",
                                     description=main.__doc__)
    parser.add_argument("report", metavar="REALDATA_JSON")
    parser.add_argument("--readme", action="store_true", help="the README's table only")
    args = parser.parse_args(argv)
    with open(args.report, encoding="utf-8") as fh:
        report = json.load(fh)
    sys.stdout.write(readme_table(report) if args.readme else format_field_table(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
