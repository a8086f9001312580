"""run() with the real TAOptimizer: generational with the default process pool, asynchronous steady-state."""

import concurrent.futures as cf
import subprocess
import sys
import time

import numpy as np
import pytest

from tao_opt import TAOptimizer
from tao_opt.adapters import FunctionEvaluator, SubprocessEvaluator, run
from tao_opt.stopping.rules import MaxEvaluations


def bowl(x):
    return -float(np.sum((np.asarray(x) - 0.3) ** 2))


def consistent(opt, stats):
    records = opt.archive.records()
    told = sorted(r.id for r in records if r.status != "pending")
    assert sorted(stats.told_ids) == told and len(set(stats.told_ids)) == len(stats.told_ids)
    assert [r.id for r in records if r.status == "pending" and r.ask_time is not None] == []
    return records


def test_generational_default_pool_matches_serial_loop():
    settings = dict(population_size=6, seed=7, monitor=None, stop_rules=[MaxEvaluations(18)])
    parallel = TAOptimizer([(0, 1), (0, 1)], **settings)
    stats = run(parallel, bowl)
    serial = TAOptimizer([(0, 1), (0, 1)], **settings)
    while not serial.stop():
        for c in serial.ask():
            serial.tell(c, bowl(c.x))
    consistent(parallel, stats)
    # generational + results told in any order: the same seed gives the same run
    Xp, yp = parallel.archive.evaluated_arrays()
    Xs, ys = serial.archive.evaluated_arrays()
    assert np.allclose(np.sort(yp), np.sort(ys)) and len(yp) == 18


def test_asynchronous_steady_state_keeps_workers_busy():
    def uneven(x):  # uneven durations: results arrive out of order
        time.sleep(0.002 if x[0] < 0.5 else 0.02)
        return bowl(x)

    opt = TAOptimizer([(0, 1), (0, 1)], population_size=6, seed=1, mode="steady-state", monitor=None,
                      stop_rules=[MaxEvaluations(30)])
    asks = []
    original = opt.ask

    def recording_ask(n=None):
        out = original(n)
        asks.append((n, len(out), len(opt.pending) - len(out)))
        return out

    opt.ask = recording_ask
    with cf.ThreadPoolExecutor(max_workers=3) as pool:
        stats = run(opt, uneven, executor=pool, asynchronous=True)
    consistent(opt, stats)
    assert opt.n_evaluations >= 30 and stats.n_told == opt.n_evaluations
    # every ask refilled the free slots to 3 and steady-state answered in full, until the GA's rules said
    # stop: then nothing more went out while the last results came in (the run then ended). When the last
    # results arrive together, the run ends without an empty ask (timing: 1 run in 6 on a loaded machine)
    first_empty = next((i for i, (_, returned, _) in enumerate(asks) if returned == 0), len(asks))
    assert first_empty >= 10
    assert all(returned == n and before + n == 3 for n, returned, before in asks[:first_empty])
    assert all(returned == 0 for _, returned, _ in asks[first_empty:])
    assert opt.generation == opt.n_evaluations // 6


def test_subprocess_evaluator_with_taoptimizer(tmp_path):
    solver = str(__import__("pathlib").Path(__file__).resolve().parent / "helpers" / "fake_solver.py")
    ev = SubprocessEvaluator([sys.executable, solver, "sphere", "{input}", "{output}"], workdir_root=tmp_path,
                             names=["chord", "aoa"], cleanup_on_success=False)
    opt = TAOptimizer({"chord": (0, 1), "aoa": (-1, 1)}, population_size=4, seed=2, monitor=None,
                      stop_rules=[MaxEvaluations(8)])
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        stats = run(opt, ev, executor=pool)
    records = consistent(opt, stats)
    for r in records:
        assert r.value == pytest.approx(-float(np.sum(r.x**2)))
        assert (tmp_path / f"eval-{r.id:06d}" / "input.json").exists()


def test_lazy_imports():
    code = ("import sys, tao_opt.adapters as a; a.run; a.SubprocessEvaluator; a.TopologyStopper; a.OptunaCallback; "
            "print([m in sys.modules for m in ('distributed', 'cma', 'optuna', 'pymoo')]); "
            "a.PymooTermination; print('pymoo' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["[False, False, False, False]", "True"]
    assert isinstance(FunctionEvaluator(bowl).evaluate(np.zeros(2)).value, float)
