"""Targets that raise, return NaN, hang or die are recorded as failed with their reason; the run completes."""

import json

from ga_fitness_helpers import HERE, misbehaving

from ga_tune.benchmark_functions import bit_space
from ga_tune.config import TuneConfig
from ga_tune.executors import EvalTask, ProcessExecutor
from ga_tune.targets.python import PythonFunction
from ga_tune.tuner import start


def expected_status(params):
    mode = 2 * params["b0"] + params["b1"]
    return ["failed", "failed", "timeout" if params["b2"] else "killed", "ok"][mode]


def test_each_failure_kind_is_recorded_with_its_reason():
    target = PythonFunction(function="ga_fitness_helpers:misbehaving", python_path=HERE)
    cases = [(0, 0, 0), (0, 1, 0), (1, 0, 1), (1, 0, 0), (1, 1, 1)]
    tasks = [EvalTask(i, target, {"b0": a, "b1": b, "b2": c}, (7,)) for i, (a, b, c) in enumerate(cases)]
    results = {r.eval_id: r for r in ProcessExecutor(workers=2, timeout=2.0).run(tasks)}
    assert [results[i].status for i in range(5)] == ["failed", "failed", "timeout", "killed", "ok"]
    assert "RuntimeError: deliberate failure" in results[0].error
    assert "non-finite fitness nan" in results[1].error
    assert "timeout of 2.0 s" in results[2].error
    assert "exit code -9" in results[3].error
    assert results[4].fitness == 3.0 and results[4].error is None and results[4].fitness_per_seed == [3.0]
    assert all(results[i].fitness is None for i in range(4))
    assert len({r.worker for r in results.values()}) == 5  # a fresh process each


def test_a_run_with_misbehaving_evaluations_completes(tmp_path):
    config = TuneConfig(
        target="python",
        target_options={"function": "ga_fitness_helpers:misbehaving", "python_path": HERE},
        space=bit_space(6).to_dict(),
        population=8,
        generations=2,
        pairs=2,
        workers=2,
        timeout=2.0,
        seed=1,
    )
    summary = start(tmp_path / "run", config, progress=False)
    records = [json.loads(line) for line in (tmp_path / "run" / "journal.jsonl").read_text().splitlines()]
    assert summary.evaluations == len(records) == 8 + 2 * 4
    for record in records:
        assert record["status"] == expected_status(record["params"]), record
        if record["status"] == "ok":
            assert record["fitness"] == sum(record["params"].values())
        else:
            assert record["fitness"] is None and record["error"]
    assert {r["status"] for r in records} >= {"ok", "failed"}
    assert summary.failed == sum(r["status"] != "ok" for r in records) > 0


def test_misbehaving_helper_is_what_the_workers_run():
    assert misbehaving({"b0": 1, "b1": 1, "b2": 0}, 0) == (2.0, {})


def test_a_run_whose_every_candidate_fails_exits_1_naming_the_first_error(tmp_path, capsys):
    from ga_tune.cli import main

    space = tmp_path / "space.yaml"
    space.write_text("b0: {type: int, low: 0, high: 1}\n")
    argv = [
        "--target", "python", "--function", "ga_fitness_helpers:always_fails", "--python-path", HERE,
        "--space", str(space), "--population", "2", "--generations", "1", "--executor", "serial",
        "--out", str(tmp_path / "run"), "--no-progress",
    ]  # fmt: skip
    assert main(argv) == 1
    error = capsys.readouterr().err.strip()
    assert error.startswith("ga-tune: error: all ") and "the first with: KeyError: 'learning_rte'" in error
    assert str(tmp_path / "run" / "journal.jsonl") in error and "\n" not in error
    assert not (tmp_path / "run" / "best.yaml").exists()
    assert main(["resume", str(tmp_path / "run"), "--no-progress"]) == 1  # its resume finds the same failures
