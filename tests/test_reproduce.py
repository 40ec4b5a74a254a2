"""The reproduction machinery end to end on a tiny FetchReach schedule: JSONL, page, plot, exact env steps, resume."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnasium_robotics")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "reproduce"))

import table_3_2  # noqa: E402
from common import main_guard  # noqa: E402


def test_table_3_2_tiny_run_counts_steps_and_resumes(tmp_path: Path) -> None:
    epochs, n_cycles, n_envs = 2, 1, 2
    argv = [
        "--envs", "FetchReach-v4", "--settings", "DDPG+HER", "--seeds", "1", "--epochs", str(epochs),
        "--n-cycles", str(n_cycles), "--n-batches", "1", "--n-envs", str(n_envs), "--executor", "serial",
        "--out", str(tmp_path), "--page", str(tmp_path / "table_3_2.md"),
    ]  # fmt: skip
    assert main_guard(table_3_2.main, argv) == 0

    lines = (tmp_path / "table_3_2.jsonl").read_text().splitlines()
    assert len(lines) == 1
    record = json.loads(lines[0])
    assert record["status"] == "ok", record["error"]
    steps_per_cycle = 2 * 50  # 2 episodes of FetchReach's 50 steps, per env
    per_epoch = n_cycles * steps_per_cycle * n_envs
    runs = record["metrics"]["epochs_run"]
    assert record["metrics"]["env_steps"] == [per_epoch * (e + 1) for e in range(runs)]
    assert runs == epochs or record["metrics"]["epochs_to_target"] == runs
    page = (tmp_path / "table_3_2.md").read_text()
    assert "| DDPG+HER |" in page and "zero-action floor" in page
    assert (tmp_path / "img" / "repro_table_3_2_FetchReach-v4.png").stat().st_size > 0

    assert main_guard(table_3_2.main, argv) == 0  # resume: the finished (setting, seed) is not run again
    assert len((tmp_path / "table_3_2.jsonl").read_text().splitlines()) == 1
    assert main_guard(table_3_2.main, [*argv[:4], "--seeds", "a-b"]) == 2
