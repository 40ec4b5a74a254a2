"""Every worker busy: the steady-state GA breeds a child whenever a worker frees, and the order in which results come
back does not change the run; a mode that cannot use every worker says so."""

import json

import yaml

from ga_tune.benchmark_functions import bit_space
from ga_tune.cli import main
from ga_tune.config import TuneConfig
from ga_tune.executors import SerialExecutor, evaluate
from ga_tune.tuner import start


class LastInFirstOut(SerialExecutor):
    """In-process, but the most recently submitted task finishes first; records how many children ran at once."""

    def __init__(self, workers, population):
        super().__init__()
        self.workers, self.population, self.peak = workers, population, 0

    def submit(self, task):
        super().submit(task)
        if task.eval_id >= self.population:
            self.peak = max(self.peak, len(self.queue))

    def next_result(self):
        return evaluate(self.queue.pop())


def config(**changes):
    settings = dict(
        target="python",
        target_options={"function": "ga_tune.benchmark_functions:onemax"},
        space=bit_space(16).to_dict(),
        population=6,
        generations=10,
        pairs=1,
        workers=4,
        executor="serial",
        seed=2,
    )
    return TuneConfig(**{**settings, **changes})


def journal(out):
    return {r["eval_id"]: (r["genome"], r["fitness"], r["cached_from"]) for r in map(json.loads, open(out / "journal.jsonl"))}


def test_steady_state_keeps_four_workers_busy_with_one_pair_and_any_finishing_order(tmp_path):
    reversed_order = LastInFirstOut(workers=4, population=6)
    start(tmp_path / "lifo", config(), progress=False, executor=reversed_order)
    assert reversed_order.peak == 4  # 4 children at once, though a step has 2 (pairs=1)
    start(tmp_path / "fifo", config(), progress=False)
    assert journal(tmp_path / "lifo") == journal(tmp_path / "fifo")  # same seed, same workers: the same run
    assert len(journal(tmp_path / "fifo")) == 6 + 10 * 2


def test_workers_a_mode_cannot_use_are_named(tmp_path, capsys):
    start(tmp_path / "gen", config(mode="generational", population=4, generations=1, workers=8), progress=False)
    assert "warning: --workers 8, but a generational step runs at most 3 evaluations at once" in capsys.readouterr().err
    start(tmp_path / "steady", config(workers=4), progress=False)
    assert "warning" not in capsys.readouterr().err


def test_preset_paper_fills_in_what_the_flags_leave_out(tmp_path):
    space = tmp_path / "space.yaml"
    space.write_text("x: {type: float, low: 0, high: 1, step: 0.001}\nn: {type: int, low: 1, high: 20}\n")
    argv = ["--target", "python", "--function", "ga_tune.benchmark_functions:onemax", "--space", str(space)]
    argv += ["--preset", "paper", "--population", "4", "--generations", "1", "--executor", "serial"]
    assert main([*argv, "--out", str(tmp_path / "run"), "--no-progress", "--no-report"]) == 0
    resolved = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert (resolved["population"], resolved["pairs"], resolved["pressure"], resolved["mutation_rate"]) == (4, 5, 1.5, 0.1)
    assert resolved["space"]["x"] == {"type": "float", "low": 0.0, "high": 1.0, "step": 0.001, "bits": 11, "encoding": "clip"}
    assert resolved["space"]["n"]["bits"] == 11 and resolved["space"]["n"]["encoding"] == "clip"
    records = [json.loads(line) for line in open(tmp_path / "run" / "journal.jsonl")]
    assert len(records) == 4 + 10 and all(len(r["genome"]) == 22 for r in records)


def test_a_preset_given_from_python_fills_in_what_is_not_given(tmp_path):
    paper = TuneConfig(target="python", preset="paper", population=20)  # 20: the default, but given
    assert (paper.mode, paper.population, paper.pairs, paper.pressure, paper.mutation_rate) == (
        "steady-state-sync",
        20,
        5,
        1.5,
        0.1,
    )
    assert (paper.encoding, paper.bits, paper.generations) == ("clip", 11, 30)
    assert TuneConfig.from_dict(paper.to_dict()) == paper  # what config.yaml holds reads back as it was
    onemax = {"function": "ga_tune.benchmark_functions:onemax"}
    small = dict(target="python", target_options=onemax, space=bit_space(16).to_dict(), executor="serial")
    start(tmp_path / "run", TuneConfig(**small, preset="paper", population=4, generations=1), progress=False)
    written = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert (written["mode"], written["pairs"], written["pressure"], written["space"]["b0"]["bits"]) == (
        "steady-state-sync",
        5,
        1.5,
        11,
    )
    assert len(journal(tmp_path / "run")) == 4 + 10


def test_config_yaml_holds_the_mutation_rate_and_workers_the_run_uses(tmp_path):
    class ThreeSlots(SerialExecutor):
        slots = 3  # as a Dask cluster with 3 threads

    start(tmp_path / "run", config(workers=None, population=8, generations=1), progress=False, executor=ThreeSlots())
    written = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert written["mutation_rate"] == 2 / 16 and written["workers"] == 3
    assert json.loads((tmp_path / "run" / "lags.json").read_text()) == [[0, 3]]


def test_workers_that_leave_the_steady_state_ga_without_evolution_are_named(tmp_path, capsys):
    class EightSlots(SerialExecutor):
        slots = 8

    start(tmp_path / "pop", config(workers=6, population=6), progress=False)
    assert "--workers 6 >= the population (6) or the children (20)" in capsys.readouterr().err
    start(tmp_path / "children", config(workers=4, population=8, generations=1), progress=False)
    assert "--workers 4 >= the population (8) or the children (2)" in capsys.readouterr().err
    start(tmp_path / "idle", config(workers=2), progress=False, executor=EightSlots())
    assert "--workers 2 on an executor with 8 slots: 6 will idle; give --workers 8" in capsys.readouterr().err
