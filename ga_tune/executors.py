"""Where evaluations run: in-process (``serial``), one isolated process each (``process``), or on Dask (``dask``).

Isolation: :func:`run_isolated` evaluates one task in a fresh child process and waits for its result at most
``timeout`` seconds. An exception, a NaN, a timeout (the child is killed) or a child that dies (segfault, OOM kill)
all come back as an :class:`EvalResult` with ``status`` and ``error`` set, so one bad chromosome never takes the
tuner down. Children fork from a ``forkserver`` that has imported the target's heavy modules once (its
``TargetSpec.preload``), so isolation costs milliseconds, not an import of torch per evaluation. Each child limits
torch and the BLAS libraries to one thread: N workers on N cores then run N times faster instead of fighting over
threads.

Every executor (:class:`Executor`) takes tasks one at a time (``submit``) and hands back each result as it finishes
(``next_result``), so the tuner can start the next evaluation whenever a worker frees; ``run(tasks)`` yields an
:class:`EvalResult` per task of a batch, in finishing order.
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
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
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


def _reap(process: multiprocessing.process.BaseProcess, live: set | None) -> None:
    """Wait a little for ``process`` to exit, then kill it; forget it."""
    process.join(5)
    if process.is_alive():
        process.kill()
        process.join()
    if live is not None:
        live.discard(process)


def run_isolated(
    task: EvalTask, timeout: float | None, context: multiprocessing.context.BaseContext, live: set | None = None
) -> EvalResult:
    """Evaluate ``task`` in a child process of ``context``; kill it after ``timeout`` seconds.

    A result is returned as soon as it is received: a child that has sent it may take seconds more to exit (its
    atexit hooks, a target's non-daemon threads, a loaded machine), and a result held back meanwhile would be lost
    if the tuner were killed then, so the child is reaped in the background.

    :param live: a set to which the running child is added while it runs (so that an executor can kill it)
    """
    start = time.perf_counter()
    receiver, sender = context.Pipe(duplex=False)
    # every start-method context has Process; typeshed's BaseContext does not say so
    process = context.Process(  # type: ignore[attr-defined]
        target=_child_main, args=(task, sender, os.getpid()), name=f"ga-eval-{task.eval_id}"
    )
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
    except BaseException:
        _reap(process, live)
        raise
    finally:
        receiver.close()
    if result is not None and result.status != "timeout":
        threading.Thread(target=_reap, args=(process, live), daemon=True, name=f"ga-reap-{task.eval_id}").start()
    else:
        _reap(process, live)
    if result is None:
        result = EvalResult(task.eval_id, "killed", error=f"the worker process died with exit code {process.exitcode}")
    if result.status != "ok" or not result.worker:
        result.worker = result.worker or f"{socket.gethostname()}:{process.pid}"
    result.wall_time = time.perf_counter() - start
    return result


class Executor:
    """What every executor does: :meth:`submit` tasks, take each :meth:`next_result` as it finishes, :meth:`close`.

    ``run(tasks)`` does all three for a batch: it yields a result per task, in finishing order.
    """

    startup_seconds = 0.0  # time spent making the executor ready (a Dask cluster's start), apart from evaluations

    @property
    def slots(self) -> int:
        """How many evaluations it can run at once (what ``workers`` defaults to)."""
        return 1

    def submit(self, task: EvalTask) -> None:
        raise NotImplementedError

    def next_result(self) -> EvalResult:
        """Wait for the next task to finish (any submitted one) and return its result."""
        raise NotImplementedError

    def cancel(self) -> None:
        """Stop every submitted task that has not finished (after an interrupt)."""

    def close(self) -> None:
        self.cancel()

    def run(self, tasks: Iterable[EvalTask]) -> Iterator[EvalResult]:
        tasks = list(tasks)
        for task in tasks:
            self.submit(task)
        try:
            for _ in tasks:
                yield self.next_result()
        finally:
            self.cancel()


class SerialExecutor(Executor):
    """Evaluate in the tuner's own process, one after the other: no isolation and no timeout (for debugging)."""

    def __init__(self) -> None:
        self.queue: deque[EvalTask] = deque()

    def submit(self, task: EvalTask) -> None:
        self.queue.append(task)

    def next_result(self) -> EvalResult:
        return evaluate(self.queue.popleft())

    def cancel(self) -> None:
        self.queue.clear()


class ProcessExecutor(Executor):
    """Evaluate up to ``workers`` tasks at a time, each in its own isolated process; more wait in a queue.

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
        self.pool: ThreadPoolExecutor | None = None
        self.futures: set[Future] = set()

    @property
    def slots(self) -> int:
        return self.workers

    def submit(self, task: EvalTask) -> None:
        if self.pool is None:
            self.pool = ThreadPoolExecutor(self.workers, thread_name_prefix="ga-wait")
        self.futures.add(self.pool.submit(run_isolated, task, self.timeout, self.context, self.live))

    def next_result(self) -> EvalResult:
        if not self.futures:
            raise RuntimeError("no task is running")
        done, _ = wait(self.futures, return_when=FIRST_COMPLETED)
        future = next(iter(done))
        self.futures.discard(future)
        return future.result()

    def cancel(self) -> None:
        """Drop the queued tasks and kill the evaluations still running."""
        for future in self.futures:
            future.cancel()
        self.futures.clear()
        for process in list(self.live):
            process.kill()

    def close(self) -> None:
        self.cancel()
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = None


def _dask_evaluate(task: EvalTask, timeout: float | None, preload: Sequence[str]) -> EvalResult:
    return run_isolated(task, timeout, isolation_context(preload))


def _can_fork() -> bool:
    return not multiprocessing.current_process().daemon


class DaskExecutor(Executor):
    """Evaluate on a Dask ``distributed`` cluster, each task isolated in a child of its Dask worker. One cluster
    (or one connection) serves the whole run; its start-up time is :attr:`startup_seconds`.

    :param address: scheduler address (``tcp://host:8786``), or ``"local"`` to start a ``LocalCluster`` of
        ``workers`` single-threaded worker processes on 127.0.0.1; ignored with ``client``
    :param client: an existing ``distributed.Client`` to use (not closed by :meth:`close`)
    :param workers: size of the local cluster (ignored with a scheduler address or a client)
    :param timeout: seconds per evaluation before its process is killed
    :param preload: modules each worker's forkserver imports once
    :param connect_timeout: seconds to wait for the scheduler

    Dask worker processes are daemonic by default, and daemonic processes cannot have children: start the workers
    of your own cluster with ``DASK_DISTRIBUTED__WORKER__DAEMON=False``. The local cluster does it itself.
    """

    def __init__(
        self,
        *,
        address: str | None = None,
        client: Any = None,
        workers: int = 1,
        timeout: float | None = None,
        preload: Sequence[str] = (),
        connect_timeout: float = 30.0,
    ) -> None:
        try:
            import dask
            from distributed import Client, LocalCluster, as_completed
        except ImportError as error:
            raise ConfigError(f"--executor dask needs the 'dist' extra: pip install 'sb3-aacher[dist]' ({error})") from None
        begin = time.perf_counter()
        self.timeout, self.preload = timeout, tuple(preload)
        self.cluster = None
        self.own_client = client is None
        self.client = client
        self.futures: set = set()
        if client is None:
            if address in (None, "local"):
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
        self.completed = as_completed()
        self.startup_seconds = time.perf_counter() - begin

    @property
    def slots(self) -> int:
        """The cluster's threads, all workers together, now."""
        return sum(self.client.nthreads().values())

    def submit(self, task: EvalTask) -> None:
        future = self.client.submit(_dask_evaluate, task, self.timeout, self.preload, pure=False)
        self.futures.add(future)
        self.completed.add(future)

    def next_result(self) -> EvalResult:
        if not self.futures:
            raise RuntimeError("no task is running")
        future = next(self.completed)
        self.futures.discard(future)
        return future.result()

    def cancel(self) -> None:
        if self.futures:
            self.client.cancel(list(self.futures))
            self.futures.clear()
            self.completed.clear()

    def close(self) -> None:
        if self.client is not None:
            self.cancel()
            if self.own_client:
                self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(
    kind: str, *, workers: int = 1, timeout: float | None = None, address: str | None = None, preload: Sequence[str] = ()
) -> Executor:
    """Build the executor called ``kind`` (one of :data:`EXECUTORS`)."""
    if kind == "serial":
        return SerialExecutor()
    if kind == "process":
        return ProcessExecutor(workers=workers, timeout=timeout, preload=preload)
    if kind == "dask":
        return DaskExecutor(address=address or "local", workers=workers, timeout=timeout, preload=preload)
    raise ConfigError(f"unknown executor {kind!r}; use one of {', '.join(EXECUTORS)}")
