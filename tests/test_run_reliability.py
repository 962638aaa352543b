"""The benchmark survives what its users and their policies do: two runs on one directory,
explanations it cannot read, actions at the edge of float64, bad arguments and full disks.

Each test runs ``recursive-crowd-bench`` as a user does, in a subprocess; the policies below are
loaded by it with ``tests.test_run_reliability:NAME``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmarks.dirlock import DirectoryLock
from policies.base import BasePolicy, goal_velocity
from tests.test_benchmark_cli import FAST, ROOT, bench, lines

HERE = "tests.test_run_reliability"


# -- policies the subprocesses load -------------------------------------------------------------

class _Gated(BasePolicy):
    """Walks to its goal, but its first step waits until the file ``$RC_GATE`` exists: a run
    that the test keeps alive for as long as it needs."""

    name = "gated"

    def act(self, observation, info):
        gate = Path(os.environ["RC_GATE"])
        deadline = time.monotonic() + 120
        while not gate.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        return goal_velocity(info)


def gated_policy():
    return _Gated()


BAD_EXPLANATIONS = {
    "nan_path": {"level": 1, "target": "walker_1", "predicted_path": [[0.0, 0.0], [np.nan, 1]]},
    "text_level": {"level": 2, "target": "walker_1", "estimated_level": "high"},
    "text_path": {"level": 1, "target": "walker_1", "predicted_path": "abc"},
    "list_target": {"level": 1, "target": ["walker_1"], "predicted_path": [[0, 0], [1, 1]]},
    "not_a_dict": ["level", 1],
    "text_step": {"step": "late", "level": 1, "target": "walker_1"},
    "text_window": {"level": 1, "target": "walker_1", "estimated_level": 1,
                    "estimate_window": ["a", "b"]},
}


class _Explaining(BasePolicy):
    """Walks to its goal and, from its 10th step, publishes the explanation ``kind``."""

    name = "explaining"

    def __init__(self, kind: str):
        super().__init__()
        self.kind = kind

    def reset(self, seed=None):
        super().reset(seed)
        self.calls = 0

    def act(self, observation, info):
        self.calls += 1
        if self.calls == 10:
            self.explanation = BAD_EXPLANATIONS[self.kind]
        return goal_velocity(info)


def explaining_policy(kind="nan_path"):
    return _Explaining(kind)


class _Huge(BasePolicy):
    """Asks for 1e300 m/s forward: finite, valid, clipped by the environment."""

    name = "huge"

    def act(self, observation, info):
        return np.array([1e300, 0.0, -1e300])


def huge_policy():
    return _Huge()


class _Exiting(BasePolicy):
    """Calls ``sys.exit(5)`` on its 5th step."""

    name = "exiting"

    def reset(self, seed=None):
        super().reset(seed)
        self.calls = 0

    def act(self, observation, info):
        self.calls += 1
        if self.calls == 5:
            sys.exit(5)
        return goal_velocity(info)


def exiting_policy():
    return _Exiting()


def _one_line_error(r, status=2):
    assert r.returncode == status, (r.returncode, r.stdout[-2000:], r.stderr[-3000:])
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("recursive-crowd-bench"), \
        r.stderr
    assert "Traceback" not in r.stderr


def _no_failed_run(r):
    # Episodes that end by an exception are reported; the run itself ends normally (status 3
    # where a run with failed episodes says so in its status).
    assert r.returncode in (0, 3), (r.returncode, r.stderr[-3000:])


# -- 1. one run per directory -------------------------------------------------------------------

def test_a_run_into_a_directory_another_process_holds_is_refused(tmp_path):
    out = tmp_path / "held"
    with DirectoryLock(out):
        r = bench("run", "--scenario", "head_on", "--policies", "straight", "--episodes", 1,
                  "--workers", 1, "--out", out, "--no-plots", *FAST, check=False, timeout=120)
    _one_line_error(r)
    assert str(out) in r.stderr and f"process {os.getpid()}" in r.stderr
    assert sorted(p.name for p in out.iterdir()) == [".lock"]  # nothing of a run was written


def test_two_runs_and_a_resume_on_one_directory_do_not_mix(tmp_path):
    out, gate = tmp_path / "run", tmp_path / "gate"
    env = {**os.environ, "RC_GATE": str(gate), "PYTHONPATH": str(ROOT)}
    first = subprocess.Popen([sys.executable, "-m", "benchmarks", "run", "--scenario", "head_on",
                              "--policies", f"{HERE}:gated_policy", "--episodes", "2",
                              "--workers", "1", "--out", str(out), "--no-plots", *FAST],
                             cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "config.json").exists() and time.monotonic() < deadline:
            assert first.poll() is None, first.communicate()
            time.sleep(0.1)
        second = bench("run", "--scenario", "head_on", "--policies", "orca", "--episodes", 2,
                       "--workers", 1, "--out", out, "--no-plots", *FAST, check=False,
                       timeout=120)
        resume = bench("run", "--resume", out, "--no-plots", "--no-progress", check=False,
                       timeout=120)
    finally:
        gate.touch()
        stdout, stderr = first.communicate(timeout=300)
    for r in (second, resume):
        _one_line_error(r)
        assert str(out) in r.stderr and f"process {first.pid}" in r.stderr
    assert first.returncode == 0, stderr[-3000:]
    eps = lines(out / "episodes.jsonl")
    assert sorted(e["index"] for e in eps) == [0, 1]
    assert json.loads((out / "config.json").read_text())["policies"] == f"{HERE}:gated_policy"
    # The lock file is neither results nor a sign of a run: a resume reads the run as it is.
    bench("run", "--resume", out, "--no-plots", "--no-progress")
    assert sorted(e["index"] for e in lines(out / "episodes.jsonl")) == [0, 1]


def test_a_lock_file_alone_leaves_a_directory_fresh(tmp_path):
    out = tmp_path / "fresh"
    with DirectoryLock(out):
        pass
    bench("run", "--scenario", "head_on", "--policies", "straight", "--episodes", 1,
          "--workers", 1, "--out", out, "--no-plots", *FAST)
    assert len(lines(out / "episodes.jsonl")) == 1


# -- 2. explanations the harness cannot read -------------------------------------------------

@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("kind", sorted(BAD_EXPLANATIONS))
def test_an_unreadable_explanation_is_an_episode_error(tmp_path, kind, workers):
    out = tmp_path / f"{kind}-{workers}"
    r = bench("run", "--scenario", "head_on", "--policies",
              f"{HERE}:explaining_policy?kind={kind},straight", "--episodes", 2,
              "--workers", workers, "--out", out, "--no-plots", *FAST, check=False)
    _no_failed_run(r)
    eps = lines(out / "episodes.jsonl")
    assert sorted(e["index"] for e in eps) == [0, 1]
    for e in eps:
        assert "explanation" in e["error"] and "explaining_policy" in e["error"], e["error"]
        assert e["record"]["positions"]  # the episode up to the explanation is kept
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["error"]["mean"] == 1.0 and summary["missing"] == []
    bench("run", "--resume", out, "--episodes", 3, "--workers", workers, "--no-plots",
          "--no-progress", check=False)
    assert sorted(e["index"] for e in lines(out / "episodes.jsonl")) == [0, 1, 2]


def test_valid_explanations_are_recorded(tmp_path):
    from benchmarks.episode import _CheckedPolicy

    class Fine(BasePolicy):
        def act(self, observation, info):
            return np.zeros(3)

    policy = Fine()
    checked = _CheckedPolicy(policy, "fine")
    for explanation in (None, {"level": 2, "target": "walker_1", "estimated_level": np.int64(1),
                               "estimate_window": (3, 103), "predicted_path": [],
                               "collision_time": float("nan"), "note": "anything"},
                        {"level": 0, "target": None, "predicted_path": np.zeros((4, 3))}):
        policy.explanation = explanation
        assert checked.explanation is explanation


# -- 3. actions at the edge of float64 ------------------------------------------------------------

def test_a_huge_finite_action_is_clipped_not_an_error(tmp_path):
    out = tmp_path / "huge"
    bench("run", "--scenario", "head_on", "--policies", f"{HERE}:huge_policy,straight",
          "--episodes", 1, "--workers", 1, "--out", out, "--no-plots", *FAST)
    (episode,) = lines(out / "episodes.jsonl")
    assert episode["error"] is None and episode["steps"] > 0


# -- 4. bad arguments, bad directories, full disks ----------------------------------------------

RUN = ["run", "--scenario", "head_on", "--policies", "straight", "--episodes", "1",
       "--workers", "1", "--no-plots", *FAST]


@pytest.mark.parametrize("args, message", [
    (["--seed", "-1"], "--seed"),
    (["--scenario-arg", "distance=Infinity"], "distance"),
    (["--scenario-arg", "distance=1e999"], "distance"),
    (["--scenario-arg", "lateral_offset_range=[0, NaN]"], "lateral_offset_range"),
])
def test_bad_arguments_write_nothing(tmp_path, args, message):
    out = tmp_path / "out"
    r = bench(*RUN, *args, "--out", out, check=False, timeout=120)
    _one_line_error(r)
    assert message in r.stderr and not out.exists()
    bench(*RUN, "--out", out)  # and a corrected run is not refused


def test_an_infinite_walker_count_is_a_bad_argument(tmp_path):
    out = tmp_path / "out"
    r = bench("run", "--scenario", "circle", "--scenario-arg", "n_agents=Infinity",
              "--policies", "straight", "--out", out, *FAST, check=False, timeout=120)
    _one_line_error(r)
    assert "n_agents" in r.stderr and not out.exists()


def test_an_out_that_is_a_file_or_under_a_file_is_a_bad_argument(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("keep me\n")
    for out in (afile, afile / "run"):
        r = bench(*RUN, "--out", out, check=False, timeout=120)
        _one_line_error(r)
        assert str(out) in r.stderr
    assert afile.read_text() == "keep me\n"


def test_an_unwritable_out_is_a_bad_argument(tmp_path):
    parent = tmp_path / "locked"
    parent.mkdir()
    # Root writes through file modes; an immutable directory refuses even root.
    if subprocess.run(["chattr", "+i", str(parent)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not available here")
    try:
        r = bench(*RUN, "--out", parent / "run", check=False, timeout=120)
    finally:
        subprocess.run(["chattr", "-i", str(parent)], check=True)
    _one_line_error(r)
    assert str(parent / "run") in r.stderr and not (parent / "run").exists()


def test_a_resume_with_an_incomplete_config_is_a_bad_argument(tmp_path):
    out = tmp_path / "run"
    bench(*RUN, "--out", out)
    config = json.loads((out / "config.json").read_text())
    for key in ("policies", "seed", "episodes", "scenario"):
        (out / "config.json").write_text(json.dumps({k: v for k, v in config.items()
                                                     if k != key}))
        r = bench("run", "--resume", out, "--no-plots", check=False, timeout=120)
        _one_line_error(r)
        assert "config.json" in r.stderr and repr(key) in r.stderr
    for key, value in (("seed", "zero"), ("episodes", [1]), ("seed", -1), ("max_cycles", 0)):
        (out / "config.json").write_text(json.dumps({**config, key: value}))
        r = bench("run", "--resume", out, "--no-plots", check=False, timeout=120)
        _one_line_error(r)
        assert "config.json" in r.stderr and key in r.stderr


def test_resume_of_a_compare_sub_run_names_the_command_that_finishes_it(tmp_path):
    out = tmp_path / "cmp"
    bench("compare", "--scenario", "head_on", "--policies", "straight", "--episodes", 1,
          "--workers", 1, "--out", out, "--no-plots", *FAST)
    (sub,) = (out / "runs").iterdir()
    r = bench("run", "--resume", sub, check=False, timeout=120)
    _one_line_error(r)
    assert f"recursive-crowd-bench compare --resume {out}" in r.stderr
    assert "compare-run" not in r.stderr
    config = json.loads((out / "config.json").read_text())
    (out / "config.json").write_text(json.dumps({k: v for k, v in config.items() if k != "runs"}))
    r = bench("compare", "--resume", out, check=False, timeout=120)
    _one_line_error(r)
    assert "config.json" in r.stderr and "'runs'" in r.stderr


def test_a_policy_module_that_exits_at_import_is_a_bad_argument(tmp_path):
    out = tmp_path / "out"
    r = bench("run", "--scenario", "head_on", "--policies", "tests.exits_at_import:policy",
              "--out", out, *FAST, check=False, timeout=120)
    _one_line_error(r)
    assert "tests.exits_at_import" in r.stderr and "sys.exit" in r.stderr and not out.exists()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_policy_that_exits_in_act_is_an_episode_error(tmp_path, workers):
    out = tmp_path / "exit"
    r = bench("run", "--scenario", "head_on", "--policies", f"{HERE}:exiting_policy,straight",
              "--episodes", 2, "--workers", workers, "--out", out, "--no-plots", *FAST,
              check=False)
    _no_failed_run(r)
    eps = lines(out / "episodes.jsonl")
    assert sorted(e["index"] for e in eps) == [0, 1]
    for e in eps:
        assert "sys.exit(5)" in e["error"] and e["record"]["positions"]


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MB file system of its own (root and mount(8) needed), unmounted afterwards."""
    where = tmp_path / "disk"
    where.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(where)],
                             capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("cannot mount a small tmpfs here")
    yield where
    subprocess.run(["umount", str(where)], check=True)


