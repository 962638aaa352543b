"""``recursive-crowd-bench perf``: the speed targets of issue #8, each beside a baseline timed in
the same run, in ``perf.json`` and a PNG of how the costs grow.

Sections (every figure a median; ``--quick`` runs a reduced version of each, for CI smoke
tests, in well under a minute):

- ``kernel``: forward log-likelihood of a 100-frame, 26-dim window under every primitive of the
  shipped library, by the kernels (the active backend and the pure-numpy path), beside the
  emission GEMM alone (the floor) and a loop of hmmlearn ``score`` calls over the same models;
  also ``viterbi_all`` and ``recognise`` on a level-1 sequence.
- ``startup``: a fresh process importing the environment and the reference policies and
  loading the shipped library, against a fresh process doing a bare ``import numpy``; which
  heavy modules (hmmlearn, scikit-learn, numba, ...) were imported on the way.
- ``decision``: the decisions of level-2 agents in ``six_agents`` that ran the recursion (target
  selection over every walker in range, the level-1 model of the target, recognition, Viterbi,
  synthesis), timed inside ``decide``; a sample of them recomputed with hmmlearn scoring
  (``score`` and ``decode`` per model: :class:`HmmlearnScoring`) on the same state, timed the same
  way, and checked to give the same plan.
- ``episodes``: whole episodes in one process (after a warm-up episode): ``six_agents`` with six
  ``estimating`` walkers and ``circle`` with 20, against real time.
- ``env``: ``benchmarks.perf_env.run_perf`` (steps/s against MPE ``simple_spread``, growth of
  the step cost with the number of walkers).
- ``library``: ``policies.primitives.build_library`` of 200 primitives on all cores, against the
  60 s budget.
- ``scaling``: the decision time against the number of primitives (the library subset or tiled
  with perturbed copies) and against the level, for ``perf.png``.

Usage::

    recursive-crowd-bench perf [--quick] [--out DIR] [--only SECTIONS] [--blas-threads N]
    python -m benchmarks.perf --quick
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from policies.primitives.library import json_default

from .machine import cpu_model
from .perf_recognition import median_ms, time_interleaved

SECTIONS = ("kernel", "startup", "decision", "episodes", "env", "library", "scaling")
HEAVY_MODULES = ("hmmlearn", "sklearn", "scipy", "numba", "matplotlib", "torch", "mpe2")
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
    "library_build": "<= 60 s",
}


# --------------------------------------------------------------------------------------------
# machine and load


def load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def blas_threads() -> Any:
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    return [{"api": i.get("internal_api"), "threads": i.get("num_threads")}
            for i in threadpool_info()]


def machine() -> dict[str, Any]:
    from policies.primitives import kernels

    versions = {}
    for mod in ("numpy", "numba", "hmmlearn", "pymunk", "pettingzoo", "mpe2"):
        try:
            module = __import__(mod)
            versions[mod] = getattr(module, "__version__", None)
        except ImportError:
            versions[mod] = None
    return {"cpu": cpu_model(), "nproc": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "kernel_backend": kernels.backend(),
            "blas_threads": blas_threads(), **versions}


def _p95_ms(values: Sequence[float]) -> float:
    return 1e3 * float(np.percentile(values, 95))


def _target(name: str, value: float, unit: str, baseline: str | None,
            baseline_value: float | None, ratio: float | None, met: bool | None,
            note: str = "") -> dict[str, Any]:
    return {"name": name, "value": value, "unit": unit, "baseline": baseline,
            "baseline_value": baseline_value, "ratio": ratio, "target": TARGETS.get(name),
            "met": met, "note": note}


# --------------------------------------------------------------------------------------------
# hmmlearn scoring (the straightforward implementation the kernels are compared with)


def _masked_hmm_class():
    from hmmlearn import hmm

    class MaskedGaussianHMM(hmm.GaussianHMM):
        """hmmlearn's diagonal GaussianHMM whose emission log-densities sum only the observed
        dims of each frame (``mask_``, a (T, D) bool array; None: all dims)."""

        mask_ = None

        def _compute_log_likelihood(self, X):
            if self.mask_ is None:
                return super()._compute_log_likelihood(X)
            var = self._covars_  # (S, D) for covariance_type "diag"
            w = self.mask_[:, None, :]
            terms = np.log(2.0 * np.pi * var)[None] + (X[:, None, :] - self.means_[None]) ** 2 \
                / var[None]
            return -0.5 * np.where(w, terms, 0.0).sum(axis=-1)

    return MaskedGaussianHMM


class HmmlearnScoring:
    """``forward_loglik``, ``viterbi`` and ``recognise`` of ``policies.primitives.kernels``
    computed with one hmmlearn model per primitive (``score`` and ``decode``, uniform start).

    The hmmlearn models are built once per library, outside any timing (``models``).
    """

    def __init__(self):
        self._models: dict[int, tuple[Any, list]] = {}
        self._cls = None

    def models(self, library) -> list:
        key = id(library)
        if key not in self._models:
            from policies.primitives.training import to_hmmlearn

            if self._cls is None:
                self._cls = _masked_hmm_class()
            built = []
            for m in range(library.n_primitives):
                h = to_hmmlearn(library, m, start="uniform")
                h.__class__ = self._cls
                built.append(h)
            self._models[key] = (library, built)
        return self._models[key][1]

    @staticmethod
    def _dense(library, X, mask):
        from policies.primitives.kernels import EmissionFeatures

        if isinstance(X, EmissionFeatures):  # the reasoner's features: score their sequence
            X, mask = X.sequence, X.mask
        x = np.asarray(X, dtype=float)
        if mask is None:
            return x, None
        w = np.asarray(mask)
        if w.shape != x.shape or w.dtype != bool:
            from policies.primitives.kernels import _runs

            runs = _runs(mask, x.shape[0], x.shape[1])
            w = np.zeros(x.shape, dtype=bool)
            for a, b, dims in runs:
                w[a:b] = dims
        return np.where(w, x, 0.0), w

    @staticmethod
    def _check_start(start):
        if start != "uniform":
            raise ValueError("HmmlearnScoring builds uniform-start models only")

    def forward_loglik(self, library, X, mask=None, start="uniform"):
        self._check_start(start)
        x, w = self._dense(library, X, mask)
        out = np.empty(library.n_primitives)
        for m, h in enumerate(self.models(library)):
            h.mask_ = w
            out[m] = h.score(x)
        return out

    def viterbi(self, library, m, X, mask=None, start="uniform"):
        self._check_start(start)
        x, w = self._dense(library, X, mask)
        h = self.models(library)[int(m)]
        h.mask_ = w
        logprob, states = h.decode(x, algorithm="viterbi")
        return float(logprob), np.asarray(states, dtype=np.intp)

    def viterbi_many(self, library, ms, X, mask=None, start="uniform"):
        return [self.viterbi(library, m, X, mask, start) for m in ms]

    def recognise(self, library, X, mask=None, start="uniform"):
        from policies.primitives.kernels import Recognition

        scores = self.forward_loglik(library, X, mask, start)
        best = int(np.argmax(scores))
        logprob, states = self.viterbi(library, best, X, mask, start)
        # the Viterbi score of every primitive, which the reference policies rank fallbacks by
        ranking = np.array([self.viterbi(library, m, X, mask, start)[0]
                            for m in range(library.n_primitives)])
        return Recognition(best, float(scores[best]), states, logprob, library.n_primitives,
                           ranking)


@contextmanager
def scoring_with(policy, scoring):
    """Make ``policy``'s reasoner score with ``scoring`` (an :class:`HmmlearnScoring`) inside
    the block."""
    reasoner = policy.reasoner
    saved = reasoner.scoring
    try:
        reasoner.scoring = scoring
        yield
    finally:
        reasoner.scoring = saved


# --------------------------------------------------------------------------------------------
# kernel


def _window(library, n_frames: int, rng, m: int) -> np.ndarray:
    states = np.sort(rng.integers(0, library.n_states, n_frames))
    noise = rng.normal(size=(n_frames, library.n_dims))
    return library.means[m, states] + noise * np.sqrt(library.variances[m, states])


def bench_kernel(quick: bool, seed: int = 0) -> dict[str, Any]:
    from policies.primitives import kernels, load_default_library

    library = load_default_library()
    rng = np.random.default_rng(seed)
    m_true = int(rng.integers(library.n_primitives))
    x = _window(library, 100, rng, m_true)
    level1 = np.concatenate([x, _window(library, 150, rng, m_true)])
    mask = np.zeros(level1.shape, dtype=bool)
    mask[:100, [0, 1, 2, 23, 24, 25]] = True  # the reasoner's default recognition dims
    mask[100:, 23:26] = True  # horizon: partner dims only
    active = kernels.backend()
    scoring = HmmlearnScoring()
    models = scoring.models(library)

    def with_backend(name, f):
        def run():
            kernels.set_backend(name)
            try:
                return f()
            finally:
                kernels.set_backend(active_request)
        return run

    active_request = "numba" if active == "numba" else "numpy"
    cases: dict[str, Callable[[], Any]] = {
        "emission_gemm": lambda: kernels.emission_loglik(library, x),
        "forward": lambda: kernels.forward_loglik(library, x),
        "viterbi_all": lambda: kernels.viterbi_all(library, x),
        "recognise_level1": lambda: kernels.recognise(library, level1, mask=mask),
        "forward_level1": lambda: kernels.forward_loglik(library, level1, mask=mask),
    }
    if active == "numba":
        cases["forward_numpy"] = with_backend("numpy", lambda: kernels.forward_loglik(library, x))
        cases["recognise_level1_numpy"] = with_backend(
            "numpy", lambda: kernels.recognise(library, level1, mask=mask))

    def hmmlearn_loop():
        for h in models:
            h.mask_ = None
            h.score(x)

    ref = np.array([h.score(x) for h in models])
    got = kernels.forward_loglik(library, x)
    max_rel = float(np.max(np.abs(got - ref) / np.maximum(np.abs(ref), 1e-300)))
    rec = kernels.recognise(library, level1, mask=mask)
    full = kernels.forward_loglik(library, level1, mask=mask)
    repeats, hmm_repeats = (8, 1) if quick else (60, 5)
    med, med_cpu = time_interleaved(cases, repeats, hmmlearn_loop, hmm_repeats)
    return {
        "library": {"n_primitives": library.n_primitives, "n_states": library.n_states,
                    "n_dims": library.n_dims, "checksum": library.checksum},
        "backend": active, "window_frames": 100, "level1_frames": int(level1.shape[0]),
        "repeats": {"kernels": repeats, "hmmlearn": hmm_repeats},
        "median_ms": med, "median_cpu_ms": med_cpu,
        "hmmlearn_over_forward": med["hmmlearn_loop"] / med["forward"],
        "forward_over_gemm": med["forward"] / med["emission_gemm"],
        "hmmlearn_per_model_ms": med["hmmlearn_loop"] / library.n_primitives,
        "forward_vs_hmmlearn_max_rel_diff": max_rel,
        "recognise_equals_argmax": bool(rec.primitive == int(np.argmax(full))),
        "recognise_candidates": int(rec.candidates),
        "load_average": load_average(),
    }


# --------------------------------------------------------------------------------------------
# start-up

_STARTUP_CODE = """
import json, sys, time
t0 = time.perf_counter()
import numpy
t1 = time.perf_counter()
import recursive_crowd_env
import policies.baselines, policies.estimating, policies.recursive, policies.registry
from policies.primitives import load_default_library
load_default_library()
t2 = time.perf_counter()
print(json.dumps({"numpy_s": t1 - t0, "rest_s": t2 - t1, "total_s": t2 - t0,
                  "heavy": [m for m in HEAVY if m in sys.modules]}))
