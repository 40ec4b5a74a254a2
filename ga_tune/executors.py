"""Where evaluations run: in-process (``serial``), one isolated process each (``process``), or on Dask (``dask``).

Isolation: :func:`run_isolated` evaluates one task in a fresh child process and waits for its result at most
``timeout`` seconds. An exception, a NaN, a timeout (the child is killed) or a child that dies (segfault, OOM kill)
all come back as an :class:`EvalResult` with ``status`` and ``error`` set, so one bad chromosome never takes the
tuner down. Children fork from a ``forkserver`` that has imported the target's heavy modules once (its
``TargetSpec.preload``), so isolation costs milliseconds, not an import of torch per evaluation. Each child limits
torch and the BLAS libraries to one thread: N workers on N cores then run N times faster instead of fighting over
threads.

Every executor has the same method, ``run(tasks)``, which yields an :class:`EvalResult` per task as each finishes.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import socket
import sys
import threading
import time
import traceback
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ga_tune.errors import ConfigError
from ga_tune.targets.base import Params, Target

EXECUTORS = ("serial", "process", "dask")


@dataclass(frozen=True)
class EvalTask:
    """One chromosome to score: its decoded ``params`` under each of ``seeds`` (the fitness is their mean)."""

    eval_id: int
    target: Target
    params: Params
    seeds: tuple[int, ...]


@dataclass
class EvalResult:
    """The outcome of an :class:`EvalTask`. ``status`` is ``ok``, ``failed``, ``timeout`` or ``killed``."""

    eval_id: int
    status: str
    fitness: float | None = None
    fitness_per_seed: list[float] = field(default_factory=list)
    metrics: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None
    wall_time: float = 0.0
    worker: str = ""


def to_jsonable(value: Any) -> Any:
    """Numbers, strings, lists and dicts only; NaN and infinities become ``None``, numpy values Python ones."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [to_jsonable(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, bool | int | str):
        return value
    return repr(value)


def limit_threads() -> None:
    """One thread for torch and the BLAS libraries in this process (call before any torch work)."""
    for variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[variable] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def evaluate(task: EvalTask) -> EvalResult:
    """Score ``task`` in this process; any exception or non-finite fitness gives a ``failed`` result."""
    start = time.perf_counter()
    result = EvalResult(task.eval_id, "ok", worker=worker_name())
    try:
        for seed in task.seeds:
            fitness, metrics = task.target(task.params, seed)
            fitness = float(fitness)
            if not math.isfinite(fitness):
                raise ValueError(f"the target returned a non-finite fitness {fitness} (seed {seed})")
            result.fitness_per_seed.append(fitness)
            result.metrics.append(to_jsonable(metrics))
        result.fitness = float(np.mean(result.fitness_per_seed))
    except Exception as error:
        result.status, result.fitness = "failed", None
        result.error = f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=-8)}"
    result.wall_time = time.perf_counter() - start
    return result


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists and has not exited (a zombie waiting to be reaped counts as exited)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True  # no /proc: os.kill is all we have


def _exit_with(pid: int, period: float = 0.5) -> None:
    """Exit this process soon after process ``pid`` has gone."""
    while _alive(pid):
        time.sleep(period)
    os._exit(1)


def _child_main(task: EvalTask, connection: Any, launcher: int) -> None:
    # The forkserver, this process's parent, outlives a killed tuner for a while (kill -9, SIGTERM), so the child
    # watches the process that launched it and exits with it.
    threading.Thread(target=_exit_with, args=(launcher,), daemon=True, name="ga-exit-with-launcher").start()
    limit_threads()
    connection.send(evaluate(task))
    connection.close()


_FORKSERVER_LOCK = threading.Lock()


def isolation_context(preload: Sequence[str] = ()) -> multiprocessing.context.BaseContext:
    """A ``forkserver`` context preloading ``preload`` (``spawn`` where there is no forkserver)."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    with _FORKSERVER_LOCK:
        context.set_forkserver_preload(["__main__", "ga_tune.executors", *preload])
    return context


def run_isolated(
    task: EvalTask, timeout: float | None, context: multiprocessing.context.BaseContext, live: set | None = None
) -> EvalResult:
    """Evaluate ``task`` in a child process of ``context``; kill it after ``timeout`` seconds.

    :param live: a set to which the running child is added while it runs (so that an executor can kill it)
    """
    start = time.perf_counter()
    receiver, sender = context.Pipe(duplex=False)
    process = context.Process(target=_child_main, args=(task, sender, os.getpid()), name=f"ga-eval-{task.eval_id}")
    process.start()
    sender.close()
    if live is not None:
        live.add(process)
    result = None
    try:
        if receiver.poll(timeout):
            try:
                result = receiver.recv()
            except EOFError:  # the child died before sending
                pass
        else:
            process.kill()
            result = EvalResult(task.eval_id, "timeout", error=f"no result after the timeout of {timeout} s; killed")
    finally:
        process.join(5)
        if process.is_alive():
            process.kill()
            process.join()
        receiver.close()
        if live is not None:
            live.discard(process)
    if result is None:
        result = EvalResult(task.eval_id, "killed", error=f"the worker process died with exit code {process.exitcode}")
    if result.status != "ok" or not result.worker:
        result.worker = result.worker or f"{socket.gethostname()}:{process.pid}"
    result.wall_time = time.perf_counter() - start
    return result


class SerialExecutor:
    """Evaluate in the tuner's own process, one after the other: no isolation and no timeout (for debugging)."""

    def run(self, tasks: Iterable[EvalTask]) -> Iterator[EvalResult]:
        for task in tasks:
            yield evaluate(task)

    def close(self) -> None:
        pass


