"""The fast paths compute the same numbers as the slow ones.

- the kernels against hmmlearn ``score`` / ``decode`` on the shipped library's primitives;
- the numba backend against the pure-numpy path (skipped when numba is missing);
- ``recognise`` against ``argmax(forward_loglik)`` + ``viterbi``, and its pruning bound;
- a level-2 decision with the kernels against the same decision scored with hmmlearn;
- a smoke test of ``recursive-crowd-bench perf --quick``.

No timing is asserted anywhere.
"""

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from policies.primitives import kernels as K
from policies.primitives import load_default_library
from policies.recursive import floor_variances, scoring_floor

from .conftest import BACKENDS

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def shipped():
    return load_default_library()


@pytest.fixture(scope="module")
def floored(shipped):
    return floor_variances(shipped, scoring_floor())


def window(lib, m, n, rng):
    st = np.sort(rng.integers(0, lib.n_states, n))
    return lib.means[m, st] + rng.normal(size=(n, lib.n_dims)) * np.sqrt(lib.variances[m, st])


def level1(lib, rng, m=None, n_obs=100, horizon=150, partial=False):
    """A sequence as the reasoner builds it: own velocity and partner dims over the window
    (the partner seen only in part of it if ``partial``), partner dims over the horizon."""
    m = int(rng.integers(lib.n_primitives)) if m is None else m
    x = window(lib, m, n_obs + horizon, rng)
    mask = np.zeros(x.shape, dtype=bool)
    mask[:n_obs, 0:3] = True
    mask[n_obs // 3 if partial else 0:, 23:26] = True
    x[~mask] = 0.0
    return x, mask


def hmmlearn_models(lib, start="uniform"):
    from policies.primitives.training import to_hmmlearn

    return [to_hmmlearn(lib, m, start=start) for m in range(lib.n_primitives)]


# ------------------------------------------------------------------ kernels vs hmmlearn


@pytest.mark.parametrize("backend", BACKENDS, indirect=True)
def test_kernels_match_hmmlearn_on_the_shipped_library(shipped, backend):
    rng = np.random.default_rng(0)
    models = hmmlearn_models(shipped)
    for x in (window(shipped, 17, 100, rng), window(shipped, 123, 60, rng),
              rng.normal(size=(40, shipped.n_dims))):
        ref = np.array([h.score(x) for h in models])
        np.testing.assert_allclose(K.forward_loglik(shipped, x), ref, rtol=1e-9)
        vit, last = K.viterbi_all(shipped, x)
        for m in (0, 17, 123, shipped.n_primitives - 1):
            lp, path = models[m].decode(x, algorithm="viterbi")
            assert vit[m] == pytest.approx(lp, rel=1e-9)
            assert last[m] == path[-1]
            got_lp, got_path = K.viterbi(shipped, m, x)
            assert got_lp == pytest.approx(lp, rel=1e-9)
            np.testing.assert_array_equal(got_path, path)
        found = K.recognise(shipped, x)
        assert found.primitive == int(np.argmax(ref))
        assert found.loglik == pytest.approx(ref.max(), rel=1e-9)


@pytest.mark.parametrize("backend", BACKENDS, indirect=True)
def test_masked_kernels_match_masked_hmmlearn(floored, backend):
    """Per-frame masks (the reasoner's sequences) against hmmlearn models that sum only the
    observed dims (benchmarks.perf.HmmlearnScoring, the decision benchmark's baseline)."""
    from benchmarks.perf import HmmlearnScoring

    scoring = HmmlearnScoring()
    sub = floored.subset(np.arange(0, floored.n_primitives, 10))
    rng = np.random.default_rng(1)
    for partial in (False, True):
        x, mask = level1(sub, rng, partial=partial)
        ref = scoring.forward_loglik(sub, x, mask)
        np.testing.assert_allclose(K.forward_loglik(sub, x, mask=mask), ref, rtol=1e-9)
        found = K.recognise(sub, x, mask=mask)
        slow = scoring.recognise(sub, x, mask)
        assert found.primitive == slow.primitive
        assert found.loglik == pytest.approx(slow.loglik, rel=1e-9)
        np.testing.assert_array_equal(found.states, slow.states)


# ------------------------------------------------------------------ numba vs numpy


def _both(f):
    saved = K._requested
    try:
        K.set_backend("numpy")
        a = f()
        K.set_backend("numba")
        b = f()
    finally:
        K._requested = saved
    return a, b


@pytest.mark.skipif(not K._load_numba(), reason="numba is not installed")
def test_numba_path_equals_numpy_path(shipped, floored):
    rng = np.random.default_rng(2)
    far = rng.normal(size=(80, shipped.n_dims)) + 50.0
    long_seq = np.concatenate([window(shipped, 5, 300, rng), window(shipped, 9, 300, rng)])
    x1, m1 = level1(floored, rng, partial=True)
    cases = [(shipped, window(shipped, 3, 100, rng), None), (shipped, far, None),
             (shipped, long_seq, None), (floored, x1, m1),
             (floored, x1, slice(23, 26)), (shipped, far[:1], None)]
    for (lib, x, mask), start in itertools.product(cases, ("uniform", "first")):
        a, b = _both(lambda lib=lib, x=x, mask=mask, start=start:
                     K.forward_loglik(lib, x, mask=mask, start=start))
        np.testing.assert_allclose(b, a, rtol=1e-12)
        (va, la), (vb, lb) = _both(lambda lib=lib, x=x, mask=mask, start=start:
                                   K.viterbi_all(lib, x, mask=mask, start=start))
        np.testing.assert_allclose(vb, va, rtol=1e-12)
        np.testing.assert_array_equal(lb, la)
        for m in (0, 7):
            (pa, sa), (pb, sb) = _both(lambda lib=lib, x=x, mask=mask, start=start, m=m:
                                       K.viterbi(lib, m, x, mask=mask, start=start))
            assert pb == pytest.approx(pa, rel=1e-12)
            np.testing.assert_array_equal(sb, sa)
        ra, rb = _both(lambda lib=lib, x=x, mask=mask, start=start:
                       K.recognise(lib, x, mask=mask, start=start))
        assert ra.primitive == rb.primitive
        assert rb.loglik == pytest.approx(ra.loglik, rel=1e-12)
        np.testing.assert_array_equal(ra.states, rb.states)
    # precomputed emissions, in two blocks, and a sliding window
    blocks = [K.emissions(floored, x1[:100], mask=m1[0]), K.emissions(floored, x1[100:],
                                                                       mask=slice(23, 26))]
    a, b = _both(lambda: K.forward_loglik(floored, blocks))
    np.testing.assert_allclose(b, a, rtol=1e-12)
    ra, rb = _both(lambda: K.recognise(floored, blocks))
    assert ra.primitive == rb.primitive and rb.loglik == pytest.approx(ra.loglik, rel=1e-12)


@pytest.mark.skipif(not K._load_numba(), reason="numba is not installed")
def test_numba_exp_is_numpy_exp_to_rounding():
    """The polynomial exp inside the numba forward, on the whole clipped range."""
    import numba

    @numba.njit
    def poly_exp(q):
        out = np.empty_like(q)
        for j in range(q.size):
            kf = math.floor(q[j] * K._LOG2E + 0.5)
            r = (q[j] - kf * K._LN2_HI) - kf * K._LN2_LO
            p = K._T13 * r + K._T12
            for c in (K._T11, K._T10, K._T9, K._T8, K._T7, K._T6, K._T5, K._T4, K._T3,
                      K._T2, 1.0, 1.0):
                p = p * r + c
            out[j] = p * 2.0 ** kf
        return out

    q = np.concatenate([np.linspace(-K._CLIP, K._CLIP, 200001), [0.0, -1e-300, 1e-12]])
    np.testing.assert_allclose(poly_exp(q), np.exp(q), rtol=5e-16, atol=0)


def test_backend_selection():
    saved = K._requested
    try:
        K.set_backend("numpy")
        assert K.backend() == "numpy"
        K.set_backend("auto")
        assert K.backend() == ("numba" if K._load_numba() else "numpy")
        with pytest.raises(ValueError):
            K.set_backend("fortran")
    finally:
        K._requested = saved
    code = ("import os, policies.primitives.kernels as K; print(K.backend())")
    for value, expected in (("numpy", "numpy"),
                            ("auto", "numba" if K._load_numba() else "numpy")):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True, cwd=ROOT, env={**_env(), K.BACKEND_ENV: value})
        assert out.stdout.strip() == expected