def test_a_full_disk_ends_with_one_line_and_resume_finishes(small_disk):
    out = small_disk / "run"
    # Fill all but a little: config.json fits, the episodes do not.
    (small_disk / "filler").write_bytes(b"\0" * (1024 * 1024 - 24 * 1024))
    r = bench("run", "--scenario", "head_on", "--policies", "straight", "--episodes", 6,
              "--workers", 1, "--out", out, "--no-plots", *FAST, check=False)
    _one_line_error(r, status=1)
    assert "No space left on device" in r.stderr
    assert f"recursive-crowd-bench run --resume {out}" in r.stderr
    (small_disk / "filler").unlink()
    bench("run", "--resume", out, "--no-plots", "--no-progress")
    assert sorted(e["index"] for e in lines(out / "episodes.jsonl")) == list(range(6))


def test_a_disk_full_before_the_run_is_set_up_says_to_run_again(small_disk):
    out = small_disk / "run"
    # No room at all: the directory cannot be held, a bad --out like an unwritable one.
    (small_disk / "filler").write_bytes(b"\0" * (1024 * 1024))
    r = bench(*RUN, "--out", out, check=False)
    _one_line_error(r)
    assert "No space left on device" in r.stderr and str(out) in r.stderr
    # One page left: the lock file fits, config.json does not; there is nothing to resume.
    (small_disk / "filler").write_bytes(b"\0" * (1024 * 1024 - 4096))
    r = bench(*RUN, "--out", out, check=False)
    _one_line_error(r, status=1)
    assert "No space left on device" in r.stderr and "run the same command again" in r.stderr
    (small_disk / "filler").unlink()
    bench(*RUN, "--out", out)
    assert len(lines(out / "episodes.jsonl")) == 1