"""

_NUMPY_CODE = """
import json, time
t0 = time.perf_counter()
import numpy
print(json.dumps({"total_s": time.perf_counter() - t0}))
"""


def _fresh(code: str) -> tuple[dict[str, Any], float]:
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=root, env=env)
    wall = time.perf_counter() - t0
    return json.loads(out.stdout.strip().splitlines()[-1]), wall


def bench_startup(quick: bool) -> dict[str, Any]:
    code = _STARTUP_CODE.replace("HEAVY", repr(HEAVY_MODULES))
    runs = 2 if quick else 7
    full, bare, full_wall, bare_wall = [], [], [], []
    heavy: set[str] = set()
    _fresh(_NUMPY_CODE)  # warm the file cache once
    _fresh(code)
    for _ in range(runs):  # alternate, so that load hits both alike
        res, wall = _fresh(_NUMPY_CODE)
        bare.append(res["total_s"])
        bare_wall.append(wall)
        res, wall = _fresh(code)
        full.append(res["total_s"])
        full_wall.append(wall)
        heavy.update(res["heavy"])
    return {"runs": runs,
            "imports_and_library_s": statistics.median(full),
            "bare_numpy_s": statistics.median(bare),
            "process_wall_s": statistics.median(full_wall),
            "bare_numpy_process_wall_s": statistics.median(bare_wall),
            "heavy_modules_imported": sorted(heavy),
            "load_average": load_average()}


# --------------------------------------------------------------------------------------------
# decisions


_STATE = ("target", "anchors", "committed_until", "plan", "plan_step", "explanation",
          "acting_level")


def _snapshot(policy) -> dict[str, Any]:
    snap = {k: getattr(policy, k) for k in _STATE}
    snap["anchors"] = dict(snap["anchors"])
    snap["recognitions"] = policy.reasoner.recognitions if policy.reasoner else 0
    snap["rng"] = policy.rng.bit_generator.state
    return snap


def _restore(policy, snap: dict[str, Any]) -> None:
    for k in _STATE:
        setattr(policy, k, snap[k])
    policy.anchors = dict(snap["anchors"])
    if policy.reasoner:
        policy.reasoner.recognitions = snap["recognitions"]
    policy.rng.bit_generator.state = snap["rng"]


class DecisionProbe:
    """Wraps ``policy.decide``: times every call, keeps the times of those that ran the
    recursion (``responded``), and recomputes up to ``compare`` of them with ``scoring`` on the
    same state, timed the same way, recording whether the plan and primitives agree. The
    episode goes on with the fast result."""

    def __init__(self, policy, scoring: HmmlearnScoring | None = None, compare: int = 0,
                 log: dict[str, list] | None = None):
        self.policy = policy
        self.scoring = scoring
        self.compare = compare
        self.log = log if log is not None else {"responded": [], "all": [], "hmmlearn": [],
                                                 "paired_fast": [], "agree": []}
        self._decide = policy.decide
        policy.decide = self
        if getattr(policy, "level", None) == 0:  # level 0 never decides: time its act()
            self.log.setdefault("level0_acts", [])
            self._act = policy.act
            policy.act = self._timed_act

    def _timed_act(self, observation, info):
        if int(info["step"]) % self.policy.decision_period:
            return self._act(observation, info)
        t0 = time.perf_counter()
        out = self._act(observation, info)
        self.log["level0_acts"].append(time.perf_counter() - t0)
        return out

    def __call__(self, info, step):
        policy = self.policy
        comparing = self.scoring is not None and len(self.log["hmmlearn"]) < self.compare
        before = _snapshot(policy) if comparing else None
        n0 = policy.reasoner.recognitions if policy.reasoner else 0
        t0 = time.perf_counter()
        self._decide(info, step)
        elapsed = time.perf_counter() - t0
        self.log["all"].append(elapsed)
        responded = bool(policy.reasoner and policy.reasoner.recognitions > n0)
        if not responded:
            return
        self.log["responded"].append(elapsed)
        # 2 for a level-2 decision that models its partner deciding, 1 where the partner is
        # seen in the middle of a maneuver and modelled as keeping it
        self.log.setdefault("recognitions", []).append(policy.reasoner.recognitions - n0)
        if before is None:
            return
        fast = _snapshot(policy)
        _restore(policy, before)
        with scoring_with(policy, self.scoring):
            t0 = time.perf_counter()
            self._decide(info, step)
            slow_elapsed = time.perf_counter() - t0
        slow = _snapshot(policy)
        _restore(policy, fast)
        self.log["hmmlearn"].append(slow_elapsed)
        self.log["paired_fast"].append(elapsed)
        self.log["agree"].append(_same_decision(fast, slow))


def _same_decision(a: dict[str, Any], b: dict[str, Any]) -> bool:
    ea, eb = a["explanation"] or {}, b["explanation"] or {}
    keys = ("level", "target", "primitive", "predicted_primitive")
    if any(ea.get(k) != eb.get(k) for k in keys):
        return False
    if (a["plan"] is None) != (b["plan"] is None):
        return False
    return a["plan"] is None or bool(np.allclose(a["plan"], b["plan"], rtol=1e-9, atol=1e-12))


def run_decisions(make_policies: Callable[[list[str]], dict[str, Any]], scenario: str,
                  seeds: Sequence[int], max_steps: int, scoring=None, compare: int = 0,
                  scenario_kwargs: dict | None = None) -> dict[str, list]:
    """Play episodes with every policy's ``decide`` wrapped by a :class:`DecisionProbe`."""
    import recursive_crowd_env
    from policies.rollout import run_episode

    log: dict[str, list] = {"responded": [], "all": [], "hmmlearn": [], "paired_fast": [],
                            "agree": [], "level0_acts": []}
    for seed in seeds:
        env = recursive_crowd_env.parallel_env(scenario=scenario,
                                               scenario_kwargs=scenario_kwargs,
                                               max_cycles=max_steps)
        policies = make_policies(list(env.possible_agents))
        probes = [DecisionProbe(p, scoring, compare, log) for p in policies.values()]
        run_episode(env, policies, seed=seed, max_steps=max_steps, record_decisions=False)
        del probes
        env.close()
    return log


