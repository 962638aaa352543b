"""``recursive-crowd-bench``: run, compare, the paper's experiments, and plots.

    recursive-crowd-bench run --scenario head_on --policies level:1,straight --episodes 20
    recursive-crowd-bench compare --scenario head_on --policies orca --policies social_force
    recursive-crowd-bench paper                      # section 5 of the paper, 20 episodes each
    recursive-crowd-bench ablate --seed 1000003      # each addition to the paper switched off
    recursive-crowd-bench plot results/paper-...     # the plots again from saved results
    recursive-crowd-bench run --resume DIR           # finish an interrupted run
    recursive-crowd-bench perf [--quick] [--out DIR] # the speed targets, perf.json + perf.png
    recursive-crowd-bench realdata --data DIR        # predicting real pedestrians (ETH/UCY)

Bad arguments end with one line on stderr and exit status 2 before any work; Ctrl-C keeps
every finished episode and exits 130; a run with episodes lost to dead workers exits 1; a run
with an episode ended by a policy's exception exits 3 once everything is written.
"""

from __future__ import annotations

from .provenance import limit_blas_threads

# Set before numpy loads, so that the workers of every backend compute with one thread.
limit_blas_threads()

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from policies.argtypes import OneLineParser, positive_int  # noqa: E402

from .commands import DEFAULT_EPISODES, PAPER_EPISODES, PROG  # noqa: E402
from .seed_blocks import REPORTING_SEED, TUNING_SEED  # noqa: E402

EPILOG = ("Exit status: 0 done; 1 episodes lost to dead workers (finish with --resume); 2 bad "
          "arguments, before any work; 3 done, but some episode ended by a policy's exception "
          "(counted in the 'error' column; tracebacks in episodes.jsonl); 130 interrupted.")
SEED_HELP = (f"run seed (default {TUNING_SEED}); episode i uses SeedSequence(S, "
             f"spawn_key=(i,)). Two blocks that share no episode: --seed {TUNING_SEED} is the "
             f"tuning block, --seed {REPORTING_SEED} the reporting block (tune on the first, "
             "report the second)")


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
    if not _finite(parsed):
        raise argparse.ArgumentTypeError(f"{text!r}: numbers must be finite (JSON reads "
                                         "Infinity, NaN and 1e999 as non-finite)")
    return key.strip(), parsed


def _finite(value: Any) -> bool:
    """Whether every number in a parsed JSON value is finite."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    return True


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog=PROG, description="Benchmark crowd policies on recursive_crowd_env: seeded "
        "episodes, metrics with 95 % intervals (Wilson for 0/1 rates, bootstrap for the "
        "others), the paper's experiments, ablations, plots.", epilog=EPILOG)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)

    def common(p, episodes_help: str):
        p.add_argument("--episodes", type=positive_int, default=None, metavar="N",
                       help=episodes_help)
        p.add_argument("--seed", type=_int, default=None, metavar="S", help=SEED_HELP)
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
        p.add_argument("--env-arg", type=_scenario_arg, action="append", default=[],
                       metavar="KEY=VALUE",
                       help="environment keyword argument (repeatable; JSON VALUE), e.g. "
                            "observation_noise=[0.02,0.02] or sensing_radius=4")

    spec_help = ("comma-separated policies, one per agent in agent order or one for all: "
                 "straight, level:K (0-4), estimating, estimating:bayes, social_force, orca, "
                 "learned:PATH, module:callable; paper:level:K and paper:estimating are the "
                 "method as the paper publishes it; any entry takes options, "
                 "NAME?key=value&key=value (e.g. 'level:2?candidates=1&commitment=0')")
    run = sub.add_parser("run", help="one scenario, one SPEC, N seeded episodes",
                         description="Play N seeded episodes of one scenario with one "
                         "assignment of policies and summarise them.")
    run.add_argument("--scenario", metavar="NAME", help="scenario name (head_on, crossing, "
                     "paper_case1, six_agents, circle, random, custom, corridor, doorway, "
                     "bottleneck, intersection)")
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

    from .ablation import DEFAULT_GROUP_KEYS

    ablate = sub.add_parser("ablate", help="each addition to the paper switched off alone",
                            description="Run the default reference agents, the default with "
                            "each of this project's additions to the paper switched off alone, "
                            "and the paper's method (paper: entries), on the same seeds; one "
                            "table (ablation.md, ablation.json), a column group per scene.",
                            epilog=EPILOG)
    ablate.add_argument("--scenario", metavar="NAME", default=None,
                        help="ablate one scene (default: the groups of --only)")
    scenario_args(ablate)
    ablate.add_argument("--policies", metavar="SPEC", default=None,
                        help="the default SPEC of --scenario (default: estimating); " + spec_help)
    ablate.add_argument("--only", default=None, metavar="GROUPS",
                        help="comma-separated subset of the default groups: "
                             f"{', '.join(DEFAULT_GROUP_KEYS)} (default: all)")
    common(ablate, f"episodes per configuration and group (default {DEFAULT_EPISODES})")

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
    for command in (run, compare, paper):
        command.epilog = EPILOG
    return parser


def fail(message: str, code: int = 2):
    sys.stderr.write(f"{PROG}: error: {' '.join(message.split())}\n")
    raise SystemExit(code)


def _unsaved(exc: OSError, command: str) -> str:
    """The one line of a run that could not write: what failed and how to finish the run."""
    from .rundir import held

    what = f"cannot write {exc.filename}" if exc.filename else "cannot write"
    text = f"{what}: {exc.strerror or exc}"
    directories = held()
    if directories and command in ("run", "compare", "paper"):
        top = directories[0]
        if (top / "config.json").exists():
            text += (f"; the episodes saved before are kept: once it can write, finish with "
                     f"{PROG} {command} --resume {top}")
        else:  # it failed before the run was set up: nothing to resume
            text += "; nothing was played: once it can write, run the same command again"
    return text


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    from . import commands
    from .runspec import BenchmarkError

    try:
        if args.command == "plot":
            return commands.plot(args)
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
        return {"run": commands.run, "compare": commands.compare, "paper": commands.paper,
                "ablate": commands.ablate}[args.command](args, argv)
    except BenchmarkError as exc:
        fail(str(exc))
    except BrokenPipeError:  # e.g. piped into head: the reader has what it wanted
        sys.stderr.close()
        return 0
    except OSError as exc:  # a full disk, a directory removed under the run, ...
        fail(_unsaved(exc, args.command), 1)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
