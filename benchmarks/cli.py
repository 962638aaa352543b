"""``recursive-crowd-bench``: run, compare, the paper's experiments, and plots.

    recursive-crowd-bench run --scenario head_on --policies level:1,straight --episodes 20
    recursive-crowd-bench compare --scenario head_on --policies orca --policies social_force
    recursive-crowd-bench paper                      # section 5 of the paper, 20 episodes each
    recursive-crowd-bench plot results/paper-...     # the plots again from saved results
    recursive-crowd-bench run --resume DIR           # finish an interrupted run
    recursive-crowd-bench perf [--quick] [--out DIR] # the speed targets, perf.json + perf.png
    recursive-crowd-bench realdata --data DIR        # predicting real pedestrians (ETH/UCY)

Bad arguments end with one line on stderr and exit status 2 before any work; Ctrl-C keeps
every finished episode and exits 130; a run with episodes lost to dead workers exits 1.
"""

from __future__ import annotations

import os

# One episode per process is the unit of parallelism; BLAS threads inside each would only
# oversubscribe the cores (and workers of every backend then compute with the same threads).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from policies.argtypes import OneLineParser, positive_int  # noqa: E402

PROG = "recursive-crowd-bench"
DEFAULT_EPISODES = 20
PAPER_EPISODES = 10  # 33 runs x 10 episodes: about 5 minutes on 2 cores (measured)





