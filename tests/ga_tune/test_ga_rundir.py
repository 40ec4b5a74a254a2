"""The run folder: one run at a time (the lock), a read-only report, and damaged or bad input that ends in one line,
exit status 2 and nothing changed on disk; ``resume --repair`` for the damage it can mend."""

import errno
import fcntl
import json
import os
import pathlib
import re
import shutil
import signal
import socket
import subprocess
import time

import pytest
import yaml
from ga_fitness_helpers import ACTIVATION_SCORE, HERE
from test_ga_resume import ga_tune_command, lines

from ga_tune.benchmark_functions import bit_space
from ga_tune.cli import main
from ga_tune.config import TuneConfig
from ga_tune.errors import ConfigError
from ga_tune.executors import EvalTask, ProcessExecutor, SerialExecutor
from ga_tune.journal import Journal, RunLock
from ga_tune.space import IntGene, SearchSpace
from ga_tune.targets.python import PythonFunction
from ga_tune.tuner import resume, start

TOTAL = 4 + 3 * 2  # population 4, 3 steps of 1 pair


def snapshot(folder):
    """Every file under ``folder`` with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def small_config(**changes):
    settings = dict(
        target="python",
        target_options={"function": "ga_tune.benchmark_functions:onemax"},
        space=bit_space(6).to_dict(),
        population=4,
        generations=3,
        pairs=1,
        executor="serial",
        seed=3,
    )
    return TuneConfig(**{**settings, **changes})


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    start(out, small_config(), progress=False)
    return out


@pytest.fixture
def run_copy(finished, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    return out


def one_line_error(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("ga-tune: error: ") and "\n" not in err and "Traceback" not in err
    return err


def replace_line(path, number, text):
    content = path.read_text().splitlines(keepends=True)
    content[number - 1] = text
    path.write_text("".join(content))


DAMAGE = {
    "last journal line": (
        lambda d: replace_line(d / "journal.jsonl", TOTAL, '{"eval_id": 9, "sta\n'),
        "journal.jsonl line 10",
    ),
    "middle journal line": (lambda d: replace_line(d / "journal.jsonl", 3, "garbage\n"), "journal.jsonl line 3"),
    "journal line not a record": (lambda d: replace_line(d / "journal.jsonl", 5, "[1, 2]\n"), "journal.jsonl line 5"),
    "journal record of wrong types": (
        lambda d: replace_line(d / "journal.jsonl", 4, lines(d / "journal.jsonl")[3].replace('"genome":"', '"genome":"2')),
        "journal.jsonl line 4 is a record whose genome is '2",
    ),
    "journal record with a string eval_id": (
        lambda d: replace_line(
            d / "journal.jsonl", 6, re.sub(r'"eval_id":(\d+)', r'"eval_id":"\1"', lines(d / "journal.jsonl")[5])
        ),
        "journal.jsonl line 6 is a record whose eval_id is '",
    ),
    "truncated checkpoint": (
        lambda d: (d / "checkpoint.json").write_text((d / "checkpoint.json").read_text()[:40]),
        "checkpoint.json is damaged",
    ),
    "config.yaml bit count": (
        lambda d: (d / "config.yaml").write_text((d / "config.yaml").read_text().replace("bits: 1\n", "bits: 3\n", 1)),
        "config.yaml no longer matches the run",
    ),
    "config.yaml population": (
        lambda d: (d / "config.yaml").write_text(
            (d / "config.yaml").read_text().replace("population: 4\n", "population: 5\n")
        ),
        "config.yaml no longer matches the run",
    ),
    "config.yaml syntax": (
        lambda d: (d / "config.yaml").write_text("target: python\nspace: {b0: [\n"),
        "config.yaml' is not valid YAML at line 3",
    ),
}


@pytest.mark.parametrize("lock_file", ["with its lock file", "from before the lock file"])
@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_run_folder_is_one_line_exit_2_and_stays_as_it_was(damage, lock_file, run_copy, capsys):
    spoil, message = DAMAGE[damage]
    if lock_file == "from before the lock file":
        (run_copy / "ga-tune.lock").unlink()  # the resume that rejects the folder must not leave one behind
    spoil(run_copy)
    before = snapshot(run_copy)
    err = one_line_error(["resume", str(run_copy), "--no-progress", "--no-report"], capsys)
    assert message in err and ("--repair" in err or "config.yaml" in err)
    if "journal" in damage:
        assert one_line_error(["report", str(run_copy)], capsys) == err
    assert snapshot(run_copy) == before


@pytest.mark.parametrize("checkpoint", ["damaged", "intact"])
def test_resume_repair_drops_a_bad_middle_line_after_saying_so_and_reruns_it(checkpoint, finished, run_copy, capsys):
    journal = run_copy / "journal.jsonl"
    dropped = journal.read_text().splitlines(keepends=True)[2]
    replace_line(journal, 3, "garbage\n")
    if checkpoint == "damaged":
        (run_copy / "checkpoint.json").write_text("{")
    # (an intact one is the finished run's: it already holds the dropped result, which must run again all the same)
    assert main(["resume", str(run_copy), "--repair", "--no-progress", "--no-report"]) == 0
    err = capsys.readouterr().err
    assert "dropping" in err and "journal.jsonl line 3 (not valid JSON" in err and "so that the dropped evaluations run" in err
    if checkpoint == "damaged":
        assert "moved to" in err and (run_copy / "checkpoint.damaged.json").read_text() == "{"
    else:
        assert not (run_copy / "checkpoint.damaged.json").exists()
    assert (
        json.loads((run_copy / "checkpoint.json").read_text())["ga"]
        == json.loads((finished / "checkpoint.json").read_text())["ga"]
    )
    assert (run_copy / "journal.dropped.jsonl").read_text() == "garbage\n"
    records = [json.loads(line) for line in lines(journal)]
    assert sorted(r["eval_id"] for r in records) == list(range(TOTAL))  # the dropped evaluation ran again, once
    again = next(r for r in records if r["eval_id"] == json.loads(dropped)["eval_id"])
    assert (again["genome"], again["fitness"]) == (json.loads(dropped)["genome"], json.loads(dropped)["fitness"])


def test_a_rebuilt_checkpoint_is_the_one_an_undamaged_run_ends_with(finished, run_copy):
    (run_copy / "checkpoint.json").unlink()
    assert main(["resume", str(run_copy), "--repair", "--no-progress", "--no-report"]) == 0
    rebuilt = json.loads((run_copy / "checkpoint.json").read_text())["ga"]
    assert rebuilt == json.loads((finished / "checkpoint.json").read_text())["ga"]
    assert lines(run_copy / "journal.jsonl") == lines(finished / "journal.jsonl")  # replayed, nothing evaluated again


def test_report_only_reads_and_skips_a_half_written_last_line(run_copy, capsys):
    with open(run_copy / "journal.jsonl", "a") as file:
        file.write('{"eval_id": 10, "genome": "0101')  # a live run in the middle of a write
    before = snapshot(run_copy)
    assert main(["report", str(run_copy)]) == 0
    assert "best fitness" in capsys.readouterr().out
    after = snapshot(run_copy)
    assert {k: v for k, v in after.items() if not k.startswith("report")} == before


@pytest.fixture
def space_file(tmp_path):
    path = tmp_path / "space.yaml"
    path.write_text("b0: {type: int, low: 0, high: 1}\n")
    return path


def start_argv(out, space, *extra):
    argv = ["--target", "python", "--function", "ga_tune.benchmark_functions:onemax", "--space", str(space)]
    return argv + ["--out", str(out), "--executor", "serial", "--no-progress", "--no-report", *extra]


def test_bad_out_and_space_files_are_one_line_exit_2_and_create_nothing(tmp_path, space_file, capsys):
    a_file = tmp_path / "notes.txt"
    a_file.write_text("mine\n")
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing yet\n")
    broken = tmp_path / "broken.yaml"
    broken.write_text("b0: {type: int, low: 0\nb1: [\n")
    before = snapshot(tmp_path)
    assert "is a file, not a folder" in one_line_error(start_argv(a_file, space_file), capsys)
    assert "is a file, not a folder" in one_line_error(start_argv(a_file / "run", space_file), capsys)
    err = one_line_error(start_argv(tmp_path / "run", empty), capsys)
    assert "--space" in err and "holds no genes" in err and "no default search space" not in err
    err = one_line_error(start_argv(tmp_path / "run", broken), capsys)
    assert f"--space '{broken}' is not valid YAML at line" in err and "fix the file" in err
    assert snapshot(tmp_path) == before and not (tmp_path / "run").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_an_unwritable_out_is_one_line_exit_2(tmp_path, space_file, capsys):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    try:
        assert "not writable" in one_line_error(start_argv(locked / "run", space_file), capsys)
    finally:
        locked.chmod(0o700)
    assert list(locked.iterdir()) == []


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs a folder nobody can create files in")
def test_an_out_where_no_folder_can_be_made_is_one_line_exit_2(space_file, capsys):
    err = one_line_error(start_argv("/proc/self/ga-run", space_file), capsys)
    assert "/proc/self/ga-run" in err and "pick another" in err


def test_a_second_tuner_on_a_running_folder_exits_2_naming_the_first(tmp_path, capsys):
    out = tmp_path / "run"
    command = ga_tune_command(tmp_path, "ga_fitness_helpers:onemax_sleeping", 8, out, "--population", "4")
    command += ["--generations", "30", "--pairs", "1"]
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "GA_SLEEP": "0.2"}
    )
    try:
        deadline = time.monotonic() + 60
        while len(lines(out / "journal.jsonl")) < 2 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.02)
        before = snapshot(out)
        err = one_line_error(["resume", str(out), "--no-progress", "--no-report"], capsys)
        assert f"is in use by ga-tune process {process.pid}" in err
        holder = f"{process.pid} on {socket.gethostname()}"
        err = one_line_error(start_argv(out, tmp_path / "space.yaml"), capsys)
        assert f"holds a live run: ga-tune process {holder} is running it" in err and "resume" not in err
        assert main(["report", str(out)]) == 0  # reading needs no lock
        assert process.poll() is None, "the first tuner should still be running"
        journal = lines(out / "journal.jsonl")
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    assert snapshot(out)["ga-tune.lock"] == before["ga-tune.lock"] == f"{holder}\n".encode()
    # the kernel released the killed tuner's lock: a resume needs no clean-up (and, without GA_SLEEP, is quick)
    assert main(["resume", str(out), "--no-progress", "--no-report"]) == 0
    after = lines(out / "journal.jsonl")
    assert after[: len(journal)] == journal
    assert sorted(json.loads(line)["eval_id"] for line in after) == list(range(4 + 30 * 2))
    assert (out / "ga-tune.lock").read_text() == f"{os.getpid()} on {socket.gethostname()}\n"


def test_a_finished_result_reaches_the_tuner_before_its_process_exits():
    """A child whose target leaves a non-daemon thread behind cannot exit for 30 s; its result must not wait."""
    target = PythonFunction(function="ga_fitness_helpers:linger_after_returning", python_path=HERE)
    executor = ProcessExecutor(workers=1)
    try:
        results = executor.run([EvalTask(0, target, {"b0": 0}, (0,))])
        result = next(results)  # not the end of the generator, which kills what is still running
        pid = result.metrics[0]["pid"]
        assert result.status == "ok" and result.fitness == 1.0
        with open(f"/proc/{pid}/status") as status:  # still there, not a zombie: the result did not wait for it
            assert "zombie" not in status.read()
        results.close()
    finally:
        executor.close()


def test_categorical_genes_through_journal_report_best_and_resume(tmp_path, capsys):
    space = tmp_path / "space.yaml"
    space.write_text("act: {type: categorical, choices: [relu, tanh, '1', 1, true, null]}\nn: {type: int, low: 0, high: 2}\n")
    out = tmp_path / "run"
    argv = ["--target", "python", "--function", "ga_fitness_helpers:categorical_fitness", "--python-path", HERE]
    argv += ["--space", str(space), "--population", "6", "--generations", "20", "--executor", "serial"]
    assert main([*argv, "--out", str(out), "--no-progress", "--no-report"]) == 0
    records = [json.loads(line) for line in lines(out / "journal.jsonl")]
    choices = {(repr(r["params"]["act"]), type(r["params"]["act"]).__name__) for r in records}
    assert choices == {
        ("'relu'", "str"),
        ("'tanh'", "str"),
        ("'1'", "str"),
        ("1", "int"),
        ("True", "bool"),
        ("None", "NoneType"),
    }
    for record in records:
        if record["cached_from"] is None:  # the choice the fitness got is the journalled one: '1' and 1 stay apart
            assert record["metrics"][0]["choice_type"] == type(record["params"]["act"]).__name__
            score = next(
                v for k, v in ACTIVATION_SCORE if type(k) is type(record["params"]["act"]) and k == record["params"]["act"]
            )
            assert record["fitness"] == score + record["params"]["n"]
    evaluated = [r for r in records if r["cached_from"] is None]
    assert len({json.dumps(r["params"]) for r in evaluated}) == len(evaluated)  # 18 settings, none evaluated twice
    best = yaml.safe_load((out / "best.yaml").read_text())
    assert best == {"python": {"act": "relu", "n": 2}}
    assert yaml.safe_load((out / "config.yaml").read_text())["space"]["act"]["choices"] == ["relu", "tanh", "1", 1, True, None]
    assert main(["report", str(out), "--top", "20"]) == 0
    table = [row.split(" | ") for row in (out / "report" / "summary.md").read_text().splitlines() if row.startswith("| ")]
    assert table[0][-2:] == ["act", "n |"] and table[2][-2:] == ["relu", "2 |"]  # the header, ---, the best
    shown = {row[-2] for row in table[2:]}
    assert "null" in shown and "-" not in shown  # a null choice is a value, not a missing one
    capsys.readouterr()
    journal = lines(out / "journal.jsonl")
    assert main(["resume", str(out), "--no-progress", "--no-report"]) == 0  # nothing left to do, reads it all back
    assert lines(out / "journal.jsonl") == journal


def test_evaluations_without_a_fitness_get_their_own_markers_below_the_data(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from ga_tune.report import FAILURE_MARKERS, plot_progress

    figures = []
    monkeypatch.setattr(plt, "close", figures.append)
    statuses = ["ok", "failed", "ok", "timeout", "killed", "ok", "failed"]
    rows = [
        {"eval_id": i, "status": s, "fitness": float(i) if s == "ok" else None, "median_success": None, "wall_time": 1.0}
        for i, s in enumerate(statuses)
    ]
    plot_progress(rows, tmp_path / "p.png", window=3, max_epochs=None, title="t")
    axis = figures[0].axes[0]
    handles, labels = axis.get_legend_handles_labels()
    marks = dict(zip(labels, handles))
    assert {"failed (2, no fitness)", "timeout (1, no fitness)", "killed (1, no fitness)"} <= set(marks)
    for status, count in [("failed", 2), ("timeout", 1), ("killed", 1)]:
        points = marks[f"{status} ({count}, no fitness)"].get_offsets()
        assert len(points) == count and (points[:, 1] < 0.0).all()  # below the lowest real fitness, 0
        assert [x for x, _ in points] == [i + 1 for i, s in enumerate(statuses) if s == status]
    assert len({FAILURE_MARKERS[s] for s in ("failed", "timeout", "killed")}) == 3
    (best,) = marks["best"].get_offsets()
    assert tuple(best) == (6, 5.0)


@pytest.mark.parametrize(
    "origin, generation, says",
    [
        ("child", 2, "is a child bred in generation 2; best of the random first population 3,"),
        ("random", 0, "is a random chromosome of the first population;"),
        ("random (identical parents)", 3, "is a random chromosome drawn in generation 3 (random (identical parents))"),
    ],
)
def test_the_report_says_where_the_best_came_from(origin, generation, says, run_copy, capsys):
    journal = run_copy / "journal.jsonl"
    records = [json.loads(line) for line in lines(journal)]
    for record in records:  # a known journal: fitness 3 at most, except evaluation 7 with 99
        record["fitness"] = 99.0 if record["eval_id"] == 7 else min(record["fitness"], 3.0)
        if record["eval_id"] == 7:
            record.update(origin=origin, generation=generation)
    journal.write_text("".join(json.dumps(r) + "\n" for r in records))
    assert main(["report", str(run_copy)]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert f"The best (evaluation 7) {says}" in out


def test_best_yaml_says_where_the_best_came_from(finished):
    best = max(map(json.loads, lines(finished / "journal.jsonl")), key=lambda r: (r["fitness"], -r["eval_id"]))
    assert f"(generation {best['generation']}," in (finished / "best.yaml").read_text().splitlines()[0]


def test_a_run_started_before_uniform_decoding_resumes_with_its_clipped_genes(tmp_path):
    space = SearchSpace([IntGene("n", 0, 2), IntGene("m", 0, 4), IntGene("b", 0, 1)]).to_dict()  # clip: 2 + 3 + 1 bits
    reference = tmp_path / "reference"
    start(reference, small_config(space=space, encoding="clip"), progress=False)
    legacy = tmp_path / "legacy"
    shutil.copytree(reference, legacy)
    # as an older ga-tune wrote it: no encoding, genes without bits; killed after its first population
    config = yaml.safe_load((legacy / "config.yaml").read_text())
    del config["encoding"], config["preset"]
    config["space"] = space
    (legacy / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    (legacy / "journal.jsonl").write_text("".join(lines(legacy / "journal.jsonl")[:4]))
    (legacy / "checkpoint.json").unlink()
    assert main(["resume", str(legacy), "--no-progress", "--no-report"]) == 0
    assert lines(legacy / "journal.jsonl")[:4] == lines(reference / "journal.jsonl")[:4]
    done = {r["eval_id"]: (r["genome"], r["fitness"]) for r in map(json.loads, lines(legacy / "journal.jsonl"))}
    assert done == {r["eval_id"]: (r["genome"], r["fitness"]) for r in map(json.loads, lines(reference / "journal.jsonl"))}
    assert all(len(genome) == 6 for genome, _ in done.values())


class StopAfter(SerialExecutor):
    """In-process; the tuner is interrupted (as by Ctrl-C) when it waits for result number ``count + 1``."""

    def __init__(self, count):
        super().__init__()
        self.left = count

    def next_result(self):
        if self.left == 0:
            raise KeyboardInterrupt
        self.left -= 1
        return super().next_result()


def test_resume_repair_rebuilds_a_run_resumed_with_other_workers(tmp_path, capsys):
    out = tmp_path / "run"
    config = small_config(population=4, generations=8, pairs=1, workers=3, space=bit_space(12).to_dict())
    with pytest.raises(KeyboardInterrupt):
        start(out, config, progress=False, executor=StopAfter(9))  # 12 asked with lag 3 (9 done, 3 running)
    resume(out, progress=False, workers=1)
    assert json.loads((out / "lags.json").read_text()) == [[0, 3], [12, 1]]  # from the first candidate never asked
    journal, checkpoint = lines(out / "journal.jsonl"), (out / "checkpoint.json").read_text()

    (out / "checkpoint.json").write_text("{")
    spoilt = tmp_path / "spoilt"
    shutil.copytree(out, spoilt)
    assert main(["resume", str(out), "--repair", "--no-progress", "--no-report"]) == 0
    assert "moved to" in capsys.readouterr().err and (out / "checkpoint.damaged.json").read_text() == "{"
    assert json.loads((out / "checkpoint.json").read_text())["ga"] == json.loads(checkpoint)["ga"]
    assert lines(out / "journal.jsonl") == journal  # replayed with lag 3, then 1: nothing evaluated again

    # Replayed with one lag throughout, the GA asks other children: the repair says so and changes nothing.
    (spoilt / "lags.json").unlink()
    before = snapshot(spoilt)
    err = one_line_error(["resume", str(spoilt), "--repair", "--no-progress", "--no-report"], capsys)
    assert "cannot rebuild the GA state" in err and "is not the chromosome the GA asks again" in err
    assert snapshot(spoilt) == before


def test_removing_the_lock_file_of_a_live_run_does_not_let_a_second_one_in(tmp_path):
    with RunLock(tmp_path):
        # the holder is named at once, before the run has written anything
        assert (tmp_path / "ga-tune.lock").read_text() == f"{os.getpid()} on {socket.gethostname()}\n"
        (tmp_path / "ga-tune.lock").unlink()
        with pytest.raises(ConfigError, match="is in use by ga-tune process"):
            RunLock(tmp_path)
    with RunLock(tmp_path):  # released with its holder
        pass


def test_a_file_system_without_flock_is_one_line_naming_the_lock_file(tmp_path, monkeypatch):
    def no_locks(fd, operation):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_locks)
    with pytest.raises(ConfigError) as raised:
        RunLock(tmp_path)
    assert str(tmp_path / "ga-tune.lock") in str(raised.value) and "local disk" in str(raised.value)
    assert list(tmp_path.iterdir()) == []


def test_an_out_below_a_folder_that_cannot_be_read_is_one_line_exit_2(tmp_path, space_file, monkeypatch, capsys):
    hidden = tmp_path / "hidden"
    exists = pathlib.Path.exists

    def guarded(path, *args, **kwargs):  # what Path.exists does below a folder without read and search permission
        if str(path).startswith(str(hidden) + os.sep):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return exists(path, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "exists", guarded)
    err = one_line_error(start_argv(hidden / "run", space_file), capsys)
    assert f"cannot look into {hidden / 'run'}: Permission denied; pick another --out" in err


def test_a_failed_evaluation_is_not_copied_to_the_candidates_waiting_for_its_setting(tmp_path):
    out = tmp_path / "run"
    target = {"function": "ga_fitness_helpers:fails_on_even_seed", "python_path": HERE}
    start(out, small_config(target_options=target, space=bit_space(2).to_dict(), population=8, seed=1), progress=False)
    records = {r["eval_id"]: r for r in map(json.loads, lines(out / "journal.jsonl"))}
    for record in records.values():
        if record["cached_from"] is None:  # its own evaluation: its own seed decides
            assert record["status"] == ("failed" if record["seed"] % 2 == 0 else "ok"), record
        else:
            assert records[record["cached_from"]]["status"] == "ok" and record["status"] == "ok"
    # the first population's 8 candidates over 4 settings were asked at once: some waited for a setting that failed
    first = [records[i] for i in range(8)]
    failed = [r for r in first if r["status"] == "failed"]
    assert any(
        r["cached_from"] is None and r["params"] == f["params"] and r["eval_id"] > f["eval_id"] for f in failed for r in first
    )


def test_scan_and_drop_lines_number_lines_alike_and_keep_bytes(tmp_path):
    good = [line.rstrip("\n") for line in lines_of_a_run(tmp_path)]
    journal = tmp_path / "journal.jsonl"
    odd = "caf\u00e9 \x0c not JSON \r still this line"  # a form feed and a \r are line breaks to splitlines
    journal.write_bytes(f"{good[0]}\n{odd}\n{good[1]}\n{good[2]}\n".encode())
    _, bad = Journal(journal).scan()
    assert [number for number, _, _ in bad] == [2]
    Journal(journal).drop_lines({2}, tmp_path / "dropped.jsonl")
    assert journal.read_bytes() == f"{good[0]}\n{good[1]}\n{good[2]}\n".encode()
    assert (tmp_path / "dropped.jsonl").read_bytes() == f"{odd}\n".encode()


def lines_of_a_run(tmp_path):
    start(tmp_path / "run", small_config(generations=0), progress=False)
    return lines(tmp_path / "run" / "journal.jsonl")


def test_resume_takes_the_executor_by_name(tmp_path, space_file):
    out = tmp_path / "run"
    assert main(start_argv(out, space_file, "--population", "2", "--generations", "1")) == 0
    journal = lines(out / "journal.jsonl")
    # The CLI passes --executor as a name; it once reached the tuner as if it were an executor object.
    assert main(["resume", str(out), "--executor", "serial", "--no-progress", "--no-report"]) == 0
    assert resume(out, progress=False, executor="process", workers=2).evaluations == len(journal)
    assert lines(out / "journal.jsonl") == journal