class ProcessExecutor:
    """Evaluate up to ``workers`` tasks at a time, each in its own isolated process.

    :param workers: concurrent evaluations
    :param timeout: seconds per evaluation before its process is killed (``None``: no limit)
    :param preload: modules the forkserver imports once
    """

    def __init__(self, *, workers: int = 1, timeout: float | None = None, preload: Sequence[str] = ()) -> None:
        if workers < 1:
            raise ConfigError(f"{workers=} must be >= 1")
        self.workers, self.timeout = workers, timeout
        self.context = isolation_context(preload)
        self.live: set = set()

    def run(self, tasks: Iterable[EvalTask]) -> Iterator[EvalResult]:
        with ThreadPoolExecutor(self.workers, thread_name_prefix="ga-wait") as pool:
            futures = [pool.submit(run_isolated, task, self.timeout, self.context, self.live) for task in tasks]
            try:
                for future in as_completed(futures):
                    yield future.result()
            finally:
                for future in futures:
                    future.cancel()
                self.close()

    def close(self) -> None:
        """Kill the evaluations still running (after an interrupt)."""
        for process in list(self.live):
            process.kill()


def _dask_evaluate(task: EvalTask, timeout: float | None, preload: Sequence[str]) -> EvalResult:
    return run_isolated(task, timeout, isolation_context(preload))


def _can_fork() -> bool:
    return not multiprocessing.current_process().daemon


class DaskExecutor:
    """Evaluate on a Dask ``distributed`` cluster, each task isolated in a child of its Dask worker.

    :param address: scheduler address (``tcp://host:8786``), or ``"local"`` to start a ``LocalCluster`` of
        ``workers`` single-threaded worker processes on 127.0.0.1
    :param workers: size of the local cluster (ignored with a scheduler address)
    :param timeout: seconds per evaluation before its process is killed
    :param preload: modules each worker's forkserver imports once
    :param connect_timeout: seconds to wait for the scheduler

    Dask worker processes are daemonic by default, and daemonic processes cannot have children: start the workers
    of your own cluster with ``DASK_DISTRIBUTED__WORKER__DAEMON=False``. The local cluster does it itself.
    """

    def __init__(
        self,
        *,
        address: str,
        workers: int = 1,
        timeout: float | None = None,
        preload: Sequence[str] = (),
        connect_timeout: float = 30.0,
    ) -> None:
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError as error:
            raise ConfigError(f"--executor dask needs the 'dist' extra: pip install 'sb3-aacher[dist]' ({error})") from None
        self.timeout, self.preload = timeout, tuple(preload)
        self.cluster = None
        if address == "local":
            with dask.config.set({"distributed.worker.daemon": False}):
                self.cluster = LocalCluster(
                    n_workers=workers, threads_per_worker=1, host="127.0.0.1", dashboard_address=None, processes=True
                )
            address = self.cluster.scheduler_address
        try:
            self.client = Client(address, timeout=connect_timeout)
        except OSError as error:
            self.close()
            raise ConfigError(f"cannot reach the Dask scheduler at {address!r}: {error}") from None
        daemonic = [worker for worker, ok in self.client.run(_can_fork).items() if not ok]
        if daemonic:
            self.close()
            raise ConfigError(
                f"Dask workers {daemonic} are daemonic and cannot isolate evaluations in child processes; restart "
                "them with DASK_DISTRIBUTED__WORKER__DAEMON=False"
            )

    def run(self, tasks: Iterable[EvalTask]) -> Iterator[EvalResult]:
        from distributed import as_completed as dask_as_completed

        futures = [self.client.submit(_dask_evaluate, task, self.timeout, self.preload, pure=False) for task in tasks]
        try:
            for future in dask_as_completed(futures):
                yield future.result()
        finally:
            self.client.cancel(futures)

    def close(self) -> None:
        if getattr(self, "client", None) is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(
    kind: str, *, workers: int = 1, timeout: float | None = None, address: str | None = None, preload: Sequence[str] = ()
) -> SerialExecutor | ProcessExecutor | DaskExecutor:
    """Build the executor called ``kind`` (one of :data:`EXECUTORS`)."""
    if kind == "serial":
        return SerialExecutor()
    if kind == "process":
        return ProcessExecutor(workers=workers, timeout=timeout, preload=preload)
    if kind == "dask":
        return DaskExecutor(address=address or "local", workers=workers, timeout=timeout, preload=preload)
    raise ConfigError(f"unknown executor {kind!r}; use one of {', '.join(EXECUTORS)}")
