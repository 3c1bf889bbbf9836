"""Simulated work on Ray workers gives what the sequential run gives: the same demos (one writer),
the same evaluation trials and episodes with 1 or 2 workers, and a worker's errors as themselves."""

import dataclasses
from pathlib import Path

import pytest

from ray_helpers import same_datasets, start_local_ray
from tether.errors import TetherError
from tether.sim.demos import record_demos
from tether.sim.evaluation import evaluate_policy

TASK = "pineapple-table-bowl"
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def pool():
    start_local_ray()
    from tether.sim.workers import SimWorkers

    with SimWorkers(2) as workers:
        yield workers


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("seq") / "demos"
    record_demos(TASK, 2, 0, root)
    return root


def test_demos_recorded_on_workers_are_the_sequential_ones(pool, demos, tmp_path):
    seen = []
    res = record_demos(TASK, 2, 0, tmp_path / "demos", workers=pool,
                       progress=lambda a, k, ok: seen.append((a, k, ok)))
    assert res.successes == 2 and res.episodes == [0, 1]
    assert [a for a, _, _ in seen] == list(range(1, res.attempts + 1))  # committed in order
    assert same_datasets(demos, tmp_path / "demos") == 2


def _without_times(results):
    return [dataclasses.replace(r, decision_s=0.0, timings={}) for r in results]


def test_evaluation_on_two_workers_is_the_sequential_evaluation(pool, demos, tmp_path):
    kw = {"trials": 3, "seed": 4, "correspondence": "sift", "num_demos": 2}
    seq = evaluate_policy(TASK, demos, record_dir=tmp_path / "seq", **kw)
    arrived = []
    par = evaluate_policy(TASK, demos, record_dir=tmp_path / "par", workers=pool,
                          progress=lambda r: arrived.append(r.trial), **kw)
    assert sorted(arrived) == [0, 1, 2]
    assert [r.trial for r in par.results] == [0, 1, 2]
    assert _without_times(par.results) == _without_times(seq.results)  # success, reason, source, ...
    assert par.summary() | {"mean_decision_s": 0} == seq.summary() | {"mean_decision_s": 0}
    assert same_datasets(tmp_path / "seq", tmp_path / "par") == sum(not r.infeasible for r in seq.results)


def test_a_workers_error_is_the_error_the_sequential_run_raises(pool, demos):
    with pytest.raises(TetherError, match="unknown matcher 'nope'"):
        evaluate_policy(TASK, demos, trials=1, correspondence="nope", num_demos=1)
    with pytest.raises(TetherError, match="unknown matcher 'nope'"):
        evaluate_policy(TASK, demos, trials=1, correspondence="nope", num_demos=1, workers=pool)


def test_cells_evaluated_at_once_are_each_the_sequential_evaluation(pool, demos):
    from tether.sim.evaluation import evaluate_cells, make_cell

    kw = {"trials": 2, "seed": 5}
    specs = [{"correspondence": "sift", "num_demos": 2}, {"policy": "replay", "num_demos": 1}]
    seq = [evaluate_policy(TASK, demos, **kw, **s) for s in specs]
    seen = []
    par = evaluate_cells([make_cell(TASK, demos, **s) for s in specs], pool, **kw,
                         done=lambda j, res, span: seen.append((j, span >= 0)))
    assert sorted(seen) == [(0, True), (1, True)]
    for a, b in zip(par, seq, strict=True):
        assert _without_times(a.results) == _without_times(b.results)
        assert a.summary() | {"mean_decision_s": 0} == b.summary() | {"mean_decision_s": 0}