def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _scenario_arg(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = json.loads(value)
    except ValueError:
        parsed = value
    return key.strip(), parsed


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog=PROG, description="Benchmark crowd policies on recursive_crowd_env: seeded "
        "episodes, metrics with bootstrap 95 % intervals, the paper's experiments, plots.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)

    def common(p, episodes_help: str):
        p.add_argument("--episodes", type=positive_int, default=None, metavar="N",
                       help=episodes_help)
        p.add_argument("--seed", type=_int, default=None, metavar="S",
                       help="run seed (default 0); episode i uses SeedSequence(S).spawn(N)[i]")
        p.add_argument("--max-cycles", type=positive_int, default=None, metavar="M",
                       help="episode time limit in steps of 0.01 s (default: the "
                            "environment's, 2000)")
        p.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="results directory (default: results/<command>-<time>)")
        p.add_argument("--resume", type=Path, default=None, metavar="DIR",
                       help="finish an interrupted run in DIR without repeating finished "
                            "episodes (its config.json gives everything else)")
        p.add_argument("--workers", type=positive_int, default=None, metavar="W",
                       help="parallel worker processes (default: all CPUs; 1 = in this "
                            "process)")
        p.add_argument("--backend", choices=("process", "ray"), default="process",
                       help="where episodes run: local processes (default) or Ray")
        p.add_argument("--address", default=None, metavar="ADDR",
                       help="Ray cluster address (default: start a local Ray)")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
        p.add_argument("--plot-episodes", type=_int, default=2, metavar="K",
                       help="trajectory plots per run (default 2: the first episode and the "
                            "first with the other collision outcome)")

    def scenario_args(p):
        p.add_argument("--scenario-arg", type=_scenario_arg, action="append", default=[],
                       metavar="KEY=VALUE",
                       help="scenario parameter (repeatable); VALUE is JSON if it parses "
                            "(n_agents=20, speed_range=[0.9,1.1]), else a string")

    spec_help = ("comma-separated policies, one per agent in agent order or one for all: "
                 "straight, level:K (0-4), estimating, estimating:bayes, social_force, orca, "
                 "learned:PATH, module:callable")
    run = sub.add_parser("run", help="one scenario, one SPEC, N seeded episodes",
                         description="Play N seeded episodes of one scenario with one "
                         "assignment of policies and summarise them.")
    run.add_argument("--scenario", metavar="NAME", help="scenario name (head_on, crossing, "
                     "paper_case1, six_agents, circle, random, custom)")
    scenario_args(run)
    run.add_argument("--policies", metavar="SPEC", help=spec_help)
    common(run, f"episodes (default {DEFAULT_EPISODES})")

    compare = sub.add_parser("compare", help="several SPECs on the same scenarios and seeds",
                             description="Run every SPEC on every scenario with the same "
                             "seeds; one table (compare.md, compare.json). A SPEC with "
                             "different entries per agent is a mixed crowd, reported per "
                             "policy too.")
    compare.add_argument("--scenario", metavar="NAME", action="append", default=[],
                         help="scenario (repeatable)")
    scenario_args(compare)
    compare.add_argument("--policies", metavar="SPEC", action="append", default=[],
                         help=spec_help + " (repeatable)")
    common(compare, f"episodes per scenario and SPEC (default {DEFAULT_EPISODES})")

    paper = sub.add_parser("paper", help="every experiment of the paper's section 5",
                           description="The paper's section 5: the 5.1 cases, the 5 x 5 level "
                           "table, the pairs of Figure 7, the 5.3 estimation pair (symmetric "
                           "and asymmetric) and both six-walker cases, beside the outcomes "
                           "the paper reports; tables in paper.md, plots in plots/.")
    paper.add_argument("--only", default=None, metavar="GROUPS",
                       help="comma-separated subset of: cases, levels, figure7, estimation, "
                            "six (default: all)")
    common(paper, f"episodes per run (default {PAPER_EPISODES}: 33 runs, about 5 minutes on 2 "
                  "cores; 50 or 100 for the full figures)")

    plot = sub.add_parser("plot", help="the plots again from saved results",
                          description="Redraw the plots of a run, compare or paper directory.")
    plot.add_argument("directory", type=Path, metavar="DIR")
    plot.add_argument("--plot-episodes", type=_int, default=2, metavar="K",
                      help="trajectory plots per run (default 2)")

    from . import perf as perf_module

    perf = sub.add_parser("perf", help="speed targets: kernels, start-up, decisions, episodes, "
                          "environment, library build",
                          description="Time the recognition kernel, start-up, level-2 "
                          "decisions, whole episodes, the environment and the library build, "
                          "each beside a baseline timed in the same run; perf.json and "
                          "perf.png in --out.")
    perf_module.add_arguments(perf)

    realdata = sub.add_parser("realdata", help="predicting real pedestrians (ETH/UCY)",
                              description="Predict real people, leave one scene out: constant "
                              "velocity, level-0 HMM and level-1 predictions, ADE/FDE per "
                              "scene.")
    try:
        from . import realdata as realdata_module
    except ImportError as exc:  # the module is optional: fail when the command is used
        realdata.set_defaults(realdata_missing=str(exc))
        realdata.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    else:
        realdata_module.add_arguments(realdata)
    return parser


def fail(message: str, code: int = 2):
    sys.stderr.write(f"{PROG}: error: {' '.join(message.split())}\n")
    raise SystemExit(code)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    from .harness import BenchmarkError

    try:
        if args.command == "plot":
            return _plot(args)
        if args.command == "perf":
            from .perf import main_from_args

            return main_from_args(args)
        if args.command == "realdata":
            missing = getattr(args, "realdata_missing", None)
            if missing:
                fail(f"realdata needs the module benchmarks.realdata, which cannot be imported "
                     f"({missing})")
            from .realdata import run as run_realdata

            return run_realdata(args)
        return {"run": _run, "compare": _compare, "paper": _paper}[args.command](args, argv)
    except BenchmarkError as exc:
        fail(str(exc))
    except BrokenPipeError:  # e.g. piped into head: the reader has what it wanted
        sys.stderr.close()
        return 0


# -- shared pieces ----------------------------------------------------------------------------

def _check_backend(args) -> None:
    if args.backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            fail("--backend ray needs Ray: pip install 'recursive-crowd[ray]'")
    elif args.address:
        fail("--address is only for --backend ray")


def _workers(args, pending: int) -> int:
    if args.workers is not None:
        return args.workers
    return max(1, min(os.cpu_count() or 1, pending))


