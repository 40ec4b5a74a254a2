"""The Dask executor on a real LocalCluster bound to loopback."""

import json

import pytest
import yaml

distributed = pytest.importorskip("distributed")

from ga_fitness_helpers import HERE  # noqa: E402

from ga_tune.benchmark_functions import bit_space  # noqa: E402
from ga_tune.config import TuneConfig  # noqa: E402
from ga_tune.executors import DaskExecutor, EvalTask  # noqa: E402
from ga_tune.targets.python import PythonFunction  # noqa: E402
from ga_tune.tuner import start  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    ) as local:
        yield local


def test_dask_runs_a_small_ga(tmp_path, cluster):
    config = TuneConfig(
        target="python",
        target_options={"function": "ga_tune.benchmark_functions:onemax"},
        space=bit_space(16).to_dict(),
        population=6,
        generations=3,
        pairs=2,
        executor="dask",
        dask_address=cluster.scheduler_address,
        timeout=60.0,
    )
    summary = start(tmp_path / "run", config, progress=False)
    records = [json.loads(line) for line in (tmp_path / "run" / "journal.jsonl").read_text().splitlines()]
    assert sorted(r["eval_id"] for r in records) == list(range(6 + 3 * 4)) and summary.failed == 0
    for record in records:
        assert record["fitness"] == sum(record["params"].values())
    assert summary.best_fitness == max(r["fitness"] for r in records)
    # no --workers with a scheduler address: as many evaluations at once as the cluster has threads
    assert yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["workers"] == 2


def test_dask_isolates_failures_and_timeouts(cluster):
    target = PythonFunction(function="ga_fitness_helpers:misbehaving", python_path=HERE)
    executor = DaskExecutor(address=cluster.scheduler_address, timeout=2.0)
    try:
        tasks = [
            EvalTask(0, target, {"b0": 0, "b1": 0, "b2": 0}, (0,)),
            EvalTask(1, target, {"b0": 1, "b1": 0, "b2": 1}, (0,)),
            EvalTask(2, target, {"b0": 1, "b1": 1, "b2": 1}, (0,)),
        ]
        results = {r.eval_id: r for r in executor.run(tasks)}
    finally:
        executor.close()
    assert (results[0].status, results[1].status, results[2].status) == ("failed", "timeout", "ok")
    assert results[2].fitness == 3.0


def test_unreachable_scheduler_is_a_config_error():
    from ga_tune.errors import ConfigError

    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler"):
        DaskExecutor(address="tcp://127.0.0.1:1", connect_timeout=2.0)


@pytest.mark.slow
def test_local_process_cluster_from_the_cli_flag(tmp_path):
    """--dask-address local: a cluster of worker processes on 127.0.0.1, non-daemonic so that they can isolate."""
    config = TuneConfig(
        target="python",
        target_options={"function": "ga_tune.benchmark_functions:onemax"},
        space=bit_space(8).to_dict(),
        population=4,
        generations=1,
        pairs=1,
        executor="dask",
        dask_address="local",
        workers=2,
    )
    summary = start(tmp_path / "run", config, progress=False)
    assert summary.evaluations == 6 and summary.failed == 0


def test_an_existing_client_serves_the_run_and_stays_open(tmp_path, cluster):
    with distributed.Client(cluster) as client:
        executor = DaskExecutor(client=client, timeout=60.0)
        config = TuneConfig(
            target="python",
            target_options={"function": "ga_tune.benchmark_functions:onemax"},
            space=bit_space(8).to_dict(),
            population=4,
            generations=2,
            pairs=1,
            workers=2,
            executor="dask",
        )
        summary = start(tmp_path / "run", config, progress=False, executor=executor)
        assert summary.evaluations == 4 + 2 * 2 and summary.failed == 0
        assert client.submit(sum, [1, 2]).result() == 3  # the run left the caller's client open


def test_daemonic_workers_are_refused_before_the_run_folder_is_made(tmp_path, cluster, monkeypatch):
    import ga_tune.executors
    from ga_tune.errors import ConfigError

    monkeypatch.setattr(ga_tune.executors, "_can_fork", lambda: False)  # what a daemonic worker answers
    config = TuneConfig(
        target="python",
        target_options={"function": "ga_tune.benchmark_functions:onemax"},
        space=bit_space(4).to_dict(),
        executor="dask",
        dask_address=cluster.scheduler_address,
    )
    with pytest.raises(ConfigError, match="are daemonic and cannot isolate evaluations"):
        start(tmp_path / "run", config, progress=False)
    assert not (tmp_path / "run").exists()
