"""The commands of ``recursive-crowd-bench`` that play episodes (run, compare, paper, ablate)
and plot.

Each takes the parsed arguments and returns the exit status; a bad argument raises
:class:`~benchmarks.runspec.BenchmarkError`, which the CLI prints as one line with status 2.
"""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path
from typing import Any

from .runspec import BenchmarkError

PROG = "recursive-crowd-bench"
DEFAULT_EPISODES = 20
PAPER_EPISODES = 10


# -- shared pieces ----------------------------------------------------------------------------

def _check_backend(args) -> None:
    if args.backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise BenchmarkError("--backend ray needs Ray: pip install "
                                 "'recursive-crowd[ray]'") from None
    elif args.address:
        raise BenchmarkError("--address is only for --backend ray")


def _workers(args, pending: int) -> int:
    if args.workers is not None:
        return args.workers
    return max(1, min(os.cpu_count() or 1, pending))


def _default_out(command: str, tag: str = "") -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("results") / (f"{command}-{tag}-{stamp}" if tag else f"{command}-{stamp}")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")[:60] or "run"


# The runs inside a compare or paper directory, and the command that finishes them (with the
# parent directory's path, two levels up).
_SUB_RUNS = {"compare-run": "compare", "paper-run": "paper"}


def _resume_config(args, command: str, required: tuple[str, ...] = ()) -> dict[str, Any]:
    from .rundir import hold, read_json
    from .runspec import BenchmarkError

    path = args.resume / "config.json"
    if not path.exists():
        raise BenchmarkError(f"--resume {args.resume}: no config.json there")
    hold(args.resume)
    try:
        config = read_json(path)
    except ValueError as exc:
        raise BenchmarkError(f"--resume {args.resume}: unreadable config.json ({exc})") from None
    found = config.get("command")
    if found in _SUB_RUNS:
        parent = args.resume.parent.parent
        raise BenchmarkError(f"--resume {args.resume}: it is one run of a {_SUB_RUNS[found]} "
                             f"in {parent}; finish that with {PROG} {_SUB_RUNS[found]} "
                             f"--resume {parent}")
    if found != command:
        raise BenchmarkError(f"--resume {args.resume}: it holds a {found!r} run; use {PROG} "
                             f"{found} --resume {args.resume}")
    for key in required:
        if key not in config:
            raise BenchmarkError(f"{path}: no {key!r}; not a complete {command} config")
    for name in ("scenario", "policies", "scenario_arg", "only", "out", "seed", "max_cycles"):
        value = getattr(args, name, None)
        if value not in (None, [], ""):
            raise BenchmarkError(f"--resume takes its settings from {path}; drop "
                                 f"--{name.replace('_', '-')}")
    return config


def _execute(args, states, command: str, top: Path) -> int:
    """Play the missing episodes; the number lost to dead workers. Ctrl-C exits 130."""
    from .execute import Interrupted, execute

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


EXIT_LOST = 1
EXIT_FAILED_EPISODES = 3


def _finish(lost: int, states, command: str, top: Path) -> int:
    """The exit status once everything is written: 1 if episodes were lost to dead workers
    (resume to finish), else 3 if any episode ended by a policy's exception, else 0."""
    errors = sum(len(s.summary["errors"]) for s in states)
    if errors:
        sys.stderr.write(f"{PROG}: {errors} episode(s) ended by an exception; tracebacks are "
                         "in episodes.jsonl (see 'error' in the summary)\n")
    if lost:
        sys.stderr.write(f"{PROG}: {lost} episode(s) were not saved (dead workers); finish "
                         f"with: {PROG} {command} --resume {top}\n")
        return EXIT_LOST
    return EXIT_FAILED_EPISODES if errors else 0


# -- run ----------------------------------------------------------------------------------------

def run(args, argv) -> int:
    """``run``: one scenario, one SPEC, N seeded episodes."""
    from .provenance import run_provenance
    from .rundir import hold, prepare, run_config, spec_from_config
    from .runspec import RunSpec, check_run
    from .summary import summary_markdown

    _check_backend(args)
    if args.resume:
        config = _resume_config(args, "run")
        spec = spec_from_config(config, args.resume / "config.json")
        if args.episodes is not None:
            spec = spec.with_episodes(args.episodes)
            config = {**config, "episodes": args.episodes}
        out = args.resume
        state = prepare(check_run(spec), out, config=config, resume=True)
    else:
        if not args.scenario:
            raise BenchmarkError("run needs --scenario NAME (or --resume DIR)")
        if not args.policies:
            raise BenchmarkError("run needs --policies SPEC (or --resume DIR)")
        spec = RunSpec(scenario=args.scenario, policies=args.policies,
                       episodes=args.episodes or DEFAULT_EPISODES, seed=args.seed or 0,
                       scenario_args=dict(args.scenario_arg), max_cycles=args.max_cycles,
                       env_args=dict(getattr(args, "env_arg", ()) or ()))
        out = args.out or _default_out("run", _slug(args.scenario))
        checked = check_run(spec)
        hold(out, fresh=True)
        state = prepare(checked, out, config=run_config(checked, run_provenance([PROG, *argv])))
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

