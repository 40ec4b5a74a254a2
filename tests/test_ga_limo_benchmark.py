"""benchmarks/ga_limo.py end to end on a tiny budget: interrupted and resumed without losing or repeating an evaluation,
journals of the stated sizes, a page whose numbers are those of the journals, and bad input that exits 2."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("open3d")

from benchmarks import ga_limo  # noqa: E402
from benchmarks._page import GENERATED_END, GENERATED_START  # noqa: E402
from ga_tune.report import describe_origin  # noqa: E402
from ga_tune.tuner import best_record  # noqa: E402
from limo_py.ga_target import LimoFitness  # noqa: E402

POPULATION, EVALUATIONS = 2, 6  # the GA: a random population of 2, then one iteration of 4 children
TINY = [
    "--evaluations", str(EVALUATIONS), "--population", str(POPULATION), "--search-seeds", "0", "--pipeline-seeds", "0",
    "--tuning", "04h:1", "--held-out", "04h:2,05h:2", "--frames", "8", "--scale", "0.15", "--supersampling", "1",
    "--azimuth-samples", "512", "--lengths", "2", "4", "--workers", "1", "--executor", "serial",
]  # fmt: skip


def lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The tiny run, stopped twice (as Ctrl-C or ga-tune's SIGTERM stop it: a KeyboardInterrupt inside an evaluation),
    once in the GA and once in random search, resumed each time, then run once more; the fitness calls of each call."""
    out = tmp_path_factory.mktemp("ga_limo")
    argv = [*TINY, "--out", str(out)]
    original = LimoFitness.__call__
    calls: list[int] = [0]
    stop: dict[str, Any] = {}

    def counted(self: LimoFitness, params: dict[str, Any], seed: int) -> tuple[float, dict[str, Any]]:
        calls[-1] += 1
        if stop and stop["when"]():
            stop.clear()
            raise KeyboardInterrupt
        return original(self, params, seed)

    random_journal = out / "random_seed0" / "journal.jsonl"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(LimoFitness, "__call__", counted)
        stop["when"] = lambda: calls[-1] == 4  # the GA's second child
        assert ga_limo.guarded_main(argv) == 130
        ga_before = lines(out / "ga_seed0" / "journal.jsonl")
        calls.append(0)
        stop["when"] = lambda: random_journal.exists() and len(random_journal.read_text().splitlines()) == 2
        assert ga_limo.guarded_main(argv) == 130
        random_before = lines(random_journal)
        calls.append(0)
        assert ga_limo.guarded_main(argv) == 0
        calls.append(0)
        assert ga_limo.guarded_main(argv) == 0
    return {"out": out, "calls": calls, "ga_before": ga_before, "random_before": random_before}


def test_journals_hold_the_stated_evaluations_and_resumes_repeat_none(run: dict[str, Any]) -> None:
    out, calls = run["out"], run["calls"]
    ga = lines(out / "ga_seed0" / "journal.jsonl")
    random = lines(out / "random_seed0" / "journal.jsonl")
    checks = lines(out / "checks.jsonl")
    assert sorted(r["eval_id"] for r in ga) == list(range(EVALUATIONS))  # the GA's budget in candidates
    evaluated = [r for r in ga if r["cached_from"] is None]
    # random search: as many distinct settings as the GA evaluated, each gene within the limo target's space
    assert sorted(r["eval_id"] for r in random) == list(range(len(evaluated)))
    assert len({json.dumps(r["params"]) for r in random}) == len(random)
    for record in random:  # a level of every gene of the limo target's space, within its range
        for gene in ga_limo.limo_space().genes:
            value = record["params"][gene.name]
            assert gene.value(gene.index(value)) == value and gene.low <= value <= gene.high
    # the defaults, the GA's pick and random search's pick on the 3 sequences with 1 pipeline seed
    picks = [ga_limo.defaults_params(), best_record(ga)["params"], best_record(random)["params"]]
    assert {(json.dumps(r["params"]), r["sequence"]) for r in checks} == {
        (json.dumps(params), sequence) for params in picks for sequence in ("04h_s1", "04h_s2", "05h_s2")
    }
    assert len(checks) == len({r["key"] for r in checks})
    # what the stops had finished is kept as it was, and each call evaluated only what was missing
    assert ga[: len(run["ga_before"])] == run["ga_before"] and 3 <= len(run["ga_before"]) < EVALUATIONS
    assert random[:2] == run["random_before"]
    total = len(evaluated) + len(random) + len(checks)
    assert sum(calls) == total + 2  # the two stopped calls ran again
    assert calls[-1] == 0  # a finished run evaluates nothing


def table(page: str, heading: str) -> list[list[str]]:
    """The body rows of the first table after ``heading``, as cells."""
    section = page.split(heading, 1)[1].splitlines()[1:]
    end = next((i for i, line in enumerate(section) if line.startswith("## ")), None)
    rows = [line for line in section[:end] if line.startswith("| ")]
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[2:]]


