"""``recursive-crowd-bench`` end to end, as a user runs it: subprocesses with tiny budgets."""

from __future__ import annotations

import functools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--max-cycles", "300", "--no-progress"]


def bench(*args, check=True, timeout=300, env=None):
    result = subprocess.run([sys.executable, "-m", "benchmarks", *map(str, args)], cwd=ROOT,
                            capture_output=True, text=True, timeout=timeout,
                            env=None if env is None else {**os.environ, **env})
    if check:
        assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-4000:]
    return result


def lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


@functools.cache
def reference_policies_ready() -> bool:
    try:
        from policies.registry import make_policy

        make_policy("level:1")
        make_policy("estimating")
    except Exception:
        return False
    return True


def need_reference_policies():
    if not reference_policies_ready():
        pytest.skip("policies/recursive.py, estimating.py or the primitive library not ready")


def test_run_writes_a_complete_run_directory(tmp_path):
    out = tmp_path / "run"
    r = bench("run", "--scenario", "head_on", "--policies", "orca,straight", "--episodes", 3,
              "--seed", 7, "--workers", 1, "--out", out, *FAST)
    assert "| walker_0 | `orca` |" in r.stdout and "collision" in r.stdout
    assert f"results: {out}" in r.stdout
    config = json.loads((out / "config.json").read_text())
    assert config["scenario"] == "head_on" and config["policies"] == "orca,straight"
    assert config["episodes"] == 3 and config["seed"] == 7 and config["max_cycles"] == 300
    assert config["argv"][:2] == ["recursive-crowd-bench", "run"]
    assert config["version"] and "git_commit" in config
    assert config["primitive_library"] is None  # no reference policy ran
    eps = lines(out / "episodes.jsonl")
    assert sorted(e["index"] for e in eps) == [0, 1, 2]
    for e in eps:
        assert e["error"] is None and e["record"]["positions"]
        assert set(e["agents"]) == {"walker_0", "walker_1"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "head_on" and summary["policies"] == "orca,straight"
    assert summary["episodes"] == 3
    for name in ("collision", "success", "min_distance", "time_to_goal"):
        assert name in summary["metrics"]
    stat = summary["metrics"]["collision"]
    assert set(stat) >= {"mean", "ci95"} and stat["ci95"][0] <= stat["mean"] <= stat["ci95"][1]
    assert summary["metrics"]["level_estimation_accuracy"] is None
    assert "## Definitions" in (out / "summary.md").read_text()
    assert json.loads((out / "timing.json").read_text())["decision_latency_ms"]
    assert sorted(p.name for p in (out / "plots").glob("*.png"))


def test_help_texts():
    for command in ([], ["run"], ["compare"], ["paper"], ["ablate"], ["plot"]):
        r = bench(*command, "--help")
        assert "usage:" in r.stdout
    run_help = " ".join(bench("run", "--help").stdout.split())
    assert "--scenario-arg KEY=VALUE" in run_help
    # The seed blocks and the exit status of failed episodes are in every command's help.
    assert "--seed 0 is the tuning block" in run_help
    assert "--seed 1000003 the reporting block" in run_help
    assert "3 done, but some episode ended by a policy's exception" in run_help


@pytest.mark.parametrize("args, message", [
    (["run", "--scenario", "nowhere", "--policies", "straight"], "unknown scenario 'nowhere'"),
    (["run", "--scenario", "head_on", "--policies", "walk"], "unknown policy 'walk'"),
    (["run", "--scenario", "head_on", "--policies", "straight,orca,orca"],
     "3 entries for 2 agents"),
    (["run", "--scenario", "head_on", "--scenario-arg", "speed=1", "--policies", "straight"],
     "unknown parameter(s) ['speed']"),
    (["run", "--scenario", "head_on", "--scenario-arg", "speed_range=[3,4]", "--policies",
      "straight"], "speed_range"),
    (["run", "--scenario", "head_on", "--policies", "straight", "--episodes", "0"],
     "positive integer"),
    (["run", "--scenario", "head_on", "--policies", "straight", "--episodes", "-2"],
     "positive integer"),
    (["run", "--scenario", "head_on", "--policies", "straight", "--scenario-arg", "oops"],
     "KEY=VALUE"),
    (["run", "--scenario", "head_on", "--policies", "tests.test_harness:missing"],
     "no callable 'missing'"),
    (["run", "--policies", "straight"], "needs --scenario"),
    (["compare", "--scenario", "head_on", "--scenario", "six_agents", "--policies",
      "straight,orca"], "2 entries for 6 agents"),
    (["paper", "--only", "levels,everything"], "unknown group"),
    (["run", "--scenario", "head_on", "--policies", "level:2?candidatez=1"],
     # the valid keys listed, 'candidates' among them (their full list grows with the policy)
     ("unknown option(s) ['candidatez']; valid keys: [", "'candidates', 'clearance'")),
    (["run", "--scenario", "head_on", "--policies", "estimating?estimator=psychic"],
     "estimating?estimator=psychic"),
    (["ablate", "--only", "head_on_1_0,everywhere"], "unknown group(s) ['everywhere']"),
    (["ablate", "--scenario", "head_on", "--policies", "orca"], "nothing to ablate"),
    (["ablate", "--policies", "estimating"], "needs --scenario"),
    (["run", "--resume", "/nonexistent/run"], "no config.json"),
    (["plot", "/nonexistent/run"], "not a results directory"),
    (["walk"], "invalid choice"),
])
def test_bad_arguments_end_with_one_line_and_status_2(tmp_path, args, message):
    out = tmp_path / "out"
    extra = ["--out", str(out)] if args[0] in ("run", "compare", "paper", "ablate") and \
        "--resume" not in args else []
    r = bench(*args, *extra, check=False, timeout=60)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("recursive-crowd-bench"), r.stderr
    for fragment in (message,) if isinstance(message, str) else message:
        assert fragment in r.stderr
    assert r.stdout == ""
    assert not out.exists()  # nothing was started


def test_an_existing_run_directory_is_not_overwritten(tmp_path):
    out = tmp_path / "run"
    bench("run", "--scenario", "head_on", "--policies", "straight", "--episodes", 1,
          "--workers", 1, "--out", out, "--no-plots", *FAST)
    before = (out / "episodes.jsonl").read_text()
    r = bench("run", "--scenario", "head_on", "--policies", "straight", "--episodes", 1,
              "--out", out, check=False)
    assert r.returncode == 2 and "--resume" in r.stderr and r.stderr.count("\n") == 1
    assert (out / "episodes.jsonl").read_text() == before


def test_compare_reports_one_table_and_mixed_crowds_per_policy(tmp_path):
    out = tmp_path / "cmp"
    r = bench("compare", "--scenario", "head_on", "--policies", "orca", "--policies",
              "social_force", "--policies", "orca,straight", "--episodes", 2, "--workers", 2,
              "--out", out, "--plot-episodes", 1, *FAST)
    table = (out / "compare.md").read_text()
    for label in ("head_on · orca |", "head_on · social_force |", "head_on · orca,straight |"):
        assert label in table and label in r.stdout
    assert "## Mixed crowds, per policy" in table and "· `straight` |" in table
    data = json.loads((out / "compare.json").read_text())
    assert [row["policies"] for row in data["rows"]] == ["orca", "social_force",
                                                         "orca,straight"]
    assert all(row["summary"]["episodes"] == 2 for row in data["rows"])
    # Same seeds for every SPEC: the same layouts.
    starts = {tuple(map(tuple, e["record"]["starts"])) for row in data["rows"]
              for e in lines(Path(row["directory"]) / "episodes.jsonl") if e["index"] == 0}
    seeds = {tuple(sorted(e["seed"] for e in lines(Path(row["directory"]) / "episodes.jsonl")))
             for row in data["rows"]}
    assert len(starts) == 1 and len(seeds) == 1
    assert (out / "plots" / "compare.png").exists()


def test_plot_redraws_from_saved_results(tmp_path):
    out = tmp_path / "run"
    bench("run", "--scenario", "paper_case1", "--policies", "straight", "--episodes", 2,
          "--workers", 1, "--out", out, "--no-plots", *FAST)
    assert not (out / "plots").exists()
    r = bench("plot", out, "--plot-episodes", 2)
    pngs = sorted((out / "plots").glob("*.png"))
    assert len(pngs) == 2 and all(p.stat().st_size > 1000 for p in pngs)
    assert str(pngs[0]) in r.stdout


def _summary_bytes(out: Path) -> bytes:
    return (out / "summary.json").read_bytes()


def _records(out: Path) -> dict[int, str]:
    """Each saved episode of a run (metrics, who yielded, the compact record: positions,
    collisions, decisions, predicted paths) as canonical JSON text, by index: equal text is
    equal bits. Only the wall-clock fields are left out (``wall_s``; ``latency_ms`` is kept
    as its sample sizes)."""
    out_lines = {}
    for line in lines(out / "episodes.jsonl"):
        line.pop("wall_s")
        line["metrics"]["latency_ms"] = {k: len(v) for k, v in
                                         line["metrics"]["latency_ms"].items()}
        out_lines[line["index"]] = json.dumps(line, sort_keys=True, separators=(",", ":"))
    return out_lines


def _children() -> dict[int, list[int]]:
    """Every process's children, from /proc."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])  # the name in (...) may hold spaces
        children.setdefault(ppid, []).append(int(entry))
    return children


def _descendants(pid: int, children: dict[int, list[int]] | None = None) -> list[int]:
    """The processes below ``pid`` (children, grandchildren, ...)."""
    children = _children() if children is None else children
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def _ray_workers(pid: int) -> list[int]:
    """This run's Ray workers that are playing an episode: Ray titles a busy worker
    ``ray::<function>`` (``ray::IDLE`` when idle)."""
    return [p for p in _descendants(pid) if _cmdline(p).startswith("ray::play_episode")]


def _process_workers(pid: int) -> list[int]:
    """This run's episode workers of the process backend: the children of its forkserver (or,
    with spawn, its spawned children), not the forkserver or the resource tracker."""
    children = _children()
    direct = children.get(pid, [])
    servers = [p for p in direct if "forkserver" in _cmdline(p)]
    workers = [c for f in servers for c in children.get(f, [])]
    return workers + [p for p in direct if "spawn_main" in _cmdline(p)]


def _sigkill_workers_mid_run(out: Path, backend: list[str], find, every: bool):
    """Start RUN; once an episode is saved, SIGKILL one worker that ``find(parent pid)``
    names (``every``: each one it names until the run ends). (exit code, stderr, killed)."""
    process = subprocess.Popen([sys.executable, "-m", "benchmarks", *map(str, RUN), *backend,
                                "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    killed: list[int] = []
    try:
        path = out / "episodes.jsonl"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and process.poll() is None:
            if killed and not every:
                break
            if path.exists() and path.read_text().count("\n") >= 1:
                for pid in find(process.pid):
                    if pid in killed:
                        continue
                    try:
                        os.kill(pid, signal.SIGKILL)
                    except ProcessLookupError:
                        continue
                    killed.append(pid)
                    if not every:
                        break
            time.sleep(0.01)
        _, err = process.communicate(timeout=180)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=30)
    return process.returncode, err, killed


def _cmdline(pid: int) -> str:
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return ""
    return raw.replace(b"\0", b" ").decode(errors="replace").strip()


RUN = ["run", "--scenario", "head_on", "--scenario-arg", "speed_range=[0.8,1.3]",
       "--policies", "social_force,orca", "--episodes", 4, "--seed", 11, "--no-plots", *FAST]


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "run"
    bench(*RUN, "--workers", 1, "--out", out)
    return out


def test_the_summary_does_not_depend_on_the_worker_count(tmp_path, reference_run):
    out = tmp_path / "two"
    bench(*RUN, "--workers", 2, "--out", out)
    assert _summary_bytes(out) == _summary_bytes(reference_run)
    assert _records(out) == _records(reference_run)


def test_the_summary_does_not_depend_on_the_ray_backend(tmp_path, reference_run):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    # Without --address the run starts its own local Ray: a RAY_ADDRESS (or a cluster left by
    # `ray start`) is not joined (it used to be, and ray.init then refused num_cpus).
    bench(*RUN, "--backend", "ray", "--workers", 2, "--out", out,
          env={"RAY_ADDRESS": "127.0.0.1:9"})
    assert _summary_bytes(out) == _summary_bytes(reference_run)
    # every episode's saved record, not only the summary, is the one played in the main process
    assert _records(out) == _records(reference_run)
    assert json.loads((out / "timing.json").read_text())["backend"] == "ray"


def test_resume_after_a_truncated_episodes_file(tmp_path, reference_run):
    out = tmp_path / "cut"
    shutil.copytree(reference_run, out)
    text = (out / "episodes.jsonl").read_text().splitlines(keepends=True)
    # One whole line and half of the next, as a kill during a write leaves it.
    (out / "episodes.jsonl").write_text(text[0] + text[1][: len(text[1]) // 2])
    (out / "summary.json").unlink()
    r = bench("run", "--resume", out, "--workers", 1, "--no-plots", "--no-progress")
    assert f"results: {out}" in r.stdout
    assert _summary_bytes(out) == _summary_bytes(reference_run)
    assert _records(out) == _records(reference_run)
    eps = lines(out / "episodes.jsonl")
    assert sorted(e["index"] for e in eps) == [0, 1, 2, 3]
    assert eps[0] == json.loads(text[0])  # the finished episode was kept, not replayed


def test_a_run_resumed_with_fewer_episodes_summarises_its_first_ones(tmp_path, reference_run):
    """``--resume DIR --episodes N`` on a longer (or interrupted) run gives the summary of a
    fresh N-episode run, byte for byte, and keeps the other episodes on disk: how a table
    reports the seeds a long sweep has finished, and how the sweep is later extended."""
    fresh = tmp_path / "two"
    two = list(RUN)
    two[two.index("--episodes") + 1] = 2
    bench(*two, "--workers", 1, "--out", fresh)
    cut = tmp_path / "cut"
    shutil.copytree(reference_run, cut)
    bench("run", "--resume", cut, "--episodes", 2, "--workers", 1, "--no-plots",
          "--no-progress")
    assert _summary_bytes(cut) == _summary_bytes(fresh)
    assert len(lines(cut / "episodes.jsonl")) == 4
    bench("run", "--resume", cut, "--episodes", 4, "--workers", 1, "--no-plots",
          "--no-progress")
    assert _summary_bytes(cut) == _summary_bytes(reference_run)


def test_resume_after_sigkill_mid_run(tmp_path, reference_run):
    out = tmp_path / "killed"
    process = subprocess.Popen([sys.executable, "-m", "benchmarks", *map(str, RUN),
                                "--workers", "1", "--out", str(out)], cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        path = out / "episodes.jsonl"
        while time.monotonic() < deadline and process.poll() is None:
            if path.exists() and len(path.read_text().splitlines()) >= 1:
                break
            time.sleep(0.02)
        os.killpg(process.pid, signal.SIGKILL)
    finally:
        process.wait(timeout=30)
    done = len(lines(out / "episodes.jsonl"))
    if done == 4:
        pytest.skip("the run finished before it could be killed")
    assert not (out / "summary.json").exists()
    bench("run", "--resume", out, "--workers", 2, "--no-plots", "--no-progress")
    assert _summary_bytes(out) == _summary_bytes(reference_run)
    assert _records(out) == _records(reference_run)


def test_resume_after_sigkill_of_a_process_worker(tmp_path, reference_run):
    """A worker process SIGKILLed from outside mid-run: its episode is reported lost (exit 1,
    resume advice), the others are saved, and ``--resume`` ends with the uninterrupted run's
    summary.json and per-episode records."""
    if not Path("/proc/self/stat").exists():
        pytest.skip("finding the workers needs /proc")
    out = tmp_path / "worker-killed"
    code, err, killed = _sigkill_workers_mid_run(out, ["--workers", "2"], _process_workers,
                                                 every=False)
    if not killed:
        pytest.skip("the run finished before a worker could be killed")
    if code == 0:
        pytest.skip("the killed worker had no episode left to play")
    assert code == 1, err[-4000:]
    assert "the worker died" in err and f"--resume {out}" in err, err[-4000:]
    assert json.loads((out / "summary.json").read_text())["missing"]
    bench("run", "--resume", out, "--workers", 2, "--no-plots", "--no-progress")
    assert _summary_bytes(out) == _summary_bytes(reference_run)
    assert _records(out) == _records(reference_run)


@pytest.mark.parametrize("kills", ["one", "every"])
def test_resume_after_sigkill_of_a_ray_worker(tmp_path, reference_run, kills):
    """Ray workers SIGKILLed while they play episodes, once at least one episode is saved.

    ``one``: the first busy worker; Ray retries its task (max_retries=1) and the run ends
    normally (or, if Ray gives up, the episode is reported lost). ``every``: every busy worker
    from then on, retries included, so the unsaved episodes are lost: exit 1 with the resume
    advice. Either way ``--resume`` (on Ray again) ends with the uninterrupted run's
    summary.json and per-episode records.
    """
    pytest.importorskip("ray")
    if not Path("/proc/self/stat").exists():
        pytest.skip("finding the Ray workers needs /proc")
    out = tmp_path / "ray-killed"
    code, err, killed = _sigkill_workers_mid_run(
        out, ["--backend", "ray", "--workers", "2"], _ray_workers, every=kills == "every")
    if not killed:
        pytest.skip("the run finished before a busy Ray worker could be killed")
    assert code in ((0, 1) if kills == "one" else (1,)), err[-4000:]
    if code == 1:  # an episode's every attempt was killed: it is lost
        assert "the Ray task failed" in err and f"--resume {out}" in err, err[-4000:]
        assert json.loads((out / "summary.json").read_text())["missing"]
    else:  # Ray replayed the killed task: the same episode
        assert _summary_bytes(out) == _summary_bytes(reference_run)
    bench("run", "--resume", out, "--backend", "ray", "--workers", 2, "--no-plots",
          "--no-progress")
    assert _summary_bytes(out) == _summary_bytes(reference_run)
    assert _records(out) == _records(reference_run)  # every episode once, none garbled


def test_ctrl_c_keeps_finished_episodes_and_says_how_to_resume(tmp_path, reference_run):
    out = tmp_path / "interrupted"
    process = subprocess.Popen([sys.executable, "-m", "benchmarks", *map(str, RUN),
                                "--workers", "2", "--out", str(out)], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    path = out / "episodes.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if path.exists() and path.read_text().count("\n") >= 1:
            break
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=60)
    if process.returncode == 0:
        pytest.skip("the run finished before Ctrl-C arrived")
    assert process.returncode == 130, err
    assert f"--resume {out}" in err
    bench("run", "--resume", out, "--no-plots", "--no-progress")
    assert _summary_bytes(out) == _summary_bytes(reference_run)
    assert _records(out) == _records(reference_run)


def test_a_policy_that_raises_is_reported_and_the_run_goes_on(tmp_path):
    out = tmp_path / "boom"
    r = bench("run", "--scenario", "head_on", "--policies",
              "tests.test_harness:exploding_policy,straight", "--episodes", 4, "--seed", 0,
              "--workers", 2, "--out", out, "--no-plots", *FAST, check=False)
    assert r.returncode == 3, r.stderr  # everything written, but some episode failed
    eps = lines(out / "episodes.jsonl")
    assert len(eps) == 4
    failed = [e for e in eps if e["error"]]
    # walker_0's reset seed is odd in episodes 0 and 2 of seed 0 (see tests/test_harness.py).
    assert sorted(e["index"] for e in failed) == [0, 2]
    for e in failed:
        assert "Traceback" in e["error"] and "boom" in e["error"]
        assert f"(seed {e['seed']}) failed" in r.stderr
        assert e["record"]["positions"]  # the episode up to the exception is kept
    assert "boom: the exploding test policy" in r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["error"]["mean"] == len(failed) / 4
    assert {e["seed"] for e in summary["errors"]} == {e["seed"] for e in failed}


def test_an_invalid_action_is_an_episode_error(tmp_path):
    out = tmp_path / "nan"
    r = bench("run", "--scenario", "head_on", "--policies",
              "tests.test_harness:nan_policy,straight", "--episodes", 1, "--workers", 1,
              "--out", out, "--no-plots", *FAST, check=False)
    assert r.returncode == 3, r.stderr
    (episode,) = lines(out / "episodes.jsonl")
    assert "returned [nan, 0.0, 0.0]" in episode["error"]


def test_a_policy_failing_every_episode_shows_error_1_not_collision_0(tmp_path):
    out = tmp_path / "cmp"
    r = bench("compare", "--scenario", "head_on", "--policies",
              "tests.test_harness:nan_policy", "--policies", "straight", "--episodes", 3,
              "--workers", 1, "--out", out, "--no-plots", *FAST, check=False)
    assert r.returncode == 3, r.stderr
    assert "3 episode(s) ended by an exception" in r.stderr
    for text in ((out / "compare.md").read_text(), r.stdout):
        header = next(ln for ln in text.splitlines() if ln.startswith("| | collision"))
        assert header.startswith("| | collision | error |")
        row = next(ln for ln in text.splitlines() if "tests.test_harness:nan_policy |" in ln)
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[1] == "-"  # no collision rate: no episode played to its end
        assert cells[2].startswith("1.00 [")
    assert "Wilson score interval for collision, error" in (out / "compare.md").read_text()
    data = json.loads((out / "compare.json").read_text())
    failed = data["rows"][0]["summary"]["metrics"]
    assert failed["error"]["mean"] == 1.0 and failed["collision"] is None
    assert failed["success"] is None
    assert data["rows"][1]["summary"]["metrics"]["error"]["mean"] == 0.0


def test_a_dead_worker_loses_only_its_episode(tmp_path):
    out = tmp_path / "dead"
    r = bench("run", "--scenario", "head_on", "--policies",
              "tests.test_harness:killer_policy,straight", "--episodes", 3, "--seed", 0,
              "--workers", 2, "--out", out, "--no-plots", *FAST, check=False)
    assert r.returncode == 1, r.stderr
    assert "episode 1" in r.stderr and "signal 9" in r.stderr
    assert f"--resume {out}" in r.stderr
    assert sorted(e["index"] for e in lines(out / "episodes.jsonl")) == [0, 2]
    assert json.loads((out / "summary.json").read_text())["missing"] == [1]


# -- the reference policies, once they exist ---------------------------------------------------

def test_options_and_paper_entries_run_and_go_into_the_config(tmp_path):
    need_reference_policies()
    out = tmp_path / "options"
    r = bench("run", "--scenario", "head_on", "--policies", "level:2?candidates=1",
              "--episodes", 2, "--seed", 1000003, "--workers", 1, "--out", out, "--no-plots",
              *FAST)
    assert "seed 1000003 (reporting block)" in r.stdout
    config = json.loads((out / "config.json").read_text())
    assert config["policy_options"] == {"level:2?candidates=1": {"level": 2, "candidates": 1}}
    assert all(e["error"] is None for e in lines(out / "episodes.jsonl"))
    out = tmp_path / "paper_entries"
    bench("run", "--scenario", "head_on", "--policies", "paper:level:1,paper:level:0",
          "--episodes", 2, "--workers", 1, "--out", out, "--no-plots", *FAST)
    eps = lines(out / "episodes.jsonl")
    assert all(e["error"] is None for e in eps)
    assert set(eps[0]["record"]["policy_names"].values()) == {"paper:level:1", "paper:level:0"}
    options = json.loads((out / "config.json").read_text())["policy_options"]
    assert options["paper:level:1"]["candidates"] == 1
    assert options["paper:level:1"]["recognition_dims"] == "all"


def test_ablate_runs_every_configuration_on_the_same_seeds(tmp_path):
    need_reference_policies()
    out = tmp_path / "ablate"
    r = bench("ablate", "--scenario", "head_on", "--policies", "level:1,level:0",
              "--episodes", 1, "--seed", 1000003, "--workers", 2, "--out", out, *FAST,
              timeout=900)
    text = (out / "ablation.md").read_text()
    assert "seed 1000003 (reporting block)" in text and "seed 1000003" in r.stdout
    table = [ln for ln in text.splitlines() if ln.startswith("| ")]
    assert table[0].startswith("| | head_on_1_0 collision | head_on_1_0 success | "
                               "head_on_1_0 error |")
    labels = [ln.split("|")[1].strip() for ln in table[1:]]
    assert labels[0] == "default" and labels[-1] == "paper"
    assert "-response check" in labels and "-remembered responses" not in labels
    data = json.loads((out / "ablation.json").read_text())
    (group,) = data["groups"]
    specs = {row["label"]: row["spec"] for row in group["rows"]}
    assert specs["paper"] == "paper:level:1,level:0"
    assert specs["-commitment"] == "level:1?commitment=0,level:0"
    seeds = {tuple(e["seed"] for e in lines(out / row["run"] / "episodes.jsonl"))
             for row in json.loads((out / "config.json").read_text())["groups"][0]["rows"]}
    assert len(seeds) == 1
    # Resuming a finished ablation plays nothing and writes the same table.
    before = (out / "ablation.json").read_text()
    bench("ablate", "--resume", out, "--no-progress")
    assert (out / "ablation.json").read_text() == before

def test_level_k_and_estimating_smoke(tmp_path):
    need_reference_policies()
    for spec in ("level:1,straight", "estimating"):
        out = tmp_path / spec.replace(":", "").replace(",", "-")
        bench("run", "--scenario", "head_on", "--policies", spec, "--episodes", 1,
              "--workers", 1, "--out", out, "--no-plots", *FAST)
        (episode,) = lines(out / "episodes.jsonl")
        assert episode["error"] is None, episode["error"]
        config = json.loads((out / "config.json").read_text())
        assert config["primitive_library"] is not None


def test_reference_policies_give_the_same_summary_on_every_backend(tmp_path):
    need_reference_policies()
    run = ["run", "--scenario", "head_on", "--scenario-arg", "lateral_offset_range=[0,0.2]",
           "--policies", "level:2,estimating", "--episodes", 3, "--seed", 5, "--no-plots",
           "--max-cycles", 500, "--no-progress"]
    bench(*run, "--workers", 1, "--out", tmp_path / "one")
    bench(*run, "--workers", 2, "--out", tmp_path / "two")
    assert _summary_bytes(tmp_path / "two") == _summary_bytes(tmp_path / "one")
    try:
        import ray  # noqa: F401
    except ImportError:
        return
    bench(*run, "--backend", "ray", "--workers", 2, "--out", tmp_path / "ray")
    assert _summary_bytes(tmp_path / "ray") == _summary_bytes(tmp_path / "one")


def test_paper_smoke(tmp_path):
    need_reference_policies()
    out = tmp_path / "paper"
    r = bench("paper", "--only", "cases,figure7", "--episodes", 1, "--workers", 2,
              "--out", out, *FAST, timeout=900)
    text = (out / "paper.md").read_text()
    assert "## 5.1 Interaction synthesis" in text and "## 5.2 The four pairs of Figure 7" in text
    assert "5.1 Interaction synthesis" in r.stdout
    data = json.loads((out / "paper.json").read_text())
    assert {e["key"] for e in data["experiments"]} >= {"case1", "case2", "figure7_2_1"}
    assert len(list((out / "plots").glob("figure7_*.png"))) == 4
    # Redraw from the saved results.
    shutil.rmtree(out / "plots")
    bench("plot", out)
    assert len(list((out / "plots").glob("*.png"))) >= 6
