"""Executors: the process pool and a Dask cluster (loopback) give exactly the
results of evaluation in this process; bad executor options are refused; the
pool dies with a killed planner."""

import sys

import pytest

from planner.evaluation import Evaluator
from planner.mdp_phase import MdpPhase
from planner.mdp_time import MdpTime
from planner.parallel import ExecutorError, SerialExecutor, evaluate_all, open_executor
from planner.problem import load_problem
from tests.runs.conftest import killed_leaves_nothing


def fingerprint(result):
    return ([(p["cost"], p["evaluations"], p["action"]) for p in result.passes],
            result.trajectory.key(), result.evaluations, result.cache_hits)


def run(method, problem, executor):
    return method.run(problem, evaluator=Evaluator(problem, executor=executor))


def test_process_pool_and_serial_give_identical_results():
    problem = load_problem("three-link")
    time_method = MdpTime(stages=3, points=3, max_passes=2)
    phase_method = MdpPhase(max_passes=1)
    serial_t = run(time_method, problem, None)
    serial_p = run(phase_method, problem, None)
    with open_executor("local", 2, problem=problem) as pool:
        pooled_t = run(time_method, problem, pool)
        pooled_p = run(phase_method, problem, pool)
    in_order = run(time_method, problem, SerialExecutor())
    assert fingerprint(pooled_t) == fingerprint(serial_t) == fingerprint(in_order)
    assert fingerprint(pooled_p) == fingerprint(serial_p)
    assert pooled_t.best.result.energy_J == serial_t.best.result.energy_J


@pytest.fixture
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None,
                                       protocol="tcp://")
    try:
        yield cluster
    finally:
        cluster.close()


def test_dask_cluster_on_loopback_gives_identical_results(dask_cluster):
    address = dask_cluster.scheduler_address
    assert address.startswith("tcp://127.0.0.1:")
    problem = load_problem("single-link-min-energy")
    method = MdpTime(stages=5, max_passes=3)
    serial = run(method, problem, None)
    with open_executor("dask", scheduler=address, problem=problem) as ex:
        remote = run(method, problem, ex)
        trajs = [problem.initial_time_domain()] * 2
        assert [e.cost for e in evaluate_all(ex, problem, trajs)] == \
            [problem.evaluate(t).cost for t in trajs]
    assert fingerprint(remote) == fingerprint(serial)


@pytest.mark.parametrize("kwargs, message", [
    ({"kind": "local", "workers": 0}, "--workers"),
    ({"kind": "dask"}, "--scheduler"),
    ({"kind": "cluster"}, "not one of"),
    ({"kind": "dask", "scheduler": "tcp://127.0.0.1:9", "timeout": 1.0},
     "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'"),
])
def test_bad_executor_options_name_what_is_wrong(kwargs, message):
    with pytest.raises(ExecutorError, match=message):
        with open_executor(**kwargs):
            pass


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
@pytest.mark.parametrize("settle_s", [1.0, 0.0], ids=["at work", "while importing"])
def test_the_worker_pool_dies_with_a_killed_planner(settle_s):
    # killed at once, the planner dies before its workers have imported anything: they
    # know its pid from the start and do not take their new parent for it
    killed_leaves_nothing([sys.executable, "-m", "v15hil.cli", "plan", "three-link", "--method",
                           "mdp-time", "--workers", "2", "--executor", "local", "--quiet"],
                          children=2, what="the worker pool", settle_s=settle_s)
