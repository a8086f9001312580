"""``noise_level=`` on TAOptimizer, minimize/maximize and TopologyStopper: a known N_L (or 0, a deterministic
objective) given to the default monitor, validated at the boundary, stored and checked on resume."""

import math

import numpy as np
import pytest

import tao_opt
from tao_opt import Archive, TAOptimizer
from tao_opt.adapters import TopologyStopper
from tao_opt.monitor import TopologyMonitor
from tao_opt.stopping import TopologyConvergence

BOUNDS = [(-2.0, 2.0)] * 2


def bowl(x):
    return float(np.sum((np.asarray(x, dtype=float) - 0.4) ** 2))


def noisy_bowl(seed):
    rng = np.random.default_rng(seed)
    return lambda x: bowl(x) + 0.01 * rng.standard_normal()


@pytest.mark.parametrize("level", [0.0, 0.0113])
def test_the_option_is_the_default_monitor_told_the_level(level):
    # the same run as TopologyMonitor(noise_level=...) given by hand: the same points, values and answer
    kw = dict(max_evaluations=600, seed=3, progress=False)
    a = tao_opt.minimize(noisy_bowl(1), BOUNDS, noise_level=level, **kw)
    b = tao_opt.minimize(noisy_bowl(1), BOUNDS, monitor=TopologyMonitor(noise_level=level), **kw)
    assert [tuple(r.x) for r in a.archive.records()] == [tuple(r.x) for r in b.archive.records()]
    assert a.nfev == b.nfev and np.array_equal(a.x, b.x) and a.fun == b.fun
    rows = a.archive.history()
    assert rows, "the monitor analysed the run"
    analysed = [r for r in rows if r.get("noise_level") is not None]
    assert analysed
    if level == 0:  # deterministic: a relative tolerance on the values, no replicates asked for
        assert all("noise-free" in str(r.get("noise_method")) for r in analysed)
    else:  # the level given, in every decision
        assert analysed and all(math.isclose(r["noise_level"], level) for r in analysed)
    assert not a.archive.records(source="replicate")


def test_a_noise_free_run_declared_so_stops_on_topology_reproducibly():
    # the case: a deterministic objective declared noise-free stops by topology, on every seed
    for seed in (1, 2, 3):
        r = tao_opt.minimize(bowl, BOUNDS, noise_level=0, max_evaluations=2000, seed=seed, progress=False)
        rules = [s.rule for s in r.stop_reasons]
        assert rules[0] == "topology-convergence", rules
        assert r.nfev < 1000 and bowl(r.x) < 1e-8


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "0.1", True, 1e200])
def test_a_bad_level_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="noise_level"):
        TAOptimizer(BOUNDS, noise_level=bad)
    with pytest.raises(ValueError, match="noise_level"):
        tao_opt.minimize(bowl, BOUNDS, noise_level=bad, max_evaluations=50, progress=False)
    with pytest.raises(ValueError, match="noise_level"):
        TopologyStopper(BOUNDS, noise_level=bad)
    # and where it was given before: refused when built, not after a generation of evaluations
    with pytest.raises(ValueError, match="noise_level"):
        TopologyMonitor(noise_level=bad)
    with pytest.raises(ValueError, match="noise_level"):
        TopologyConvergence(noise_level=bad)


@pytest.mark.parametrize("monitor", [TopologyMonitor(), None])
def test_with_your_own_monitor_the_level_goes_to_it(monitor):
    with pytest.raises(ValueError, match=r"noise_level configures the default monitor.*TopologyMonitor\(noise_level"):
        TAOptimizer(BOUNDS, noise_level=0.1, monitor=monitor)
    if monitor is not None:
        with pytest.raises(ValueError, match="noise_level configures the default monitor"):
            TopologyStopper(BOUNDS, noise_level=0.1, monitor=monitor)


def test_the_level_is_stored_and_checked_on_resume(tmp_path):
    path = tmp_path / "run.sqlite"
    opt = TAOptimizer(BOUNDS, seed=1, archive=path, noise_level=0.05, max_evaluations=100)
    for c in opt.ask():
        opt.tell(c, bowl(c.x))
    opt.archive.close()
    again = TAOptimizer(BOUNDS, seed=1, archive=path, noise_level=0.05, max_evaluations=100)
    assert again.monitor.noise_level == 0.05
    again.archive.close()
    for other in (None, 0.0, 0.06):
        with pytest.raises(ValueError, match=r"noise_level=.* differs from the value stored .*stored 0\.05"):
            TAOptimizer(BOUNDS, seed=1, archive=path, noise_level=other, max_evaluations=100)