def _env():
    import os

    return {k: v for k, v in os.environ.items() if k != K.BACKEND_ENV}


# ------------------------------------------------------------------ recognise


def test_log_path_count_counts_paths():
    for n_frames, n_states in itertools.product(range(1, 7), range(1, 5)):
        paths = [p for p in itertools.product(range(n_states), repeat=n_frames)
                 if all(b - a in (0, 1) for a, b in itertools.pairwise(p))]
        assert K.log_path_count(n_frames, n_states) == pytest.approx(math.log(len(paths)))


@pytest.mark.parametrize("backend", BACKENDS, indirect=True)
def test_recognise_is_argmax_of_forward(floored, backend):
    rng = np.random.default_rng(3)
    seqs = [level1(floored, rng), level1(floored, rng, partial=True),
            level1(floored, rng, n_obs=30, horizon=20),
            (rng.normal(size=(50, floored.n_dims)), None),
            (np.zeros((20, floored.n_dims)), np.zeros((20, floored.n_dims), bool))]
    for x, mask in seqs:
        for start in ("uniform", "first"):
            scores = K.forward_loglik(floored, x, mask=mask, start=start)
            vit, _ = K.viterbi_all(floored, x, mask=mask, start=start)
            # the pruning bound: Viterbi <= forward <= Viterbi + log(number of paths)
            bound = K.log_path_count(len(x), floored.n_states)
            assert np.all(scores >= vit - 1e-9 * np.abs(vit))
            assert np.all(scores <= vit + bound + 1e-9 * np.abs(vit))
            found = K.recognise(floored, x, mask=mask, start=start)
            best = int(np.argmax(scores))
            assert found.primitive == best
            assert found.loglik == pytest.approx(scores[best], rel=1e-12, abs=1e-12)
            lp, path = K.viterbi(floored, best, x, mask=mask, start=start)
            assert found.viterbi == pytest.approx(lp, rel=1e-12, abs=1e-12)
            np.testing.assert_array_equal(found.states, path)
            assert 1 <= found.candidates <= floored.n_primitives
            # the ranking it returns is viterbi_all's, and viterbi_many is viterbi per model
            vit_found = found.viterbi_scores
            np.testing.assert_allclose(vit_found, vit, rtol=1e-12, atol=1e-12)
            ms = [int(m) for m in np.argsort(-vit, kind="stable")[:8]]
            for m, (lp_m, path_m) in zip(ms, K.viterbi_many(floored, ms, x, mask=mask,
                                                              start=start), strict=True):
                lp_1, path_1 = K.viterbi(floored, m, x, mask=mask, start=start)
                assert lp_m == pytest.approx(lp_1, rel=1e-12, abs=1e-12)
                np.testing.assert_array_equal(path_m, path_1)
    # nothing observed: every Viterbi score is the same, every primitive is a candidate
    assert K.recognise(floored, *seqs[-1]).candidates == floored.n_primitives