def compare(args, argv) -> int:
    """``compare``: every SPEC on every scenario with the same seeds."""
    from .provenance import run_provenance, write_json
    from .rundir import hold, prepare, read_json, run_config, spec_from_config
    from .runspec import RunSpec, check_run
    from .summary import compare_report

    _check_backend(args)
    if args.resume:
        config = _resume_config(args, "compare", required=("runs",))
        out = args.resume
        states = []
        for rel in config["runs"]:
            sub = read_json(out / rel / "config.json")
            spec = spec_from_config(sub, out / rel / "config.json")
            if args.episodes is not None:
                spec = spec.with_episodes(args.episodes)
                sub = {**sub, "episodes": args.episodes}
            states.append(prepare(check_run(spec), out / rel, config=sub, resume=True))
        if args.episodes is not None:
            config = {**config, "episodes": args.episodes}
            write_json(out / "config.json", config)
    else:
        if not args.scenario:
            raise BenchmarkError("compare needs at least one --scenario NAME")
        if not args.policies:
            raise BenchmarkError("compare needs at least one --policies SPEC")
        episodes, seed = args.episodes or DEFAULT_EPISODES, args.seed or 0
        out = args.out or _default_out("compare")
        prov = run_provenance([PROG, *argv])
        plans = []
        for scenario in args.scenario:
            for policies in args.policies:
                spec = RunSpec(scenario=scenario, policies=policies, episodes=episodes,
                               seed=seed, scenario_args=dict(args.scenario_arg),
                               max_cycles=args.max_cycles, label=f"{scenario} · {policies}",
                               env_args=dict(getattr(args, "env_arg", ()) or ()))
                plans.append(check_run(spec))
        hold(out, fresh=True)
        runs = []
        states = []
        for k, checked in enumerate(plans):
            spec = checked.spec
            rel = f"runs/{k:02d}-{_slug(spec.scenario)}-{_slug(spec.policies)}"
            runs.append(rel)
            config = run_config(checked, prov, command="compare-run")
            states.append(prepare(checked, out / rel, config=config))
        config = {"command": "compare", "scenarios": args.scenario, "policies": args.policies,
                  "scenario_args": dict(args.scenario_arg), "episodes": episodes,
                  "seed": seed, "max_cycles": args.max_cycles, "runs": runs, **prov}
        write_json(out / "config.json", config)
    lost = _execute(args, states, "compare", out)
    text, data = compare_report(states)
    _publish(out, "compare", text, data)
    if not args.no_plots:
        from .plots import plot_compare

        for path in plot_compare(out, n_episodes=args.plot_episodes):
            print(f"plot: {path}")
    return _finish(lost, states, "compare", out)


def _publish(out: Path, stem: str, text: str, data: Any, upto: str = "## Definitions") -> None:
    """Write a command's table as ``stem.md`` and ``stem.json`` and print it to the terminal,
    up to its ``upto`` section (the definitions stay in the file)."""
    from .provenance import write_json

    (out / f"{stem}.md").write_text(text + "\n")
    write_json(out / f"{stem}.json", data)
    print(text.split(f"\n{upto}")[0].rstrip())
    print(f"\nresults: {out}")


# -- paper --------------------------------------------------------------------------------------

def paper(args, argv) -> int:
    """``paper``: the experiments of the paper's section 5."""
    from . import paper as paper_plan
    from .paper_plots import plot_paper
    from .paper_report import report
    from .provenance import run_provenance, write_json
    from .rundir import hold, prepare, run_config
    from .runspec import check_run

    _check_backend(args)
    if args.resume:
        config = _resume_config(args, "paper", required=("episodes", "seed", "groups"))
        out = args.resume
        episodes = args.episodes or config["episodes"]
        groups = config["groups"]
        plan = paper_plan.plan(episodes=episodes, seed=config["seed"],
                          max_cycles=config.get("max_cycles"), groups=groups)
        if args.episodes is not None:
            config = {**config, "episodes": args.episodes}
            write_json(out / "config.json", config)
        prov = {k: config[k] for k in ("argv", "version", "git_commit", "git_dirty",
                                       "versions", "created") if k in config}
    else:
        groups = paper_plan.parse_groups(args.only)
        episodes, seed = args.episodes or PAPER_EPISODES, args.seed or 0
        out = args.out or _default_out("paper")
        plan = paper_plan.plan(episodes=episodes, seed=seed, max_cycles=args.max_cycles,
                          groups=groups)
        prov = run_provenance([PROG, *argv])
    checked = [(key, check_run(spec)) for key, spec in plan.runs.items()]
    if not args.resume:
        hold(out, fresh=True)
    states = []
    for key, run in checked:
        directory = out / "runs" / key
        resume = bool(args.resume) and (directory / "config.json").exists()
        config = run_config(run, prov, command="paper-run")
        states.append(prepare(run, directory, config=config, resume=resume))
    if not args.resume:
        write_json(out / "config.json", {
            "command": "paper", "episodes": episodes, "seed": seed,
            "max_cycles": args.max_cycles, "groups": groups,
            "runs": {key: f"runs/{key}" for key in plan.runs}, **prov})
    lost = _execute(args, states, "paper", out)
    summaries = {s.directory.name: s.summary for s in states}
    text, data = report(plan, summaries)
    _publish(out, "paper", text, data)
    if not args.no_plots:
        for path in plot_paper(out, n_episodes=args.plot_episodes):
            print(f"plot: {path}")
    return _finish(lost, states, "paper", out)