def test_an_archive_written_before_the_setting_resumes_and_is_not_checked_for_it(tmp_path):
    path = tmp_path / "old.sqlite"
    opt = TAOptimizer(BOUNDS, seed=1, archive=path, max_evaluations=100)
    for c in opt.ask():
        opt.tell(c, bowl(c.x))
    opt.archive.close()
    with Archive(path) as a:  # what an archive of an earlier version holds: no noise_level setting
        settings = dict(a.get_meta("ga_settings"))
        settings.pop("noise_level")
        a.set_meta("ga_settings", settings)
    old = TAOptimizer(BOUNDS, seed=1, archive=path, max_evaluations=100)
    assert old.monitor.noise_level is None and old.generation == 1
    old.archive.close()
    # the level its monitor used is not recorded, so it cannot be checked; the stored settings stay as they were
    TAOptimizer(BOUNDS, seed=1, archive=path, noise_level=0.0, max_evaluations=100).archive.close()
    with Archive(path) as a:
        assert "noise_level" not in a.get_meta("ga_settings")
    # other settings are still checked
    with pytest.raises(ValueError, match="population_size"):
        TAOptimizer(BOUNDS, seed=1, archive=path, population_size=7, max_evaluations=100)


def test_the_stopper_keeps_its_no_replicate_monitor_with_the_level():
    s = TopologyStopper(BOUNDS, maximize=False, noise_level=0)
    assert s.monitor.noise_level == 0 and s.monitor.replicate_budget == 0
    assert TopologyStopper(BOUNDS).monitor.noise_level is None


def test_the_stopper_stores_its_level_and_checks_it_on_resume(tmp_path):
    path = tmp_path / "stopper.sqlite"
    TopologyStopper(BOUNDS, maximize=False, noise_level=0, archive=path).archive.close()
    TopologyStopper(BOUNDS, maximize=False, noise_level=0, archive=path).archive.close()
    with pytest.raises(ValueError, match=r"noise_level=0\.5 differs from the value stored"):
        TopologyStopper(BOUNDS, maximize=False, noise_level=0.5, archive=path)


def test_the_level_given_to_your_own_monitor_is_the_same_setting(tmp_path):
    # written the earlier documented way, resumed with the option (and back): one run, one setting
    path = tmp_path / "monitor.sqlite"
    a = TAOptimizer(BOUNDS, seed=1, archive=path, monitor=TopologyMonitor(noise_level=0.05), max_evaluations=100)
    a.archive.close()
    b = TAOptimizer(BOUNDS, seed=1, archive=path, noise_level=0.05, max_evaluations=100)
    b.archive.close()
    c = TAOptimizer(BOUNDS, seed=1, archive=path, monitor=TopologyMonitor(noise_level=0.05), max_evaluations=100)
    c.archive.close()
    with pytest.raises(ValueError, match=r"noise_level=None differs from the value stored .*stored 0\.05"):
        TAOptimizer(BOUNDS, seed=1, archive=path, max_evaluations=100)


def test_an_archive_written_before_the_setting_resumes_with_its_own_monitor(tmp_path):
    path = tmp_path / "older.sqlite"
    TAOptimizer(BOUNDS, seed=1, archive=path, monitor=TopologyMonitor(noise_level=0.05),
                max_evaluations=100).archive.close()
    with Archive(path) as a:  # an earlier version stored no noise_level
        settings = dict(a.get_meta("ga_settings"))
        settings.pop("noise_level")
        a.set_meta("ga_settings", settings)
    again = TAOptimizer(BOUNDS, seed=1, archive=path, monitor=TopologyMonitor(noise_level=0.05), max_evaluations=100)
    assert again.monitor.noise_level == 0.05
    again.archive.close()


def test_a_float32_level_is_taken_without_a_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert TAOptimizer(BOUNDS, noise_level=np.float32(0.25)).monitor.noise_level == 0.25
        with pytest.raises(ValueError, match="noise_level"):
            TopologyMonitor(noise_level=np.float32(-1.0))