@pytest.mark.parametrize("backend", BACKENDS, indirect=True)
def test_emission_features_give_what_the_sequence_gives(floored, shipped, backend):
    """recognise and viterbi_many on EmissionFeatures computed once: the numbers of passing
    the sequence and its mask to each (the reasoner computes the features once per response);
    features belong to their library and carry their mask."""
    rng = np.random.default_rng(11)
    seqs = [level1(floored, rng), level1(floored, rng, partial=True),
            (rng.normal(size=(40, floored.n_dims)), None),
            (np.zeros((20, floored.n_dims)), np.zeros((20, floored.n_dims), bool))]
    for x, mask in seqs:
        features = K.emission_features(floored, x, mask)
        assert len(features) == len(x)
        for start in ("uniform", "first"):
            want = K.recognise(floored, x, mask=mask, start=start)
            got = K.recognise(floored, features, start=start)
            assert (got.primitive, got.loglik, got.viterbi, got.candidates) == \
                (want.primitive, want.loglik, want.viterbi, want.candidates)
            np.testing.assert_array_equal(got.states, want.states)
            np.testing.assert_array_equal(got.viterbi_scores, want.viterbi_scores)
            ms = [int(m) for m in np.argsort(-want.viterbi_scores, kind="stable")[:8]]
            for (lp_f, path_f), (lp_x, path_x) in zip(
                    K.viterbi_many(floored, ms, features, start=start),
                    K.viterbi_many(floored, ms, x, mask=mask, start=start), strict=True):
                assert lp_f == lp_x
                np.testing.assert_array_equal(path_f, path_x)
    features = K.emission_features(floored, *seqs[0])
    with pytest.raises(ValueError, match="another library"):
        K.recognise(shipped, features)
    with pytest.raises(ValueError, match="carry their mask"):
        K.viterbi_many(floored, [0], features, mask=seqs[0][1])
    with pytest.raises(TypeError, match="recognise and viterbi_many only"):
        K.forward_loglik(floored, features)