def warm_kernels(library=None) -> float:
    """Run every kernel once on the floored library the reasoners score with (or ``library``),
    so that a JIT backend has compiled (or loaded from its cache) what the decisions call;
    returns the seconds it took."""
    from policies.primitives import kernels
    from policies.recursive import RecursiveLevelPolicy

    t0 = time.perf_counter()
    if library is None:
        probe = RecursiveLevelPolicy(level=1)
        probe.reset(0)
        library = probe.reasoner.library
    rng = np.random.default_rng(0)
    x = _window(library, 40, rng, 0)
    mask = np.zeros(x.shape, dtype=bool)
    mask[:20, [0, 1, 2, 23, 24, 25]] = True
    mask[20:, 23:26] = True
    kernels.recognise(library, x, mask=mask)
    kernels.forward_loglik(library, x, mask=mask)
    kernels.viterbi_all(library, x, mask=mask)
    kernels.viterbi(library, 0, x, mask=mask)
    return time.perf_counter() - t0


def _level_policies(level: int, library=None, **kwargs):
    from policies.recursive import RecursiveLevelPolicy

    def make(agents):
        return {a: RecursiveLevelPolicy(level=level, library=library, **kwargs) for a in agents}
    return make


def bench_decision(quick: bool) -> dict[str, Any]:
    from policies.recursive import RecursiveLevelPolicy

    scoring = HmmlearnScoring()
    warm_s = warm_kernels()
    probe = RecursiveLevelPolicy(level=2)
    probe.reset(0)
    scoring.models(probe.reasoner.library)  # the floored library; built outside any timing
    seeds = [0] if quick else [0, 1, 2]
    log = run_decisions(_level_policies(2), "six_agents", seeds, 700 if quick else 2000,
                        scoring=scoring, compare=1 if quick else 8)
    resp = log["responded"]
    out: dict[str, Any] = {"episodes": len(seeds), "decisions": len(log["all"]),
                           "warm_up_s": warm_s,
                           "responding_decisions": len(resp), "load_average": load_average()}
    if resp:
        out.update(median_ms=median_ms(resp), p95_ms=_p95_ms(resp), max_ms=1e3 * max(resp),
                   all_decisions_median_ms=median_ms(log["all"]))
        by_count: dict[int, list[float]] = {}
        for elapsed, n in zip(resp, log.get("recognitions", []), strict=True):
            by_count.setdefault(n, []).append(elapsed)
        out["by_recognitions"] = {str(n): {"decisions": len(ts), "median_ms": median_ms(ts)}
                                  for n, ts in sorted(by_count.items())}
    if log["hmmlearn"]:
        ratios = [s / f for s, f in zip(log["hmmlearn"], log["paired_fast"], strict=True)]
        out.update(hmmlearn_median_ms=median_ms(log["hmmlearn"]),
                   paired_fast_median_ms=median_ms(log["paired_fast"]),
                   hmmlearn_over_fast=statistics.median(ratios),
                   compared=len(ratios), same_decision=all(log["agree"]))
    return out


