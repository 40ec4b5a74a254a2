"""The run directory on disk: an append-only journal of evaluations and atomically replaced files.

``journal.jsonl`` gets one JSON line per finished evaluation, flushed and fsync'ed before the GA hears the result,
so a kill -9 loses at most the evaluations still running. A line torn by a crash mid-write is cut off when the
journal is opened again. Every other file (config, checkpoint, best.yaml) is written to a temporary file in the same
directory and moved into place with ``os.replace``, so a reader sees the old version or the new one, never half.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and ``os.replace``."""
    path = Path(path)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, "w") as file:
            file.write(text)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


class Journal:
    """Append-only JSON-lines log of finished evaluations.

    :param path: the ``journal.jsonl`` file (created if missing)
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.touch()
        self._drop_torn_tail()

    def _drop_torn_tail(self) -> None:
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as file:
                file.truncate(data.rfind(b"\n") + 1)

    def append(self, record: dict[str, Any]) -> None:
        line = json.dumps(record, separators=(",", ":"), allow_nan=False)
        with self.path.open("a") as file:
            file.write(line + "\n")
            file.flush()
            os.fsync(file.fileno())

    def records(self) -> list[dict[str, Any]]:
        with self.path.open() as file:
            return [json.loads(line) for line in file if line.strip()]
