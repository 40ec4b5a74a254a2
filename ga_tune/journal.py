"""The run directory on disk: an append-only journal of evaluations, atomically replaced files and the run's lock.

``journal.jsonl`` gets one JSON line per finished evaluation, flushed and fsync'ed before the GA hears the result,
so a kill -9 loses at most the evaluations still running. A line torn by a crash mid-write (no newline at its end)
is skipped by readers and cut off by the next run before it appends; a complete line that is not a record is an
error naming its line number (``ga-tune resume --repair`` drops it). Every other file (config, checkpoint,
best.yaml) is written to a temporary file in the same directory and moved into place with ``os.replace``, so a
reader sees the old version or the new one, never half.

:class:`RunLock` is an exclusive ``fcntl.flock`` on the run directory, held for the whole run (``ga-tune.lock`` names
the holder): a second tuner on the same folder stops at once, and the kernel releases the lock when its holder dies
(kill -9 included), so a resume after a crash needs no clean-up.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ga_tune.errors import ConfigError


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


#: a record schema: each key a record must have, with a check of its value and what the value must be
RecordKeys = dict[str, tuple[Callable[[Any], bool], str]]

#: the keys every GA evaluation record has
RECORD_KEYS: RecordKeys = {
    "eval_id": (lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    "genome": (lambda v: isinstance(v, str) and v != "" and set(v) <= {"0", "1"}, "a string of 0s and 1s"),
    "params": (lambda v: isinstance(v, dict), "a mapping"),
    "seed": (_is_int, "an integer"),
    "status": (lambda v: v in ("ok", "failed", "timeout", "killed"), "ok, failed, timeout or killed"),
    "fitness": (lambda v: v is None or _is_number(v), "a number or null"),
    "wall_time": (_is_number, "a number"),
    "cached_from": (lambda v: v is None or (_is_int(v) and v >= 0), "an eval_id or null"),
}


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and ``os.replace``."""
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``."""
    path = Path(path)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, "wb") as file:
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _problem(line: str, record_keys: RecordKeys) -> str | None:
    """Why ``line`` is not a journal record, or ``None`` if it is one."""
    try:
        record = json.loads(line)
    except ValueError as error:
        return f"not valid JSON ({error})"
    if not isinstance(record, dict):
        return f"a JSON {type(record).__name__}, not a record"
    missing = sorted(set(record_keys) - set(record))
    if missing:
        return f"a record without {missing}"
    for key, (valid, expected) in record_keys.items():
        if not valid(record[key]):
            return f"a record whose {key} is {record[key]!r}, not {expected}"
    if "fitness" in record_keys and record["status"] == "ok" and record["fitness"] is None:
        return "a record with status ok and no fitness"
    return None


class Journal:
    """Append-only JSON-lines log of finished evaluations. Reading never changes the file.

    :param path: the ``journal.jsonl`` file
    :param record_keys: the schema each line must match (default: a GA evaluation's, :data:`RECORD_KEYS`); other
        experiment logs (the reproduction scripts' runs) pass their own
    :param repair: how a user drops a bad line, for the error that names it (default: ``ga-tune resume --repair``)
    """

    def __init__(self, path: str | Path, *, record_keys: RecordKeys | None = None, repair: str | None = None) -> None:
        self.path = Path(path)
        self.record_keys = RECORD_KEYS if record_keys is None else record_keys
        self.repair = repair if repair is not None else f"`ga-tune resume {self.path.parent} --repair`"

    def scan(self) -> tuple[list[dict[str, Any]], list[tuple[int, str, str]]]:
        """The records of the complete lines, and the bad ones as ``(line number, text, problem)``; a torn last
        line (no newline) is neither."""
        if not self.path.exists():
            return [], []
        records, bad = [], []
        # Lines end at b"\n" only, here and in drop_lines, so that both number them alike (a stray \r or \x0b
        # inside a damaged line is not a line break); the last piece, without its newline, is a torn line.
        for number, raw in enumerate(self.path.read_bytes().split(b"\n")[:-1], start=1):
            line = raw.decode("utf-8", errors="replace")
            if not line.strip():
                continue
            problem = _problem(line, self.record_keys)
            if problem is None:
                records.append(json.loads(line))
            else:
                bad.append((number, line, problem))
        return records, bad

    def records(self) -> list[dict[str, Any]]:
        """Every record; a bad complete line raises a :class:`~ga_tune.errors.ConfigError` naming it."""
        records, bad = self.scan()
        if bad:
            number, line, problem = bad[0]
            more = f" (and {len(bad) - 1} more bad lines)" if len(bad) > 1 else ""
            raise ConfigError(
                f"{self.path} line {number} is {problem}{more}: restore the file, or drop the line with {self.repair}"
            )
        return records

    def drop_torn_tail(self) -> None:
        """Cut a last line that a crash left without its newline, so that the next append starts a line."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as file:
                file.truncate(data.rfind(b"\n") + 1)
                os.fsync(file.fileno())

    def drop_lines(self, numbers: set[int], keep: str | Path) -> None:
        """Rewrite the journal without the lines ``numbers`` (1-based), appending them to ``keep`` first."""
        lines = [line + b"\n" for line in self.path.read_bytes().split(b"\n")[:-1]]  # as scan numbers them
        with open(keep, "ab") as file:
            file.writelines(lines[n - 1] for n in sorted(numbers))
            file.flush()
            os.fsync(file.fileno())
        atomic_write_bytes(self.path, b"".join(line for n, line in enumerate(lines, start=1) if n not in numbers))

    def append(self, record: dict[str, Any]) -> None:
        line = json.dumps(record, separators=(",", ":"), allow_nan=False)
        with self.path.open("a") as file:
            file.write(line + "\n")
            file.flush()
            os.fsync(file.fileno())


def _unsupported(path: Path, error: OSError) -> ConfigError:
    return ConfigError(
        f"cannot lock {path}: {error.strerror} (the file system does not support flock, e.g. some network mounts); "
        "put the run folder (--out) on a local disk"
    )


def _holder(directory: Path) -> str:
    try:
        return (directory / RunLock.NAME).read_text(errors="replace").strip() or "unknown"
    except OSError:
        return "unknown"


def live_holder(directory: str | Path) -> str | None:
    """Who holds the lock of a run directory (``"PID on HOST"``) if a process holds it now, else ``None``."""
    directory = Path(directory)
    try:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return None  # no such folder: no live run there
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return None
    except BlockingIOError:
        return _holder(directory)
    except OSError as error:
        raise _unsupported(directory, error) from None
    finally:
        os.close(fd)


class RunLock:
    """An exclusive lock on a run directory for the life of one tuner process.

    The lock is a ``flock`` on the directory itself, so that removing ``ga-tune.lock`` cannot let a second run in;
    as soon as it holds the lock it writes ``PID on HOST`` into ``ga-tune.lock``, for the process turned away.

    :param directory: the run directory (it must exist)
    :raise ConfigError: another process holds the lock (the message names it), the folder is not writable, or the
        file system cannot lock
    """

    NAME = "ga-tune.lock"

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self.path = self.directory / self.NAME
        try:
            self._fd: int | None = os.open(self.directory, os.O_RDONLY | os.O_DIRECTORY)
        except OSError as error:
            raise ConfigError(f"cannot open the run folder {self.directory}: {error.strerror}; pick another --out") from None
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.release()
            raise ConfigError(
                f"{self.directory} is in use by ga-tune process {_holder(self.directory)} (it holds the lock of "
                f"{self.path}); wait for it to end or stop it, then run `ga-tune resume {self.directory}`"
            ) from None
        except OSError as error:
            self.release()
            raise _unsupported(self.path, error) from None
        try:
            self._previous = self.path.read_bytes() if self.path.exists() else None  # restored by discard()
            atomic_write_text(self.path, f"{os.getpid()} on {socket.gethostname()}\n")
        except OSError as error:
            self.release()
            raise ConfigError(
                f"cannot write the lock file {self.path}: {error.strerror}; the run folder must be writable"
            ) from None

    def discard(self) -> None:
        """Put ``ga-tune.lock`` back as it was (removed if it was not there) and release the lock."""
        if self._fd is not None:
            if self._previous is None:
                self.path.unlink(missing_ok=True)
            else:
                atomic_write_bytes(self.path, self._previous)
        self.release()

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