# ------------------------------------------------------------------ decisions


@pytest.mark.parametrize("backend", BACKENDS, indirect=True)
def test_decision_equals_decision_scored_with_hmmlearn(backend):
    """Level-2 agents in six_agents: sampled decisions recomputed, on the same state, with
    hmmlearn score/decode per model give the same target, primitives and plan."""
    from benchmarks.perf import HmmlearnScoring, level_policies, run_decisions

    log = run_decisions(level_policies(2), "six_agents", [0], 350, scoring=HmmlearnScoring(),
                        compare=2)
    assert len(log["agree"]) == 2
    assert all(log["agree"])


def test_episode_with_and_without_pruning_agrees():
    """Level-1 walkers of head_on decide the same with recognise as with the full forward and
    argmax (the straightforward scoring the policies used before recognise)."""
    from benchmarks.perf import level_policies, run_decisions

    def full(library, X, mask=None, start="uniform"):
        if isinstance(X, K.EmissionFeatures):  # what the reasoner passes
            X, mask = X.sequence, X.mask
        scores = K.forward_loglik(library, X, mask=mask, start=start)
        best = int(np.argmax(scores))
        lp, states = K.viterbi(library, best, X, mask=mask, start=start)
        vit, _ = K.viterbi_all(library, X, mask=mask, start=start)
        return K.Recognition(best, float(scores[best]), states, lp, library.n_primitives, vit)

    outcomes = []
    original = K.recognise
    for fn in (original, full):
        made = {}

        def make(agents, made=made):
            made.update(level_policies(1)(agents))
            return made

        K.recognise = fn
        try:
            log = run_decisions(make, "head_on", [0], 300)
        finally:
            K.recognise = original
        assert log["responded"]
        outcomes.append({a: (p.reasoner.recognitions, p.explanation.get("primitive"),
                             None if p.plan is None else p.plan.copy())
                         for a, p in made.items()})
    for agent, (n, prim, plan) in outcomes[0].items():
        n2, prim2, plan2 = outcomes[1][agent]
        assert (n, prim) == (n2, prim2)
        assert (plan is None) == (plan2 is None)
        if plan is not None:
            np.testing.assert_allclose(plan, plan2, rtol=1e-12)


