"""The benchmarks write their pages into ``--out``; only ``--write-docs`` rewrites the committed page, and the
hand-written text around its generated block stays."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import pytest

from benchmarks import _page, her_sampling
from benchmarks._page import GENERATED_END, GENERATED_START, add_page_arguments, write_pages

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_page_arguments(parser, "demo")
    return parser.parse_args(argv)


def test_the_committed_page_only_with_write_docs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    docs = tmp_path / "docs"
    monkeypatch.setattr(_page, "DOCS_RESULTS", docs)
    committed = docs / "demo.md"
    committed.parent.mkdir()
    committed.write_text(f"# Demo\n\nby hand, before\n\n{GENERATED_START}\nold table\n{GENERATED_END}\n\nby hand, after\n")
    before = committed.read_text()

    assert parse([]).out == Path("runs") / "demo"
    look = tmp_path / "look"
    assert write_pages(parse(["--out", str(look)]), "demo", "Demo", "new table") == [look / "demo.md"]
    assert committed.read_text() == before
    assert (look / "demo.md").read_text() == f"# Demo\n\n{GENERATED_START}\nnew table\n{GENERATED_END}\n"

    write_pages(parse(["--out", str(tmp_path / "run"), "--write-docs"]), "demo", "Demo", "new table")
    assert committed.read_text() == before.replace("old table", "new table")
    assert (tmp_path / "run" / "demo.md").exists()


def test_a_quick_benchmark_run_leaves_docs_results_alone(tmp_path: Path) -> None:
    """her_sampling.py end to end on a tiny budget: its page lands in --out, the committed page keeps its bytes, and
    the batches of SB3's and our HER buffer are the same (exit status 0)."""
    committed = _page.DOCS_RESULTS / "her_sampling.md"
    before = committed.read_bytes()
    argv = ["--episodes", "4", "--envs", "1", "--batch", "8", "--rounds", "1", "--block", "2", "--out", str(tmp_path)]
    assert her_sampling.main(argv) == 0
    assert committed.read_bytes() == before
    page = (tmp_path / "her_sampling.md").read_text()
    assert GENERATED_START in page and "yes, in all four settings." in page


def test_no_benchmark_defaults_to_a_committed_page() -> None:
    """Every page a benchmark writes by default is in its --out folder: no argument defaults into docs/."""
    offenders = []
    for script in sorted(BENCHMARKS.glob("*.py")):
        for number, line in enumerate(script.read_text().splitlines(), 1):
            if "add_argument(" in line and "default=" in line and "docs" in line.split("default=", 1)[1]:
                offenders.append(f"{script.name}:{number}")
    assert offenders == []


@pytest.mark.parametrize(
    ("script", "argv", "message"),
    [
        ("limo_hard", ["--world-seeds", "one"], "--world-seeds 'one': use a list"),
        ("limo_hard", ["--world-seeds", "1,1"], "--world-seeds '1,1'"),
        ("limo_hard", ["--frames", "1"], "--frames 1: a sequence needs at least 2 frames"),
        ("limo_knobs", ["--variants", "no vignetting,no such knob"], "unknown variants ['no such knob']"),
        ("limo_knobs", ["--frames", "1"], "args.frames=1"),
        ("limo_knobs", ["--calibration", "exact"], "argument --calibration: invalid choice: 'exact'"),
        ("limo_hard", ["--calibration", "nominal", "exact"], "argument --calibration: invalid choice: 'exact'"),
        ("limo_tracks", ["--frames", "1"], "--frames 1: a track needs at least 2 frames"),
        ("limo_shortfall", ["--frames", "10"], "--frames 10: the diagnosis needs at least 20 frames"),
        ("limo_mounting", ["--frames", "10"], "--frames 10: the devkit's shortest segment needs at least 20 frames"),
        ("limo_mounting", ["--presets", "01h"], "argument --presets: invalid choice: '01h'"),
    ],
)
def test_limo_benchmarks_refuse_bad_input_before_rendering(
    script: str, argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    pytest.importorskip("open3d")
    module = importlib.import_module(f"benchmarks.{script}")

    with pytest.raises(SystemExit) as stop:
        module.main([*argv, "--data", str(tmp_path / "data"), "--out", str(tmp_path / "out")])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "data").exists()