def _default_out(command: str, tag: str = "") -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("results") / (f"{command}-{tag}-{stamp}" if tag else f"{command}-{stamp}")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")[:60] or "run"


def _resume_config(args, command: str) -> dict[str, Any]:
    from .harness import BenchmarkError, read_json

    path = args.resume / "config.json"
    if not path.exists():
        raise BenchmarkError(f"--resume {args.resume}: no config.json there")
    try:
        config = read_json(path)
    except ValueError as exc:
        raise BenchmarkError(f"--resume {args.resume}: unreadable config.json ({exc})") from None
    if config.get("command") != command:
        raise BenchmarkError(f"--resume {args.resume}: it holds a {config.get('command')!r} "
                             f"run; use {PROG} {config.get('command')} --resume "
                             f"{args.resume}")
    for name in ("scenario", "policies", "scenario_arg", "only", "out", "seed", "max_cycles"):
        value = getattr(args, name, None)
        if value not in (None, [], ""):
            raise BenchmarkError(f"--resume takes its settings from {path}; drop "
                                 f"--{name.replace('_', '-')}")
    return config


def _execute(args, states, command: str, top: Path) -> int:
    """Play the missing episodes; the number lost to dead workers. Ctrl-C exits 130."""
    from .harness import Interrupted, execute

    pending = sum(s.spec.episodes - len(s.episodes) for s in states)
    workers = _workers(args, pending)
    try:
        execute(states, workers=workers, backend=args.backend, address=args.address,
                progress=not args.no_progress, desc=command)
    except Interrupted as exc:
        sys.stderr.write(f"\n{PROG}: interrupted: {exc.done} of {exc.total} episodes saved; "
                         f"finish with: {PROG} {command} --resume {top}\n")
        raise SystemExit(130) from None
    return sum(len(s.lost) for s in states)


def _finish(lost: int, states, command: str, top: Path) -> int:
    errors = sum(len(s.summary["errors"]) for s in states)
    if errors:
        sys.stderr.write(f"{PROG}: warning: {errors} episode(s) ended by an exception; "
                         "tracebacks are in episodes.jsonl (see 'error' in the summary)\n")
    if lost:
        sys.stderr.write(f"{PROG}: {lost} episode(s) were not saved (dead workers); finish "
                         f"with: {PROG} {command} --resume {top}\n")
        return 1
    return 0


# -- run ----------------------------------------------------------------------------------------

def _run(args, argv) -> int:
    from . import harness
    from .harness import RunSpec, summary_markdown

    _check_backend(args)
    if args.resume:
        config = _resume_config(args, "run")
        spec = RunSpec.from_dict(config)
        if args.episodes is not None:
            spec = RunSpec.from_dict({**spec.to_dict(), "episodes": args.episodes})
            config = {**config, "episodes": args.episodes}
        out = args.resume
        entries = harness.check_run(spec)
        state = harness.prepare(spec, out, entries, config=config, resume=True)
    else:
        if not args.scenario:
            fail("run needs --scenario NAME (or --resume DIR)")
        if not args.policies:
            fail("run needs --policies SPEC (or --resume DIR)")
        spec = RunSpec(scenario=args.scenario, policies=args.policies,
                       episodes=args.episodes or DEFAULT_EPISODES, seed=args.seed or 0,
                       scenario_args=dict(args.scenario_arg), max_cycles=args.max_cycles)
        out = args.out or _default_out("run", _slug(args.scenario))
        harness.check_fresh(out)
        entries = harness.check_run(spec)
        config = harness.run_config(spec, entries, harness.provenance([PROG, *argv]))
        state = harness.prepare(spec, out, entries, config=config)
    lost = _execute(args, [state], "run", out)
    # The terminal gets the tables; summary.md has the definitions too.
    print(summary_markdown(state.summary).split("\n## Definitions")[0].rstrip())
    print(f"\nresults: {out}")
    if not args.no_plots:
        from .plots import plot_run

        for path in plot_run(out, n_episodes=args.plot_episodes):
            print(f"plot: {path}")
    return _finish(lost, [state], "run", out)