def test_common_frames_is_intersect1d():
    """The arithmetic shortcut for unbroken runs of steps gives intersect1d's indices, and
    windows with gaps fall back to it."""
    from policies.recursive import _common_frames

    rng = np.random.default_rng(0)
    for _ in range(3000):
        a0, b0 = rng.integers(0, 40, size=2)
        a = np.arange(a0, a0 + rng.integers(0, 25))
        b = np.arange(b0, b0 + rng.integers(0, 25))
        if len(a) > 3 and rng.random() < 0.3:
            a = np.delete(a, rng.integers(1, len(a) - 1))
        ia, ib = _common_frames(a, b)
        _, ja, jb = np.intersect1d(a, b, assume_unique=True, return_indices=True)
        np.testing.assert_array_equal(ia, ja)
        np.testing.assert_array_equal(ib, jb)


def test_target_selection_equals_one_prediction_per_walker():
    """select_target's one array operation over the walkers in range picks the walker, and
    the time, that one constant-velocity prediction and one path comparison per walker do."""
    from benchmarks.perf import level_policies, run_decisions
    from policies.prediction import straight_line
    from policies.recursive import RecursiveLevelPolicy
    from recursive_crowd_env.constants import DT

    checked = []
    original = RecursiveLevelPolicy.select_target

    def checking(self, info):
        best, best_time, paths = original(self, info)
        own = self.intended_path(info)
        expected, expected_time = None, np.inf
        for name in info.get("neighbours", {}):
            track = self.memory.tracks[name]
            path = straight_line(track.positions[track.count - 1],
                                 track.velocities[track.count - 1], self.horizon)
            np.testing.assert_array_equal(paths[name], path)
            gap = np.hypot(*(own - path).T)
            hit = np.flatnonzero(gap < self.safety_distance)
            t = float((hit[0] + 1) * DT) if hit.size else np.inf
            if t < expected_time:
                expected, expected_time = name, t
        assert (best, best_time) == (expected, expected_time)
        checked.append(best is not None)
        return best, best_time, paths

    RecursiveLevelPolicy.select_target = checking
    try:
        run_decisions(level_policies(1), "six_agents", [0], 400)
    finally:
        RecursiveLevelPolicy.select_target = original
    assert any(checked) and not all(checked)  # both outcomes were exercised


def test_cached_plans_are_what_synthesis_gives():
    """Every (primitive, node) plan a crowd of reasoners shares is the expected-mode synthesis
    of that node, read-only, with its side."""
    from benchmarks.perf import level_policies, run_decisions
    from policies.recursive import RecursiveReasoner

    made = {}

    def make(agents):
        made.update(level_policies(2)(agents))
        return made

    run_decisions(make, "six_agents", [0], 400)
    reasoner = next(iter(made.values())).reasoner
    cache = reasoner._plans
    assert cache and all(p.reasoner._plans is cache for p in made.values())
    for (m, state), (plan, side) in cache.items():
        _, outputs = K.synthesize(reasoner.library, m, state, reasoner.horizon,
                                  mode="expected")
        np.testing.assert_array_equal(plan, outputs[:, 0:3])
        assert not plan.flags.writeable
        assert side == int(RecursiveReasoner._side(outputs[:, 0:3]))


# ------------------------------------------------------------------ benchmark smoke test


def test_perf_quick_smoke(tmp_path):
    out = tmp_path / "perf"
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "perf", "--quick", "--out",
                           str(out)], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads((out / "perf.json").read_text())
    assert (out / "perf.png").stat().st_size > 0
    names = {t["name"] for t in data["targets"]}
    assert {"kernel_vs_hmmlearn", "kernel_vs_gemm", "startup", "decision_median",
            "episode_six_agents", "episode_circle_20", "library_build"} <= names
    for t in data["targets"]:
        assert t["baseline"] is None or t["baseline"]
    assert data["machine"]["nproc"] >= 1 and data["load_average_start"] is not None
    assert data["kernel"]["recognise_equals_argmax"]
    assert data["decision"]["same_decision"]
    assert "hmmlearn" not in data["startup"]["heavy_modules_imported"]
    # decisions that weighed one and two partners, each timed
    rows = {r["partners"]: r for r in data["partners"]["by_partners"]}
    assert {1, 2} <= set(rows) and all(rows[n]["decisions"] > 0 for n in (1, 2))
    assert "decision time against partners" in proc.stdout
    assert "| target |" in proc.stdout
