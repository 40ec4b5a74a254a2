"""A run killed with SIGKILL in the middle (on a loaded machine) and resumed records every evaluation exactly once,
and ends as if it had never been interrupted; settings already evaluated are served from the journal."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml
from ga_fitness_helpers import HERE

from ga_tune.benchmark_functions import bit_space
from ga_tune.config import TuneConfig
from ga_tune.space import IntGene, SearchSpace, genome_from_key
from ga_tune.tuner import start

POPULATION, GENERATIONS, PAIRS = 8, 6, 2
TOTAL = POPULATION + GENERATIONS * 2 * PAIRS


def ga_tune_command(tmp_path, function, bits, out, *options):
    """The ``ga-tune`` command line of a python-target run on a ``bits``-bit space, 2 workers, quiet."""
    space_file = tmp_path / "space.yaml"
    space_file.write_text(yaml.safe_dump(bit_space(bits).to_dict(), sort_keys=False))
    command = [sys.executable, "-m", "ga_tune.cli", "--target", "python", "--function", function, "--python-path", HERE]
    command += ["--space", str(space_file), "--workers", "2", "--out", str(out), "--no-progress", "--no-report"]
    return command + list(options)


def lines(path):
    return [line for line in path.read_text().splitlines(keepends=True) if line.endswith("\n")] if path.exists() else []


def burn_both_cores():
    """Two busy loops, so that the kill and the resume happen on a loaded machine."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]


def test_sigkill_then_resume_loses_and_repeats_nothing_on_a_loaded_machine(tmp_path, monkeypatch):
    out = tmp_path / "run"
    command = ga_tune_command(tmp_path, "ga_fitness_helpers:onemax_logging_starts", 12, out, "--population", str(POPULATION))
    command += ["--generations", str(GENERATIONS), "--pairs", str(PAIRS), "--seed", "5"]
    starts = tmp_path / "starts.log"
    log_env = {**os.environ, "GA_START_LOG": str(starts)}  # the killed tuner's evaluations and the resumed ones log
    burners = burn_both_cores()
    try:
        env = {**log_env, "GA_SLEEP": "0.15"}  # slow in the killed tuner only
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        journal = out / "journal.jsonl"
        deadline = time.monotonic() + 120
        while len(lines(journal)) < 13 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.02)
        killed_at = time.time()
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        before = lines(journal)
        assert POPULATION < len(before) < TOTAL, f"the kill should land mid-run, got {len(before)} lines"
        # its own process, whose evaluations get GA_START_LOG (a forkserver of this one may predate it)
        resumed = subprocess.run([*command[:3], "resume", str(out), "--no-progress", "--no-report"], env=log_env)
        assert resumed.returncode == 0
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()
    after = lines(journal)
    records = [json.loads(line) for line in after]
    assert sorted(r["eval_id"] for r in records) == list(range(TOTAL))  # every evaluation once
    # No evaluation whose fitness had returned before the kill started again: a result did not wait and get lost.
    log = [line.split() for line in starts.read_text().splitlines()]
    # A result still in the pipe at the kill is lost with the process; one second is far beyond that hand-over.
    returned = {key for event, key, at in log if event == "end" and float(at) < killed_at - 1.0}
    started_again = {key for event, key, at in log if event == "start" and float(at) > killed_at}
    assert returned and not returned & started_again
    monkeypatch.setenv("GA_START_LOG", str(tmp_path / "reference.log"))  # for the in-process reference below
    assert after[: len(before)] == before  # nothing finished before the kill was redone or rewritten

    # the same run without the kill, in-process: the same candidates and results
    reference_dir = tmp_path / "reference"
    config = TuneConfig.from_yaml(out / "config.yaml")
    start(reference_dir, TuneConfig.from_dict({**config.to_dict(), "executor": "serial"}), progress=False)
    reference = {r["eval_id"]: r for r in map(json.loads, lines(reference_dir / "journal.jsonl"))}
    for record in records:
        expected = reference[record["eval_id"]]
        assert (record["genome"], record["seed"], record["fitness"], record["cached_from"]) == (
            expected["genome"],
            expected["seed"],
            expected["fitness"],
            expected["cached_from"],
        )
    assert (
        json.loads((out / "checkpoint.json").read_text())["ga"]
        == json.loads((reference_dir / "checkpoint.json").read_text())["ga"]
    )


def test_settings_already_evaluated_are_served_from_the_journal_unless_several_seeds(tmp_path):
    space = SearchSpace([IntGene("n", 0, 2), IntGene("b0", 0, 1), IntGene("b1", 0, 1)])  # 12 settings, 6 bits
    common = dict(
        target="python",
        target_options={"function": "ga_tune.benchmark_functions:onemax"},
        space=space.to_dict(),
        population=4,
        generations=6,
        pairs=2,
        executor="serial",
    )
    start(tmp_path / "cached", TuneConfig(**common), progress=False)
    records = [json.loads(line) for line in lines(tmp_path / "cached" / "journal.jsonl")]
    evaluated = [r for r in records if r["cached_from"] is None]
    assert len(records) == 4 + 6 * 4
    assert len({json.dumps(r["params"]) for r in evaluated}) == len(evaluated)  # each setting evaluated once
    by_id = {r["eval_id"]: r for r in records}
    reused = [r for r in records if r["cached_from"] is not None]
    assert reused and any(r["genome"] != by_id[r["cached_from"]]["genome"] for r in reused)  # other codes, same values
    for record in reused:
        source = by_id[record["cached_from"]]
        assert source["cached_from"] is None and (source["params"], source["fitness"]) == (record["params"], record["fitness"])
        assert record["wall_time"] == 0.0 and space.decode(genome_from_key(record["genome"])) == record["params"]

    start(tmp_path / "noisy", TuneConfig(**common, seeds_per_eval=2), progress=False)
    noisy = [json.loads(line) for line in lines(tmp_path / "noisy" / "journal.jsonl")]
    assert all(r["cached_from"] is None and len(r["fitness_per_seed"]) == 2 for r in noisy)
    start(tmp_path / "again", TuneConfig(**common, reevaluate=True), progress=False)
    assert all(json.loads(line)["cached_from"] is None for line in lines(tmp_path / "again" / "journal.jsonl"))


def _alive(pid):
    """A process that exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/status") as status:
            return not any(line.startswith("State:") and "Z" in line.split()[1] for line in status)
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads process states from /proc")
@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGKILL])
def test_a_stopped_tuner_leaves_no_evaluation_running(tmp_path, stop):
    """A job scheduler's SIGTERM, or a kill -9, must not leave evaluations running on the machine."""
    out, pids = tmp_path / "run", tmp_path / "pids"
    pids.mkdir()
    command = ga_tune_command(
        tmp_path, "ga_fitness_helpers:sleep_and_note_pid", 4, out, "--population", "4", "--generations", "1"
    )
    log = tmp_path / "stderr.txt"
    with open(log, "w") as err:
        process = subprocess.Popen(command, stderr=err, env={**os.environ, "GA_PID_DIR": str(pids)})
        deadline = time.monotonic() + 60
        while len(list(pids.iterdir())) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        children = [int(path.stem) for path in pids.iterdir()]
        assert len(children) == 2 and all(_alive(pid) for pid in children)
        process.send_signal(stop)
        process.wait(timeout=20)
    if stop == signal.SIGTERM:  # handled like Ctrl-C: one message, status 130
        assert process.returncode == 130 and "ga-tune resume" in log.read_text()
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in children)
    assert (out / "checkpoint.json").exists() and lines(out / "journal.jsonl") == []  # nothing finished, nothing lost