# -- compare ------------------------------------------------------------------------------------

def _compare(args, argv) -> int:
    from . import harness
    from .harness import RunSpec

    _check_backend(args)
    if args.resume:
        config = _resume_config(args, "compare")
        out = args.resume
        states = []
        for rel in config["runs"]:
            sub = harness.read_json(out / rel / "config.json")
            spec = RunSpec.from_dict(sub)
            if args.episodes is not None:
                spec = RunSpec.from_dict({**spec.to_dict(), "episodes": args.episodes})
                sub = {**sub, "episodes": args.episodes}
            entries = harness.check_run(spec)
            states.append(harness.prepare(spec, out / rel, entries, config=sub, resume=True))
        if args.episodes is not None:
            config = {**config, "episodes": args.episodes}
            harness.write_json(out / "config.json", config)
    else:
        if not args.scenario:
            fail("compare needs at least one --scenario NAME")
        if not args.policies:
            fail("compare needs at least one --policies SPEC")
        episodes, seed = args.episodes or DEFAULT_EPISODES, args.seed or 0
        out = args.out or _default_out("compare")
        harness.check_fresh(out)
        prov = harness.provenance([PROG, *argv])
        plans = []
        for scenario in args.scenario:
            for policies in args.policies:
                spec = RunSpec(scenario=scenario, policies=policies, episodes=episodes,
                               seed=seed, scenario_args=dict(args.scenario_arg),
                               max_cycles=args.max_cycles, label=f"{scenario} · {policies}")
                plans.append((spec, harness.check_run(spec)))
        runs = []
        states = []
        for k, (spec, entries) in enumerate(plans):
            rel = f"runs/{k:02d}-{_slug(spec.scenario)}-{_slug(spec.policies)}"
            runs.append(rel)
            config = harness.run_config(spec, entries, prov, command="compare-run")
            states.append(harness.prepare(spec, out / rel, entries, config=config))
        config = {"command": "compare", "scenarios": args.scenario, "policies": args.policies,
                  "scenario_args": dict(args.scenario_arg), "episodes": episodes,
                  "seed": seed, "max_cycles": args.max_cycles, "runs": runs, **prov}
        harness.write_json(out / "config.json", config)
    lost = _execute(args, states, "compare", out)
    text, data = compare_report(states)
    (out / "compare.md").write_text(text + "\n")
    harness.write_json(out / "compare.json", data)
    print(text.split("\n## Definitions")[0].rstrip())
    print(f"\nresults: {out}")
    if not args.no_plots:
        from .plots import plot_compare

        for path in plot_compare(out, n_episodes=args.plot_episodes):
            print(f"plot: {path}")
    return _finish(lost, states, "compare", out)


def compare_report(states) -> tuple[str, dict[str, Any]]:
    """The compare table (markdown) and ``compare.json`` from finished runs."""
    from .harness import SEQUENCE_DEFINITION, SUMMARY_METRICS, TABLE_METRICS, YIELD_DEFINITION
    from .metrics import METRIC_DEFINITIONS, format_table

    rows = [(s.spec.label or s.spec.name, s.summary["metrics"]) for s in states]
    first = states[0].summary
    lines = [f"# Compare: {first['episodes_planned']} episodes per row, seed {first['seed']}",
             "", format_table(rows, TABLE_METRICS)]
    mixed = [s for s in states if len(s.summary["per_policy"]) > 1]
    if mixed:
        per = [(f"{s.spec.label} · `{name}`", row) for s in mixed
               for name, row in s.summary["per_policy"].items()]
        lines += ["", "## Mixed crowds, per policy", "",
                  format_table(per, ("success", "collisions_per_agent"))]
    two = [s for s in states if len(s.summary["per_agent"]) == 2]
    if two:
        lines += ["", "## Who yielded (two-walker scenarios)", "",
                  "| | walker_0 yielded | walker_1 yielded | patterns | the paper's sequence |",
                  "|---|---|---|---|---|"]
        for s in two:
            cells = []
            for row in s.summary["per_agent"].values():
                y = row["yielded"]
                cells.append("-" if y is None else f"{y['mean']:.2f}")
            patterns = ", ".join(f"{p}: {n}" for p, n in s.summary["yield_patterns"].items())
            sequence = s.summary.get("paper_sequence")
            seq = "-" if sequence is None else str(sequence["episodes"])
            lines.append(f"| {s.spec.label} | {cells[0]} | {cells[1]} | {patterns} | {seq} |")
    lines += ["", "## Definitions", "", f"- **yielded**: {YIELD_DEFINITION}"]
    if two:
        lines += [f"- **the paper's sequence**: {SEQUENCE_DEFINITION}"]
    lines += [f"- **{name}**: {METRIC_DEFINITIONS[name]}" for name in SUMMARY_METRICS
              if name in METRIC_DEFINITIONS]
    lines += ["", "Cells read mean [95 % bootstrap interval over episodes]."]
    data = {"rows": [{"label": s.spec.label, "scenario": s.spec.scenario,
                      "policies": s.spec.policies, "directory": str(s.directory),
                      "summary": s.summary} for s in states]}
    return "\n".join(lines), data