# -- ablate -------------------------------------------------------------------------------------

def ablate(args, argv) -> int:
    """``ablate``: the default reference agents, each addition off, and the paper's method."""
    from .ablation import configurations, default_groups, group_key
    from .ablation_report import reasoning_latency, report
    from .provenance import run_provenance, write_json
    from .rundir import hold, prepare, read_json, run_config
    from .runspec import RunSpec, check_run

    _check_backend(args)
    if args.resume:
        config = _resume_config(args, "ablate")
        out = args.resume
        if args.episodes is not None:
            config = {**config, "episodes": args.episodes}
        states = {}
        for group in config["groups"]:
            for row in group["rows"]:
                sub = read_json(out / row["run"] / "config.json")
                spec = RunSpec.from_dict({**sub, "episodes": config["episodes"]})
                states[row["run"]] = prepare(check_run(spec), out / row["run"],
                                             config={**sub, "episodes": config["episodes"]},
                                             resume=True)
        write_json(out / "config.json", config)
    else:
        if args.policies and not args.scenario:
            raise BenchmarkError("ablate --policies needs --scenario NAME")
        if args.scenario and args.only:
            raise BenchmarkError("ablate takes --scenario or --only, not both")
        try:
            groups = [(args.scenario, args.policies or "estimating", dict(args.scenario_arg))] \
                if args.scenario else default_groups(args.only)
            rows = [configurations(policies) for _, policies, _ in groups]
        except ValueError as exc:
            raise BenchmarkError(str(exc)) from None
        episodes, seed = args.episodes or DEFAULT_EPISODES, args.seed or 0
        out = args.out or _default_out("ablate")
        prov = run_provenance([PROG, *argv])
        planned, described = [], []
        for (scenario, policies, scenario_args), confs in zip(groups, rows, strict=True):
            key = group_key(scenario, policies, scenario_args)
            entry = {"key": key, "scenario": scenario, "policies": policies,
                     "scenario_args": scenario_args, "rows": []}
            for k, conf in enumerate(confs):
                spec = RunSpec(scenario=scenario, policies=conf.spec, episodes=episodes,
                               seed=seed, scenario_args=dict(scenario_args),
                               max_cycles=args.max_cycles, label=f"{key} · {conf.label}")
                rel = f"runs/{_slug(key)}/{k:02d}-{_slug(conf.label)}"
                planned.append((rel, check_run(spec)))
                entry["rows"].append({"label": conf.label, "spec": conf.spec, "run": rel})
            described.append(entry)
        hold(out, fresh=True)
        states = {rel: prepare(checked, out / rel,
                               config=run_config(checked, prov, command="ablate-run"))
                  for rel, checked in planned}
        config = {"command": "ablate", "groups": described, "episodes": episodes, "seed": seed,
                  "max_cycles": args.max_cycles, **prov}
        write_json(out / "config.json", config)
    lost = _execute(args, list(states.values()), "ablate", out)
    groups_done = [{**g, "rows": [{**row, "summary": states[row["run"]].summary,
                                   "latency": reasoning_latency(states[row["run"]].episodes)}
                                  for row in g["rows"]]} for g in config["groups"]]
    text, data = report(groups_done, config["episodes"], config["seed"])
    _publish(out, "ablation", text, data, upto="## Configurations")
    return _finish(lost, list(states.values()), "ablate", out)


# -- plot ---------------------------------------------------------------------------------------

def plot(args) -> int:
    """``plot``: the plots of a results directory again."""
    from .runspec import BenchmarkError

    if not (args.directory / "config.json").exists():
        raise BenchmarkError(f"{args.directory}: no config.json; not a results directory")
    paths = plot_directory(args.directory, n_episodes=args.plot_episodes)
    for path in paths:
        print(f"plot: {path}")
    if not paths:
        sys.stderr.write(f"{PROG}: nothing to plot in {args.directory} (no finished "
                         "episodes)\n")
    return 0


def plot_directory(directory: Path, n_episodes: int = 2) -> list[Path]:
    """Redraw every plot of a run, compare or paper directory."""
    from .paper_plots import plot_paper
    from .plots import plot_compare, plot_run
    from .rundir import read_json

    directory = Path(directory)
    command = read_json(directory / "config.json").get("command")
    if command == "ablate":
        return []  # an ablation is its table; each run under runs/ can be plotted alone
    if command == "compare":
        return plot_compare(directory, n_episodes)
    if command == "paper":
        return plot_paper(directory, n_episodes)
    return plot_run(directory, n_episodes)
