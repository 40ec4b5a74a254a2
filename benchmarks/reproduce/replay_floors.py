"""Add to the runs of a results JSONL the do-nothing floor on their own final test episodes, where they lack it.

Runs written before the final test measured that floor itself (``floor_success`` and ``floor_reward`` in
``metrics.final``) get it here by replaying their test env's stream with zero actions
(:func:`sb3_aacher.experiment.replayed_final_floor`). A run that resumed from a checkpoint before the test env's
generators were saved with it drew other test episodes, so it is left without. Runs with the same env, seed and test
schedule share one replay. The file is rewritten atomically.

    python -m benchmarks.reproduce.replay_floors benchmarks/reproduce/runs/table_4_1.jsonl
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Sequence
from pathlib import Path

from benchmarks.reproduce.common import UsageError, main_guard
from sb3_aacher.experiment import replayed_final_floor, resumed


def _lacks_floor(record: dict | None) -> bool:
    """Whether ``record`` is a finished run with a final test but no floor on it."""
    if record is None or record.get("status") != "ok":
        return False
    final = record.get("metrics", {}).get("final")
    return bool(final) and "floor_success" not in final


def add_floors(path: Path) -> tuple[int, int]:
    """Add the floor to every replayable run in the JSONL ``path``; :return: (runs given a floor, resumed runs left)."""
    from tqdm import tqdm

    lines = path.read_text().splitlines()
    records = [json.loads(line) if line.strip() else None for line in lines]
    todo = [r for r in records if _lacks_floor(r) and not resumed(r)]
    left = sum(1 for r in records if _lacks_floor(r) and resumed(r))
    shared: dict[tuple, tuple[float, float]] = {}
    for record in tqdm(todo, desc=path.name, unit="run"):
        stream = (
            record["spec"]["env_id"],
            record["seed"],
            record["metrics"]["epochs_run"],
            record["spec"]["schedule"]["n_test_episodes"],
            record["metrics"]["final"]["episodes"],
        )
        if stream not in shared:
            shared[stream] = replayed_final_floor(record)
        record["metrics"]["final"]["floor_success"], record["metrics"]["final"]["floor_reward"] = shared[stream]
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text("".join(f"{json.dumps(r) if r is not None else line}\n" for r, line in zip(records, lines)))
    os.replace(temporary, path)
    return len(todo), left


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("jsonl", nargs="+", help="results files of table_4_1.py or beyond_fetchpush.py")
    args = parser.parse_args(argv)
    paths = [Path(p) for p in args.jsonl]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise UsageError(f"no such results file: {', '.join(missing)}")
    for path in paths:
        added, left = add_floors(path)
        print(f"{path}: floor added to {added} runs; {left} resumed runs left without")


if __name__ == "__main__":
    raise SystemExit(main_guard(main))