# -- paper --------------------------------------------------------------------------------------

def _paper(args, argv) -> int:
    from . import harness, paper

    _check_backend(args)
    if args.resume:
        config = _resume_config(args, "paper")
        out = args.resume
        episodes = args.episodes or config["episodes"]
        groups = config["groups"]
        plan = paper.plan(episodes=episodes, seed=config["seed"],
                          max_cycles=config.get("max_cycles"), groups=groups)
        if args.episodes is not None:
            config = {**config, "episodes": args.episodes}
            harness.write_json(out / "config.json", config)
        prov = {k: config[k] for k in ("argv", "version", "git_commit", "git_dirty",
                                       "versions", "created") if k in config}
    else:
        groups = paper.parse_groups(args.only)
        episodes, seed = args.episodes or PAPER_EPISODES, args.seed or 0
        out = args.out or _default_out("paper")
        harness.check_fresh(out)
        plan = paper.plan(episodes=episodes, seed=seed, max_cycles=args.max_cycles,
                          groups=groups)
        prov = harness.provenance([PROG, *argv])
    checked = [(key, spec, harness.check_run(spec)) for key, spec in plan.runs.items()]
    states = []
    for key, spec, entries in checked:
        directory = out / "runs" / key
        resume = bool(args.resume) and (directory / "config.json").exists()
        config = harness.run_config(spec, entries, prov, command="paper-run")
        states.append(harness.prepare(spec, directory, entries, config=config, resume=resume))
    if not args.resume:
        harness.write_json(out / "config.json", {
            "command": "paper", "episodes": episodes, "seed": seed,
            "max_cycles": args.max_cycles, "groups": groups,
            "runs": {key: f"runs/{key}" for key in plan.runs}, **prov})
    lost = _execute(args, states, "paper", out)
    summaries = {s.directory.name: s.summary for s in states}
    text, data = paper.report(plan, summaries)
    (out / "paper.md").write_text(text + "\n")
    harness.write_json(out / "paper.json", data)
    print(text.split("\n## Definitions")[0].rstrip())
    print(f"\nresults: {out}")
    if not args.no_plots:
        for path in paper.plot_paper(out, n_episodes=args.plot_episodes):
            print(f"plot: {path}")
    return _finish(lost, states, "paper", out)


# -- plot ---------------------------------------------------------------------------------------

def _plot(args) -> int:
    from .harness import BenchmarkError
    from .plots import plot_directory

    if not (args.directory / "config.json").exists():
        raise BenchmarkError(f"{args.directory}: no config.json; not a results directory")
    paths = plot_directory(args.directory, n_episodes=args.plot_episodes)
    for path in paths:
        print(f"plot: {path}")
    if not paths:
        sys.stderr.write(f"{PROG}: nothing to plot in {args.directory} (no finished "
                         "episodes)\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