def test_the_page_shows_the_journals_numbers(run: dict[str, Any]) -> None:
    out = run["out"]
    page = (out / "ga_limo.md").read_text()
    assert page.count(GENERATED_START) == 1 and page.rstrip().endswith(GENERATED_END)
    ga = lines(out / "ga_seed0" / "journal.jsonl")
    random = lines(out / "random_seed0" / "journal.jsonl")
    checks = lines(out / "checks.jsonl")
    searches = {row[0]: row for row in table(page, "## The searches")}
    ga_best, random_best = best_record(ga), best_record(random)
    assert searches["GA"][5] == f"{max(r['fitness'] for r in ga if r['status'] == 'ok'):.4f}"
    assert searches["random search"][5] == f"{max(r['fitness'] for r in random if r['status'] == 'ok'):.4f}"
    assert describe_origin(ga_best) in searches["GA"][7] and f"evaluation {ga_best['eval_id']}" in searches["GA"][7]
    assert searches["random search"][7] == f"random-search draw {random_best['eval_id'] + 1}"

    def t_err(params: dict[str, Any], sequences: list[str]) -> float:
        values = [r["t_err"] for r in checks if r["params"] == params and r["sequence"] in sequences]
        return float(np.mean(values))

    labels = {
        "defaults": ga_limo.defaults_params(),
        "GA, search seed 0": ga_best["params"],
        "random search, search seed 0": random_best["params"],
    }
    per_sequence = table(page, "## Held-out sequences: t_err per sequence")
    assert {(row[0], row[2]) for row in per_sequence} == {(s, label) for s in ("04h_s2", "05h_s2") for label in labels}
    for sequence, kind, label, _, mean, versus in per_sequence:
        assert kind == {"04h_s2": "street", "05h_s2": "urban"}[sequence]
        assert mean == f"{t_err(labels[label], [sequence]):.3f}"
        reference = t_err(labels["defaults"], [sequence])
        expected = "-" if label == "defaults" else f"{100 * (t_err(labels[label], [sequence]) - reference) / reference:+.1f} %"
        assert versus == expected
    per_kind = table(page, "## Held-out sequences: t_err per kind")
    assert {(row[0], row[1]) for row in per_kind} == {(k, label) for k in ("street", "urban") for label in labels}
    for kind, label, mean, _, runs in per_kind:
        assert mean == f"{t_err(labels[label], ['04h_s2' if kind == 'street' else '05h_s2']):.3f}" and runs == "1 (0)"
    goal = page.split("## The goal", 1)[1]
    assert goal.count("search seed 0: ") == 2 and ("met:" in goal or "not decided" in goal)
    assert (out / ga_limo.PLOT).stat().st_size > 0


def test_write_docs_keeps_the_hand_written_text(run: dict[str, Any], tmp_path: Path, monkeypatch) -> None:
    docs = tmp_path / "results"
    docs.mkdir()
    (docs / "ga_limo.md").write_text(
        f"# GA-LIMO\n\nWritten by hand.\n\n{GENERATED_START}\nold\n{GENERATED_END}\n\nAlso by hand.\n"
    )
    monkeypatch.setattr(ga_limo, "DOCS_RESULTS", docs)
    assert ga_limo.guarded_main([*TINY, "--out", str(run["out"]), "--write-docs"]) == 0
    page = (docs / "ga_limo.md").read_text()
    assert page.startswith("# GA-LIMO\n\nWritten by hand.\n") and page.endswith("\n\nAlso by hand.\n")
    assert "\nold\n" not in page and "## The searches" in page
    assert (docs / ga_limo.PLOT).stat().st_size > 0


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--evaluations", "23"], "--population (20) plus a multiple of 4 children; give 20 or 24"),
        (["--tuning", "04x:1"], "'04x:1' is not PRESET:WORLD_SEED"),
        (["--tuning", "04h:1", "--held-out", "04h:1,01h:2"], "--held-out shares 04h:1 with --tuning"),
        (["--search-seeds", "a"], "--search-seeds 'a': use a list"),
        (["--frames", "1"], "--frames 1: must be >= 2"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_and_exit_2(flags: list[str], message: str, tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert ga_limo.guarded_main([*flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ga_limo.py: error: ") and message in err and err.count("\n") == 1
    assert not out.exists()  # nothing written


def test_other_search_settings_in_the_same_out_are_refused(run: dict[str, Any], capsys) -> None:
    flags = [*TINY, "--out", str(run["out"])]
    flags[flags.index("--frames") + 1] = "9"
    assert ga_limo.guarded_main(flags) == 2
    assert "holds a run with other frames (frames 8)" in capsys.readouterr().err


def test_a_second_run_into_the_same_out_is_refused(tmp_path: Path, capsys) -> None:
    lock = ga_limo.lock_out_folder(tmp_path)
    try:
        assert ga_limo.guarded_main([*TINY, "--out", str(tmp_path)]) == 2
    finally:
        os.close(lock)
    assert f"--out {tmp_path} is in use by another ga_limo.py run" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_malformed_flag_is_argparse_exit_2(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        ga_limo.guarded_main(["--frames", "x"])
    assert exit_info.value.code == 2 and "argument --frames: invalid int value: 'x'" in capsys.readouterr().err