# --------------------------------------------------------------------------------------------
# episodes


def _episode(scenario: str, spec: str, seed: int, max_steps: int,
             scenario_kwargs: dict | None = None) -> dict[str, Any]:
    import recursive_crowd_env
    from policies.registry import make_policy
    from policies.rollout import run_episode

    env = recursive_crowd_env.parallel_env(scenario=scenario, scenario_kwargs=scenario_kwargs,
                                           max_cycles=max_steps)
    policies = {a: make_policy(spec) for a in env.possible_agents}
    c0, t0 = time.process_time(), time.perf_counter()
    record = run_episode(env, policies, seed=seed, max_steps=max_steps,
                         record_decisions=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim = record.steps * record.dt
    env.close()
    return {"seed": seed, "steps": record.steps, "simulated_s": sim, "wall_s": wall,
            "cpu_s": cpu, "realtime_factor": sim / wall, "cpu_realtime_factor": sim / cpu,
            "collisions": len(record.collisions)}


def bench_episodes(quick: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"warm_up_s": warm_kernels()}  # first use: JIT, library, caches
    plans = {"six_agents": ("six_agents", None, [0] if quick else [0, 1, 2],
                            400 if quick else 2000),
             "circle_20": ("circle", {"n_agents": 20}, [0] if quick else [0, 1],
                           200 if quick else 2000)}
    for key, (scenario, kwargs, seeds, steps) in plans.items():
        runs = [_episode(scenario, "estimating", s, steps, kwargs) for s in seeds]
        out[key] = {"runs": runs, "max_steps": steps,
                    "median_wall_s": statistics.median(r["wall_s"] for r in runs),
                    "median_simulated_s": statistics.median(r["simulated_s"] for r in runs),
                    "median_realtime_factor": statistics.median(r["realtime_factor"]
                                                                for r in runs),
                    "median_cpu_realtime_factor": statistics.median(r["cpu_realtime_factor"]
                                                                    for r in runs)}
    out["load_average"] = load_average()
    return out


# --------------------------------------------------------------------------------------------
# environment


def bench_env(quick: bool) -> dict[str, Any]:
    try:
        from benchmarks import perf_env
    except ImportError as exc:
        return {"skipped": f"benchmarks.perf_env unavailable ({exc})"}
    if quick:
        res = perf_env.run_perf(counts=(3, 6, 20), growth=(2, 20, 100, 200), repeats=1,
                                min_time=0.05)
    else:
        res = perf_env.run_perf(counts=(3, 6, 20), growth=perf_env.GROWTH, repeats=5,
                                min_time=0.5)
    res["load_average"] = load_average()
    return res


# --------------------------------------------------------------------------------------------
# library build


def bench_library(quick: bool) -> dict[str, Any]:
    from policies.primitives import build_library, load_default_library

    n_rec = 2 if quick else 100
    t0 = time.perf_counter()
    lib = build_library(seed=0, n_recordings=n_rec, n_jobs=None, progress=False)
    wall = time.perf_counter() - t0
    shipped = load_default_library()
    return {"n_primitives": lib.n_primitives, "n_recordings": n_rec, "workers": os.cpu_count(),
            "wall_s": wall, "per_primitive_s": wall / lib.n_primitives,
            "same_as_shipped": (lib.checksum == shipped.checksum) if n_rec == 100 else None,
            "load_average": load_average()}


# --------------------------------------------------------------------------------------------
# scaling


def sized_library(library, n: int, seed: int = 0):
    """``n`` primitives: the first ``n`` of ``library`` or, beyond its size, tiled copies whose
    means move by one standard deviation of the scoring variances (the trained ones floored
    by ``policies.recursive.scoring_floor``), so that no two are equal but the copies stay as
    plausible as the originals (a hard case for recognise's pruning)."""
    from policies.primitives.library import PrimitiveLibrary
    from policies.recursive import scoring_floor

    m = library.n_primitives
    if n <= m:
        return library.subset(np.arange(n))
    idx = np.arange(n) % m
    rng = np.random.default_rng(seed)
    means = library.means[idx].copy()
    sd = np.sqrt(np.maximum(library.variances[idx], scoring_floor()))
    means[m:] += sd[m:] * rng.standard_normal(means[m:].shape)
    return PrimitiveLibrary(library.startprob[idx], library.transmat[idx], means,
                            library.variances[idx], labels=[library.labels[i] for i in idx],
                            conditions=[library.conditions[i] for i in idx],
                            seeds=[library.seeds[i] for i in idx], frame=library.frame,
                            dt=library.dt, variance_floor=library.variance_floor,
                            info={"tiled_from": library.checksum, "n": int(n)})


def bench_scaling(quick: bool) -> dict[str, Any]:
    from policies.primitives import load_default_library

    base = load_default_library()
    sizes = (50, 200, 800) if quick else (50, 100, 200, 400, 800)
    levels = (0, 1, 2) if quick else (0, 1, 2, 3, 4)
    steps = 400 if quick else 1400
    by_size, by_level = [], []
    warm_kernels()
    for n in sizes:
        lib = sized_library(base, n)
        log = run_decisions(_level_policies(2, library=lib), "six_agents", [0], steps)
        by_size.append({"n_primitives": n, "responding_decisions": len(log["responded"]),
                        "median_ms": median_ms(log["responded"]) if log["responded"] else None})
    for level in levels:
        log = run_decisions(_level_policies(level), "six_agents", [0], steps)
        timed = log["responded"] if level > 0 else log["level0_acts"]
        by_level.append({"level": level, "decisions": len(timed),
                         "median_ms": median_ms(timed) if timed else None,
                         "timed": "decisions that ran the recursion" if level else
                                  "act() at decision steps (level 0 walks on: no recursion)"})
    return {"by_primitives": by_size, "by_level": by_level, "steps_per_episode": steps,
            "load_average": load_average()}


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


# --------------------------------------------------------------------------------------------
# targets and report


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


def run(quick: bool = False, only: Sequence[str] | None = None, out: Path | None = None,
        progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the sections (all by default) and return the result; with ``out``, write
    ``perf.json`` and ``perf.png`` there."""
    sections = list(only or SECTIONS)
    unknown = [s for s in sections if s not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown sections {unknown}; known: {SECTIONS}")
    started = time.perf_counter()
    res: dict[str, Any] = {"quick": quick, "sections": sections,
                           "load_average_start": load_average(), "machine": machine()}
    bench = {"kernel": bench_kernel, "startup": bench_startup, "decision": bench_decision,
             "episodes": bench_episodes, "env": bench_env, "library": bench_library,
             "scaling": bench_scaling}
    for name in SECTIONS:
        if name in sections:
            if progress:
                progress(f"{name} (load {load_average()})")
            t0 = time.perf_counter()
            res[name] = bench[name](quick)
            res[name]["section_s"] = time.perf_counter() - t0
    res["load_average_end"] = load_average()
    res["elapsed_s"] = time.perf_counter() - started
    res["targets"] = targets(res)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        png = plot(res, out / "perf.png")
        res["plot"] = str(png) if png else None
        (out / "perf.json").write_text(json.dumps(res, indent=1, default=json_default) + "\n")
    return res


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="a reduced run of every section (CI smoke test, < 60 s)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="where perf.json and perf.png go (default: results/perf-<time>)")
    parser.add_argument("--only", default=None, metavar="SECTIONS",
                        help=f"comma-separated subset of: {', '.join(SECTIONS)}")
    parser.add_argument("--blas-threads", default=None, metavar="N",
                        help="BLAS threads while measuring: a number, or 'default' for "
                             "numpy's default (one per CPU); default: as in effect (the "
                             "benchmark CLI sets 1 unless OPENBLAS_NUM_THREADS is set)")


def main_from_args(args: argparse.Namespace) -> int:
    only = [s.strip() for s in args.only.split(",") if s.strip()] if args.only else None
    if only:
        unknown = [s for s in only if s not in SECTIONS]
        if unknown:
            sys.stderr.write(f"recursive-crowd-bench: error: unknown perf sections {unknown}; "
                             f"known: {', '.join(SECTIONS)}\n")
            return 2
    out = args.out or Path("results") / time.strftime("perf-%Y%m%d-%H%M%S")
    limiter = _blas_limit(args.blas_threads)
    try:
        res = run(quick=args.quick, only=only, out=out,
                  progress=lambda s: print(f"perf: {s}", file=sys.stderr, flush=True))
    finally:
        if limiter is not None:
            limiter.unregister()
    print(format_report(res))
    print(f"\nresults: {out / 'perf.json'}")
    if res.get("plot"):
        print(f"plot: {res['plot']}")
    return 0


def _blas_limit(value):
    if value is None:
        return None
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        sys.stderr.write("perf: --blas-threads needs threadpoolctl; ignored\n")
        return None
    n = os.cpu_count() if value == "default" else int(value)
    return threadpool_limits(limits=n, user_api="blas")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.perf",
                                     description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return main_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
