"""The perf targets, each beside its baseline, the text report and ``perf.png``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

TARGETS = {
    "kernel_vs_hmmlearn": ">= 50x faster than the hmmlearn score loop",
    "kernel_vs_gemm": "<= 3x the emission GEMM",
    "startup": "< 0.6 s (fresh process, imports + library load)",
    "decision_median": "<= 5 ms",
    "decision_p95": "<= 15 ms",
    "episode_six_agents": ">= 10x faster than real time",
    "episode_circle_20": ">= 2x faster than real time",
    "env_vs_mpe": ">= 2x MPE simple_spread steps/s at 3, 6 and 20 agents",
    "env_cost_100_over_6": "<= 25x",
    "vector_vs_supersuit": ">= 10x SuperSuit's vectorised parallel env, 64 worlds x 6 walkers",
    "vector_vs_mpe": ">= 5x MPE2 simple_spread at equal walker count",
    "library_build": "<= 60 s",
    "obstacles_step_cost": "<= 1.3x the same crowd without obstacles (20 walkers, 10 boxes)",
}


def _target(name: str, value: float, unit: str, baseline: str | None,
            baseline_value: float | None, ratio: float | None, met: bool | None,
            note: str = "") -> dict[str, Any]:
    return {"name": name, "value": value, "unit": unit, "baseline": baseline,
            "baseline_value": baseline_value, "ratio": ratio, "target": TARGETS.get(name),
            "met": met, "note": note}


def plot(result: dict[str, Any], path: Path) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    sc = result.get("scaling") or {}
    rows = [r for r in sc.get("by_primitives", []) if r["median_ms"] is not None]
    if rows:
        axes[0].plot([r["n_primitives"] for r in rows], [r["median_ms"] for r in rows], "o-")
        axes[0].set_xscale("log", base=2)
    axes[0].set(xlabel="primitives in the library", ylabel="median decision time, ms",
                title="level-2 decision vs library size (six_agents)")
    rows = [r for r in sc.get("by_level", []) if r["median_ms"] is not None]
    if rows:
        axes[1].plot([r["level"] for r in rows], [r["median_ms"] for r in rows], "o-")
        axes[1].set_xticks([r["level"] for r in rows])
    axes[1].set(xlabel="recursion level", ylabel="median decision time, ms",
                title="decision vs level (200 primitives)")
    env = result.get("env") or {}
    growth = env.get("growth") or []
    if growth:
        axes[2].loglog([g["n"] for g in growth], [g["step_ms"] for g in growth], "o-",
                       label="recursive_crowd step")
        ns = np.array([g["n"] for g in growth], dtype=float)
        ref = growth[0]["step_ms"] * ns / ns[0]
        axes[2].loglog(ns, ref, ":", color="grey", label="linear in walkers")
        axes[2].legend()
    axes[2].set(xlabel="walkers", ylabel="ms per env step", title="environment step cost")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    mach = result.get("machine", {})
    fig.suptitle(f"{mach.get('cpu')}, nproc {mach.get('nproc')}, kernels "
                 f"{mach.get('kernel_backend')}, load {result.get('load_average_start')}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def targets(res: dict[str, Any]) -> list[dict[str, Any]]:
    out = []
    k = res.get("kernel")
    if k:
        med = k["median_ms"]
        out.append(_target("kernel_vs_hmmlearn", med["forward"], "ms", "hmmlearn score loop",
                           med["hmmlearn_loop"], k["hmmlearn_over_forward"],
                           k["hmmlearn_over_forward"] >= 50))
        out.append(_target("kernel_vs_gemm", med["forward"], "ms", "emission GEMM",
                           med["emission_gemm"], k["forward_over_gemm"],
                           k["forward_over_gemm"] <= 3))
    s = res.get("startup")
    if s:
        out.append(_target("startup", s["imports_and_library_s"], "s", "bare import numpy",
                           s["bare_numpy_s"], s["imports_and_library_s"] / s["bare_numpy_s"],
                           s["imports_and_library_s"] < 0.6
                           and "hmmlearn" not in s["heavy_modules_imported"],
                           f"heavy modules imported: {s['heavy_modules_imported']}"))
    d = res.get("decision")
    if d and "median_ms" in d:
        ratio = d.get("hmmlearn_over_fast")
        out.append(_target("decision_median", d["median_ms"], "ms",
                           "same decision with hmmlearn scoring", d.get("hmmlearn_median_ms"),
                           ratio, d["median_ms"] <= 5,
                           f"{d['responding_decisions']} decisions ("
                           + ", ".join(f"{v['decisions']} with {n} recognition(s): "
                                       f"median {v['median_ms']:.2f} ms"
                                       for n, v in d.get("by_recognitions", {}).items())
                           + f"); hmmlearn on {d.get('compared')} of them; same decision: "
                           f"{d.get('same_decision')}"))
        out.append(_target("decision_p95", d["p95_ms"], "ms", None, None, None,
                           d["p95_ms"] <= 15))
    o = res.get("obstacles")
    if o:
        sp = o["steps_per_s"]
        out.append(_target("obstacles_step_cost", 1e3 / sp["with"], "ms/step",
                           "same crowd without obstacles", 1e3 / sp["without"], o["cost_ratio"],
                           o["cost_ratio"] <= 1.3,
                           f"{o['n_walkers']} walkers, {o['n_obstacles']} obstacles"))
    e = res.get("episodes")
    if e:
        for key, name, need in (("six_agents", "episode_six_agents", 10),
                                ("circle_20", "episode_circle_20", 2)):
            r = e[key]
            out.append(_target(name, r["median_wall_s"], "s wall", "real time (simulated s)",
                               r["median_simulated_s"], r["median_realtime_factor"],
                               r["median_realtime_factor"] >= need,
                               f"CPU-time factor {r['median_cpu_realtime_factor']:.1f}x"))
    v = res.get("env")
    if v and "rows" in v:
        ratios = [r["ratio_vs_mpe"] for r in v["rows"]]
        ok = all(r is not None and r >= 2 for r in ratios)
        out.append(_target("env_vs_mpe", min((r for r in ratios if r is not None),
                                             default=float("nan")), "x (worst)",
                           "MPE simple_spread", None, None, ok,
                           ", ".join(f"{r['n']}: {r['ratio_vs_mpe']:.2f}x"
                                     if r["ratio_vs_mpe"] is not None else f"{r['n']}: n/a"
                                     for r in v["rows"])))
        out.append(_target("env_cost_100_over_6", v["cost_100_over_6"], "x",
                           "step cost at 6 walkers", None, v["cost_100_over_6"],
                           v["cost_100_over_6"] <= 25))
    b = res.get("vector")
    if b:
        rates = b["walker_steps_per_s"]
        # The targets are set for 64 worlds of 6 walkers; a quick run's smaller batch is shown
        # but not judged.
        judged = (b["settings"]["worlds"], b["settings"]["walkers"]) == (64, 6)
        for name, key, need, base in (("vector_vs_supersuit", "ratio_vs_supersuit", 10,
                                       "supersuit"),
                                      ("vector_vs_mpe", "ratio_vs_mpe", 5, b["mpe_baseline"])):
            ratio = b[key]
            out.append(_target(name, rates["batched"], "walker-steps/s", base,
                               rates.get(base) if base else None, ratio,
                               None if ratio is None or not judged else ratio >= need,
                               f"{b['settings']['worlds']} worlds x "
                               f"{b['settings']['walkers']} walkers"))
    lib = res.get("library")
    if lib:
        out.append(_target("library_build", lib["wall_s"], "s", "60 s budget", 60.0,
                           lib["wall_s"] / 60.0,
                           lib["wall_s"] <= 60 if lib["n_primitives"] >= 200 else None,
                           f"{lib['n_primitives']} primitives"))
    return out


def format_report(res: dict[str, Any]) -> str:
    m = res["machine"]
    lines = [f"machine: {m['cpu']}, nproc {m['nproc']}, python {m['python']}, numpy "
             f"{m['numpy']}, numba {m['numba']}, kernels: {m['kernel_backend']}; BLAS "
             f"{m['blas_threads']}",
             f"load average at start {res['load_average_start']}, at end "
             f"{res['load_average_end']}; {'quick' if res['quick'] else 'full'} run, "
             f"{res['elapsed_s']:.0f} s"]
    k = res.get("kernel")
    if k:
        med, cpu = k["median_ms"], k["median_cpu_ms"]
        lines += ["", f"recognition kernel, {k['library']['n_primitives']} primitives, "
                  f"100-frame 26-dim window (load {k['load_average']}):",
                  f"  {'':32}{'wall ms':>10}{'cpu ms':>10}"]
        for key, label in (("forward", f"forward_loglik ({k['backend']})"),
                           ("forward_numpy", "forward_loglik (numpy path)"),
                           ("emission_gemm", "emission GEMM (floor)"),
                           ("hmmlearn_loop", "hmmlearn score loop"),
                           ("viterbi_all", "viterbi_all"),
                           ("recognise_level1", "recognise, level-1 sequence"),
                           ("recognise_level1_numpy", "recognise, level-1 (numpy)"),
                           ("forward_level1", "forward_loglik, level-1 seq.")):
            if key in med:
                lines.append(f"  {label:32}{med[key]:10.3f}{cpu[key]:10.3f}")
        lines.append(f"  forward = {k['forward_over_gemm']:.2f}x GEMM; hmmlearn loop = "
                     f"{k['hmmlearn_over_forward']:.0f}x forward; max rel diff vs hmmlearn "
                     f"{k['forward_vs_hmmlearn_max_rel_diff']:.1e}")
    pa = res.get("partners")
    if pa:
        lines += ["", f"decision time against partners, {pa['policy']} in circles of "
                  + ", ".join(str(r["walkers"]) for r in pa["by_circle"])
                  + f" walkers (load {pa['load_average']}):",
                  f"  {'partners':>10}{'decisions':>11}{'median ms':>11}{'p95 ms':>10}"]
        lines += [f"  {r['partners']:>10}{r['decisions']:>11}{r['median_ms']:>11.2f}"
                  f"{r['p95_ms']:>10.2f}" for r in pa["by_partners"]]
    lines += ["", "| target | value | baseline | ratio | goal | met |",
              "|---|---:|---:|---:|---|---|"]
    for t in res["targets"]:
        base = "" if t["baseline_value"] is None else f"{t['baseline_value']:.4g} "
        base += f"({t['baseline']})" if t["baseline"] else ""
        ratio = "" if t["ratio"] is None else f"{t['ratio']:.3g}"
        met = {True: "yes", False: "**no**", None: "n/a"}[t["met"]]
        lines.append(f"| {t['name']} | {t['value']:.4g} {t['unit']} | {base} | {ratio} | "
                     f"{t['target']} | {met} |")
        if t["note"]:
            lines[-1] = lines[-1][:-1] + f" {t['note']} |"
    return "\n".join(lines)
