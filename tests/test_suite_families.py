"""The benchmark suite's families (benchmarks/suite_families.py): optima, box, noise statistics, determinism."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

from suite_families import (  # noqa: E402
    DIMS,
    FAMILIES,
    FROZEN_FAMILIES,
    LANDSCAPES,
    NOISE_MODELS,
    SECOND_UNSEEN_FAMILIES,
    SECOND_UNSEEN_LANDSCAPES,
    TUNING_FAMILIES,
    UNSEEN_FAMILIES,
    UNSEEN_NOISE_MODELS,
    Objective,
    budget,
    make_problem,
)

ONE_PER_LANDSCAPE = {fam.landscape: name for name, fam in reversed(list(FAMILIES.items()))}


@pytest.mark.parametrize("landscape", LANDSCAPES)
@pytest.mark.parametrize("dim", DIMS)
def test_optimum_value_location_and_box(landscape, dim):
    for seed in (3, 4):
        p = make_problem(ONE_PER_LANDSCAPE[landscape], dim, seed)
        assert p.f_opt == pytest.approx(1.0, abs=1e-12)
        assert p.f_true(p.x_opt) == p.f_opt
        assert p.loss(p.x_opt) == 0.0
        assert np.array_equal(p.lower, np.full(dim, -5.0)) and np.array_equal(p.upper, np.full(dim, 5.0))
        limit = 4.5 if landscape == "peaks" else 4.0  # a polished peak may sit a little off its drawn centre
        assert np.all(np.abs(p.x_opt) <= limit)
        rng = np.random.default_rng(seed)
        far = rng.uniform(-5, 5, (400, dim))
        near = p.x_opt + rng.normal(0, 1e-3, (50, dim))
        assert np.all(p.f_true(far) > p.f_opt)
        assert np.all(p.f_true(near) > p.f_opt)
        # the normalisation: the mean excess over the cube x* + [-1, 1]^N is about 1
        cube = p.x_opt + rng.uniform(-1, 1, (4000, dim))
        assert np.mean(p.f_true(cube) - p.f_opt) == pytest.approx(1.0, rel=0.15)


@pytest.mark.parametrize("family", [*UNSEEN_FAMILIES, *SECOND_UNSEEN_FAMILIES])
@pytest.mark.parametrize("dim", DIMS)
def test_unseen_landscapes_have_their_optimum_where_drawn(family, dim):
    p = make_problem(family, dim, 5)
    assert p.f_opt == pytest.approx(1.0, abs=1e-12) and p.loss(p.x_opt) == 0.0
    assert np.all(np.abs(p.x_opt) <= 4.0)
    rng = np.random.default_rng(5)
    assert np.all(p.f_true(rng.uniform(-5, 5, (400, dim))) > p.f_opt)
    assert np.all(p.f_true(p.x_opt + rng.normal(0, 1e-3, (50, dim))) > p.f_opt)
    assert not (set(UNSEEN_FAMILIES) | set(SECOND_UNSEEN_FAMILIES)) & (set(FAMILIES) | set(TUNING_FAMILIES))
    if family in UNSEEN_FAMILIES:
        assert p.landscape not in LANDSCAPES
    else:  # the second check: a landscape no check had, or a noise level no tuning saw
        assert p.landscape in SECOND_UNSEEN_LANDSCAPES or p.noise in UNSEEN_NOISE_MODELS


def test_peaks_global_peak_is_the_highest_not_the_widest():
    for dim in DIMS:
        for seed in range(2):
            p = make_problem("peaks-additive", dim, seed)
            c, h, w = p.params["centres"], p.params["heights"], p.params["widths"]
            assert len(h) == 12
            k = int(np.argmin(np.linalg.norm(c - p.x_opt, axis=1)))
            assert h[k] == h.max() == 1.0
            assert w[k] < w.max() and w[k] == pytest.approx(w.max() / 1.3)  # the decoy is 1.3x wider
            # no other centre is within 2.5 widths, so the decoys are separate peaks
            d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=2)
            assert np.all(d[np.triu_indices(12, 1)] >= 2.5 * np.maximum.outer(w, w)[np.triu_indices(12, 1)] - 1e-9)
            # every other centre is a worse local minimum by at least 0.05 of the global height
            assert np.all(p.f_true(np.delete(c, k, axis=0)) - p.f_opt >= 0.05 / p.scale)


def test_ellipsoid_condition_and_rotation():
    for seed in range(5):
        p = make_problem("ellipsoid-linear", 5, seed)
        w = p.params["weights"]
        assert 1e3 <= w.max() / w.min() <= 1e4
        q = p.params["rotation"]
        assert np.allclose(q @ q.T, np.eye(5))
        assert np.max(np.abs(q - np.diag(np.diag(q)))) > 0.1  # really rotated


@pytest.mark.parametrize("name", [n for n in NOISE_MODELS if n != "none"])
def test_noise_mean_sd_and_mean_abs_difference(name):
    model = NOISE_MODELS[name]
    f, dist, n = 3.0, 2.0, 400_000
    z = np.random.default_rng(11).standard_normal((2, n))
    y = model.apply(np.full(n, f), np.full(n, dist), z[0])
    y2 = model.apply(np.full(n, f), np.full(n, dist), z[1])
    mean, sd = model.mean_sd(f, dist)
    assert abs(y.mean() - mean) < 5 * sd / math.sqrt(n)
    kurtosis = np.mean((y - y.mean()) ** 4) / y.var() ** 2
    assert y.std() == pytest.approx(sd, rel=5 * math.sqrt((kurtosis - 1) / (4 * n)))
    assert np.mean(np.abs(y - y2)) == pytest.approx(model.mean_abs_difference(f, dist), rel=0.05)


def test_noise_levels_in_objective_units():
    assert NOISE_MODELS["additive"].mean_sd(5.0, 1.0) == (5.0, 0.02)
    assert NOISE_MODELS["linear"].mean_sd(2.0, 1.0)[1] == pytest.approx(0.06)
    assert NOISE_MODELS["distance"].mean_sd(2.0, 3.0)[1] == pytest.approx(0.15)
    assert NOISE_MODELS["lognormal-moderate"].mean_sd(1.0, 0.0)[1] == pytest.approx(0.01, rel=1e-3)
    assert NOISE_MODELS["lognormal-severe"].mean_sd(1.0, 0.0)[1] == pytest.approx(2.16, rel=1e-2)
    assert NOISE_MODELS["additive"].mean_abs_difference(1.0, 0.0) == pytest.approx(2 * 0.02 / math.sqrt(math.pi))


@pytest.mark.parametrize("family", list(FAMILIES))
def test_true_noise_level_matches_repeated_evaluations(family):
    p = make_problem(family, 2, 7)
    x = p.x_opt + 0.3
    rng = np.random.default_rng(5)
    severe = p.noise == "lognormal-severe"
    pairs = 10_000 if severe else 2_000  # relative standard error 1.5 % in both cases
    diffs = [abs(p.f_noisy(x, rng) - p.f_noisy(x, rng)) for _ in range(pairs)]
    truth = p.true_noise_level(x)
    assert truth == p.noise_model.mean_abs_difference(p.f_true(x), float(np.linalg.norm(x - p.x_opt)))
    if p.noise == "none":
        assert truth == 0.0 and max(diffs) == 0.0
    else:
        assert np.mean(diffs) == pytest.approx(truth, rel=0.05)


def test_distance_noise_vanishes_at_the_optimum_and_lognormal_does_not():
    assert make_problem("sphere-distance", 5, 1).true_noise_level(make_problem("sphere-distance", 5, 1).x_opt) == 0.0
    p = make_problem("rosenbrock-lognormal", 5, 1)
    assert p.true_noise_level(p.x_opt) == pytest.approx(2 * 0.01 / math.sqrt(math.pi), rel=1e-3)


def test_determinism_per_seed_and_stream():
    for family in ONE_PER_LANDSCAPE.values():
        a, b = make_problem(family, 3, 42), make_problem(family, 3, 42)
        X = np.random.default_rng(0).uniform(-5, 5, (20, 3))
        assert np.array_equal(a.x_opt, b.x_opt) and np.array_equal(a.f_true(X), b.f_true(X))
        assert not np.array_equal(a.x_opt, make_problem(family, 3, 43).x_opt)
    # the landscape depends on (landscape, N, seed), not on the noise model
    assert np.array_equal(make_problem("sphere-none", 2, 9).x_opt, make_problem("sphere-distance", 2, 9).x_opt)
    p = make_problem("sphere-lognormal-severe", 2, 3)
    x = p.x_opt + 0.2
    def run(stream):
        obj = Objective(p, stream)
        return [obj(x) for _ in range(2100)]  # more than one seeded block of 1,024 draws

    first, again, other = run(1), run(1), run(2)
    assert first == again  # same (seed, stream, evaluation index): same value
    assert len(set(first)) == 2100 and len(set(first) & set(other)) == 0  # streams are independent
    obj = Objective(p, 1)
    [obj(x) for _ in range(5)]
    assert obj.n_evaluations == 5


@pytest.mark.parametrize("family", list(FROZEN_FAMILIES))
def test_frozen_noise_repeats_exactly_and_differs_between_nearby_points_as_stated(family):
    """A deterministic rough objective: every stream and every repeat gives one value at a point, and
    points 1e-6 apart differ by the stated mean absolute difference (that of the linear noise)."""
    p = make_problem(family, 5, 3)
    x = p.x_opt + 0.3
    a, b = Objective(p, 1), Objective(p, 2)
    assert a(x) == a(x) == b(x) != p.f_true(x)
    near = x + 1e-6 * np.random.default_rng(0).standard_normal((3000, 5))
    diffs = np.abs(np.diff([a(v) for v in near]))
    assert np.ptp(p.f_true(near)) < 1e-3 * p.true_noise_level(x)  # the landscape itself is flat over them
    assert np.mean(diffs) == pytest.approx(p.true_noise_level(x), rel=0.05)
    assert p.true_noise_level(x) == NOISE_MODELS["linear"].mean_abs_difference(p.f_true(x), 0.0)


def test_families_cover_the_suite_and_bad_input():
    assert {f.landscape for f in FAMILIES.values()} == set(LANDSCAPES)
    # every noise model in the suite, but the deterministic rough one, reported on its own (FROZEN_FAMILIES)
    assert {f.noise for f in FAMILIES.values()} == set(NOISE_MODELS) - {"frozen", *UNSEEN_NOISE_MODELS}
    assert {f.noise for f in FROZEN_FAMILIES.values()} == {"frozen"}
    pairs = {(f.landscape, f.noise) for f in FAMILIES.values()}
    assert {("sphere", "lognormal-severe"), ("sphere", "none"), ("rosenbrock", "none"), ("rosenbrock", "lognormal-moderate"),
            ("peaks", "additive"), ("peaks", "lognormal-moderate"), ("rugged", "additive")} <= pairs
    assert set(TUNING_FAMILIES) < set(FAMILIES) and 0.2 <= len(TUNING_FAMILIES) / len(FAMILIES) <= 0.4
    assert [budget(n) for n in DIMS] == [750, 1500, 2750]
    with pytest.raises(KeyError, match="nope"):
        make_problem("nope", 2, 0)
    with pytest.raises(ValueError, match="dim"):
        make_problem("sphere-none", 0, 0)


# ---------------------------------------------------------------------------------------------- the runner's report

import bench_suite  # noqa: E402


def _rec(method, seed, loss, family="peaks-additive", dim=2, **extra):
    p = FAMILIES[family]
    return {"family": family, "landscape": p.landscape, "noise": p.noise, "kind": p.kind, "noise_tag": p.noise_tag,
            "dim": dim, "seed": seed, "split": "tune", "method": method, "budget": budget(dim), "loss": loss,
            "nfev": budget(dim), "seconds": 1.0, "cpu_seconds": 1.0, **extra}


def test_report_cells_ratios_wrong_stops_and_targets():
    runs = []
    for seed, (pipe, ga, topo) in enumerate([(0.5, 0.01, True), (0.01, 0.01, True), (0.02, 0.01, False), (0.3, 0.02, True)]):
        runs.append(_rec("pipeline", seed, pipe, nfev=300, topology_stop=topo, noise_level=0.04, true_noise=0.02))
        runs.append(_rec("ga-full", seed, ga))
        runs.append(_rec("cma", seed, ga / 10))
    (cell,) = bench_suite.cells(runs, tuning=["peaks-additive"])
    assert cell.tuned and cell.seeds == 4 and cell.n_pipeline == 4
    assert cell.ratio_ga == pytest.approx((2 + 15) / 2)  # per-seed ratios 50, 1, 2, 15
    assert cell.ratio_cma == pytest.approx((20 + 150) / 2)
    assert cell.share == pytest.approx(300 / 750)
    assert cell.topo == 3 and cell.wrong == 2  # losses 0.5 and 0.3 exceed 10x the ga-full median 0.01
    assert cell.noise_ratio == pytest.approx(2.0) and cell.local_ratio is None
    (t1, t2, t3) = bench_suite.targets([cell])
    assert t1[1] and not t2[1] and t3[1] == ["peaks-additive N=2 [tuned] (2 of 4)"]
    text = bench_suite.report({"format": bench_suite.FORMAT, "sessions": [], "runs": runs}, bench_suite.session_info(),
                              ["peaks-additive"])
    assert "| peaks-additive | 2 | tuned | multimodal |" in text and "not met in 1 of 1 cells" in text


def test_report_tables_the_pipeline_told_the_noise_level():
    runs = []
    for seed, (told, ga, topo) in enumerate([(0.001, 0.01, True), (0.03, 0.01, True), (0.01, 0.01, False)]):
        runs.append(_rec("pipeline-noise", seed, told, family="sphere-distance", nfev=375 if topo else 750,
                         topology_stop=topo))
        runs.append(_rec("ga-full", seed, ga, family="sphere-distance"))
    text = bench_suite.report({"format": bench_suite.FORMAT, "sessions": [], "runs": runs}, bench_suite.session_info(),
                              ["sphere-distance"])
    # per-seed ratios 0.1, 3 and 1: median 1; shares 0.5, 0.5, 1: median 0.5; 2 of 3 stopped on topology
    assert "| sphere-distance | 2 | 0.01 | 0.01 | 1 | 0.5 | 2/3 |" in text


def test_runner_resumes_and_skips_done_runs(tmp_path, capsys):
    out = tmp_path / "r.json"
    args = ["--families", "sphere-none", "--dims", "2", "--seeds", "1", "--methods", "ga-full", "--out", str(out),
            "--markdown", str(tmp_path / "r.md")]
    bench_suite.main(args)
    first = bench_suite.load(out)["runs"]
    assert len(first) == 1 and first[0]["nfev"] == 750 and first[0]["loss"] >= 0
    capsys.readouterr()
    bench_suite.main(args)
    data = bench_suite.load(out)
    assert data["runs"] == first and len(data["sessions"]) == 2
    assert "0 runs to do (1 already in" in capsys.readouterr().err
