r"""One engine for batches of independent runs: in the client, on a local process pool, or on Dask.

A :class:`Batch` is a function ``run`` (module level: it is pickled to the workers) and its
payloads, one per job. :meth:`Engine.run` runs the jobs it is given and hands every result to the
caller's ``on_result`` in the client, in the order the jobs finish; the caller writes it down (a
sweep's table, a study's row file), and that is what a resume reads back
(:func:`kept_results`: a job whose result is found in the files is not run again). ``progress``
gets (jobs with a result, jobs in the batch) at the start and after every result.

**Executors** (:class:`Executor`):

* ``local``, ``jobs = 1``: the client runs the jobs one after the other (``Batch.run_here``, the
  client's own variant of ``run``, e.g. with console notices);
* ``local``, ``jobs > 1``: a process pool of ``jobs`` workers with at most ``2 jobs`` jobs in
  flight. A pool whose worker dies is restarted and the jobs it lost resubmitted, up to
  :data:`MAX_POOL_RESTARTS` times; then the batch ends with them undone. Every worker has one
  BLAS thread, exits when the client dies and reports its pid from the pool's initializer: the
  client signals the pids its workers reported and nothing else. With the ``fork`` start method
  ``Batch.before_fork`` runs in the client first (the workers inherit what it loads, e.g.
  compiled kernels);
* ``dask-local`` (a ``LocalCluster`` of ``jobs`` single-threaded processes) and ``scheduler`` (an
  existing cluster): ``2 x threads`` jobs in flight; a job whose task killed its workers is left
  undone.

**Interrupts.** A KeyboardInterrupt in the client (SIGINT; the command line turns SIGTERM into one)
ends the batch: the queued jobs never start (a shared stop flag), and the jobs in progress

* with ``Batch.keep_interrupted`` (a sweep: an interrupted run is a result, marked so) get SIGINT
  and end as interrupted; their results are delivered. A second interrupt while the client waits
  for them kills them. A job of the batch that ends interrupted by a signal of its own ends the
  batch the same way;
* without it (a study: an interrupted run is not a result and runs again on the resume) are killed
  (SIGKILL) at once, and an interrupted result is never delivered.

An exception raised by ``run`` becomes ``Batch.on_error``'s result for that job; without
``on_error`` it ends the batch (the jobs in progress finish first) and is raised in the client.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from types import FrameType, TracebackType
from typing import Any, Generic, Literal, TypeVar, cast

from ..errors import InputError

P = TypeVar("P")
R = TypeVar("R")
T = TypeVar("T")

MAX_POOL_RESTARTS = 3
"""A local pool whose worker died is restarted this many times at most, then the batch ends."""


class ClientOnly(Generic[T]):
    """A value that stays in the process that made it: pickled (sent to a worker) it arrives empty.

    A plan keeps here what it built to validate a run, so that the client, running that job
    itself, does not build it again, while a worker (which gets the payload pickled) builds its own.
    """

    __slots__ = ("_value",)

    def __init__(self, value: T | None = None) -> None:
        self._value = value

    def __reduce__(self) -> tuple[type[ClientOnly[Any]], tuple[()]]:
        return (ClientOnly, ())

    def peek(self) -> T | None:
        """The value (None once taken, or in another process)."""
        return self._value

    def take(self) -> T | None:
        """The value, handed over once: the holder keeps it alive no longer."""
        value, self._value = self._value, None
        return value


@dataclass(frozen=True)
class Executor:
    """Where the jobs go: ``local`` (``jobs`` processes; 1 = the client itself), ``dask-local`` or ``scheduler``."""

    kind: Literal["local", "dask-local", "scheduler"] = "local"
    jobs: int = 1
    address: str | None = None
    connect_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise InputError("--jobs", self.jobs, "must be >= 1")
        if self.kind == "scheduler" and not self.address:
            raise InputError("--scheduler", self.address, "needs an address (tcp://host:8786)")
        if not self.connect_timeout_s > 0:
            raise InputError("--connect-timeout", self.connect_timeout_s, "must be > 0")

    @property
    def option(self) -> str:
        """The command-line option that chose it."""
        return {"local": "--jobs", "dask-local": "--dask-local", "scheduler": "--scheduler"}[self.kind]


@dataclass(frozen=True)
class Batch(Generic[P, R]):
    """Independent jobs: ``run(payloads[i])`` for each job ``i`` (see the module docstring)."""

    run: Callable[[P], R]
    """Module-level (pickled by reference to the workers); runs in the client or in a worker."""
    payloads: Sequence[P]
    names: Sequence[str]
    """One per job, for the messages (a run id, a run folder's name)."""
    interrupted: Callable[[R], bool]
    """Whether a result is that of a job cut short by an interrupt."""
    keep_interrupted: bool = False
    """An interrupted result is a result (delivered, and the jobs in progress are let finish as interrupted) or not."""
    what: str = "batch"
    """What the user runs again to resume (``study``, ``sweep``), for the messages."""
    run_here: Callable[[P], R] | None = None
    """The client's own variant of ``run`` (``jobs = 1``); None: ``run``."""
    on_error: Callable[[int, Exception], R] | None = None
    """The result of job ``i`` whose run raised; None: the exception ends the batch."""
    before_fork: Callable[[Sequence[int]], None] | None = None
    """Called in the client with the jobs to run before a pool forks its workers (``fork`` start method only)."""


@dataclass(frozen=True)
class BatchOutcome:
    """What :meth:`Engine.run` did."""

    interrupted: bool
    undone: tuple[int, ...]
    """The jobs given that got no result (interrupted, skipped, or lost with their workers)."""


def kept_results(count: int, kept: Callable[[int], R | None]) -> dict[int, R]:
    """Resume by files: ``{i: result}`` of the jobs ``0 .. count - 1`` whose result ``kept(i)`` finds written."""
    found: dict[int, R] = {}
    for i in range(count):
        result = kept(i)
        if result is not None:
            found[i] = result
    return found


class Engine:
    """Runs batches on one :class:`Executor`; a context manager (it connects to Dask when made, closes it on exit).

    Raises :class:`~sdreapf.errors.InputError` when made, before anything runs: Dask missing, a
    ``LocalCluster`` that does not start, an unreachable scheduler.
    """

    def __init__(self, executor: Executor) -> None:
        self.executor = executor
        self._dask = _Dask(executor) if executor.kind != "local" else None

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Close the Dask client and the cluster it started (if any)."""
        if self._dask is not None:
            self._dask.close()
            self._dask = None

    def run(
        self,
        batch: Batch[P, R],
        todo: Iterable[int],
        on_result: Callable[[int, R], None],
        *,
        done: int = 0,
        progress: Callable[[int, int], None] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> BatchOutcome:
        """Run the jobs ``todo`` of ``batch``; ``done`` jobs already have a result (kept from the files).

        ``on_result(i, result)`` is called in the client for every result (an interrupted one
        only with ``keep_interrupted``), then ``progress(jobs with a result, jobs in the batch)``.
        """
        todo = list(todo)
        total = len(batch.payloads)
        delivered: set[int] = set()
        count = done

        def deliver(i: int, result: R) -> None:
            nonlocal count
            if batch.interrupted(result) and not batch.keep_interrupted:
                return  # not a result: the job runs again on the resume
            on_result(i, result)
            delivered.add(i)
            count += 1
            if progress is not None:
                progress(count, total)

        if progress is not None:
            progress(count, total)
        say = log if log is not None else _silent
        if self._dask is not None:
            interrupted = self._dask.run(batch, todo, deliver, say)
        elif self.executor.jobs == 1:
            interrupted = _serial(batch, todo, deliver)
        else:
            interrupted = _local_pool(batch, todo, self.executor.jobs, deliver, say)
        return BatchOutcome(interrupted, tuple(i for i in todo if i not in delivered))


def _silent(line: str) -> None:
    """A log that says nothing."""


# --- the client itself ---------------------------------------------------------------------------


def _serial(batch: Batch[P, R], todo: Sequence[int], deliver: Callable[[int, R], None]) -> bool:
    """Run ``todo`` one after the other in the client; return whether it was interrupted."""
    run = batch.run_here if batch.run_here is not None else batch.run
    try:
        for i in todo:
            try:
                result = run(batch.payloads[i])
            except Exception as err:
                if batch.on_error is None:
                    raise
                result = batch.on_error(i, err)
            deliver(i, result)
            if batch.interrupted(result):
                return True
    except KeyboardInterrupt:
        return True
    return False


# --- a local process pool ------------------------------------------------------------------------

_DONE, _SKIPPED, _INTERRUPTED = "done", "skipped", "interrupted"
_NOTHING: Any = object()

_STOP: Any = None  # a multiprocessing Event in a pool worker: set when the batch ends early
_FINISH = False  # in a pool worker: a job in progress takes SIGINT/SIGTERM and ends as interrupted
_LIMITS: Any = None  # the worker's BLAS limit (threadpoolctl), kept for the worker's life


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:  # the client died (SIGKILL): a worker must not outlive it
            os._exit(1)
        time.sleep(0.5)


def _worker_init(parent: int, pids: Any, stop: Any, finish: bool) -> None:
    """Pool worker: SIGINT is the client's to handle (a job may take it, see :func:`_call`), one BLAS thread, report the pid, exit with the client."""
    global _STOP, _FINISH, _LIMITS
    _STOP, _FINISH = stop, finish
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the client's handler, inherited through fork
    from threadpoolctl import threadpool_limits

    _LIMITS = threadpool_limits(limits=1, user_api="blas")
    pids.put(os.getpid())  # before the worker takes any job: the client can signal every worker that runs one
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _interrupt_once(signum: int, frame: FrameType | None) -> None:
    for held in (signal.SIGINT, signal.SIGTERM):  # a second signal (the client forwards one) is ignored
        signal.signal(held, signal.SIG_IGN)
    raise KeyboardInterrupt


def _call(run: Callable[[P], R], payload: P) -> tuple[str, R | None]:
    """One job in a pool worker: (``done``, result), (``skipped``, None) once the batch stopped, or (``interrupted``, None)."""
    result = _NOTHING
    try:
        if _FINISH:
            for signum in (signal.SIGINT, signal.SIGTERM):
                signal.signal(signum, _interrupt_once)
        try:
            if _STOP.is_set():
                return _SKIPPED, None
            result = run(payload)
        finally:
            if _FINISH:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
    except KeyboardInterrupt:  # the job did not return: a signal before, in or after it (its result, if any, is kept)
        pass
    return (_INTERRUPTED, None) if result is _NOTHING else (_DONE, result)


class _Workers:
    """The pids of one pool's workers, as each reported its own from the initializer (no executor internals)."""

    def __init__(self, context: Any) -> None:
        self.queue = context.SimpleQueue()
        self.pids: set[int] = set()

    def collect(self) -> None:
        """Read the pids reported so far (the pipe never fills up)."""
        while not self.queue.empty():
            self.pids.add(int(self.queue.get()))

    def signal(self, signum: int) -> None:
        """Send ``signum`` to every worker that reported (a worker that ended is skipped)."""
        self.collect()
        for pid in sorted(self.pids):
            try:
                os.kill(pid, signum)
            except OSError:
                pass

    def close(self) -> None:
        self.queue.close()


def _local_pool(batch: Batch[P, R], todo: Sequence[int], jobs: int, deliver: Callable[[int, R], None], log: Callable[[str], None]) -> bool:
    """Run ``todo`` on a process pool, ``2 jobs`` in flight; return whether it was interrupted (see the module docstring)."""
    context = multiprocessing.get_context()
    if batch.before_fork is not None and context.get_start_method() == "fork":
        batch.before_fork(todo)
    stop = context.Event()
    pending = deque(todo)
    restarts = 0
    error: Exception | None = None
    while pending:
        workers = _Workers(context)
        pool = ProcessPoolExecutor(
            max_workers=jobs, mp_context=context, initializer=_worker_init, initargs=(os.getpid(), workers.queue, stop, batch.keep_interrupted)
        )
        inflight: dict[Future[tuple[str, R | None]], int] = {}
        broken = ended = False
        try:
            while (pending and error is None and not ended) or inflight:
                while pending and error is None and not ended and not broken and len(inflight) < 2 * jobs:
                    i = pending.popleft()
                    try:
                        inflight[pool.submit(_call, batch.run, batch.payloads[i])] = i
                    except BrokenProcessPool:
                        pending.appendleft(i)
                        broken = True
                if not inflight:
                    break
                finished, _ = wait(inflight, return_when=FIRST_COMPLETED)
                workers.collect()
                for future in finished:
                    i = inflight.pop(future)
                    try:
                        kind, result = future.result()
                    except BrokenProcessPool:
                        pending.appendleft(i)
                        broken = True
                        continue
                    except Exception as err:  # e.g. a result that cannot be unpickled
                        if batch.on_error is None:
                            error = error or err
                            stop.set()  # the queued jobs never start; those in progress finish
                            continue
                        kind, result = _DONE, batch.on_error(i, err)
                    if kind == _DONE:
                        deliver(i, cast(R, result))  # a done job has its result
                    if batch.keep_interrupted and (kind == _INTERRUPTED or (kind == _DONE and batch.interrupted(cast(R, result)))):
                        ended = True  # a signal of its own (e.g. Ctrl-C to the whole group): the batch ends as on an interrupt
                if broken or ended:
                    break
        except KeyboardInterrupt:
            ended = True
        except BaseException:
            stop.set()
            workers.signal(signal.SIGKILL)
            pool.shutdown(wait=False, cancel_futures=True)
            workers.close()
            raise
        if ended:
            _end(batch, pool, workers, stop, inflight, deliver)
            return True
        if broken:
            pending.extendleft(reversed(list(inflight.values())))
            workers.signal(signal.SIGKILL)
        pool.shutdown(wait=True, cancel_futures=True)
        workers.close()
        if error is not None:
            raise error
        if broken:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                log(f"a worker process died {restarts} times; stopping with {len(pending)} run(s) not done (run the {batch.what} again to resume)")
                return False
            log(f"a worker process died; restarting the pool ({restarts}/{MAX_POOL_RESTARTS}) and resubmitting {len(pending)} run(s)")
    return False


def _end(
    batch: Batch[P, R],
    pool: ProcessPoolExecutor,
    workers: _Workers,
    stop: Any,
    inflight: dict[Future[tuple[str, R | None]], int],
    deliver: Callable[[int, R], None],
) -> None:
    """End an interrupted pool: nothing queued starts; the jobs in progress end as interrupted (delivered) or are killed."""
    stop.set()
    for future in inflight:
        future.cancel()
    if batch.keep_interrupted:
        workers.signal(signal.SIGINT)  # an idle worker ignores it
        try:
            for future, i in inflight.items():
                if future.cancelled():
                    continue
                try:
                    kind, result = future.result()
                except Exception:  # a worker lost in the interrupt: its job stays undone
                    continue
                if kind == _DONE:
                    deliver(i, cast(R, result))  # a done job has its result
            pool.shutdown(wait=True, cancel_futures=True)
            workers.close()
            return
        except KeyboardInterrupt:  # a second interrupt: stop waiting for them
            pass
    workers.signal(signal.SIGKILL)
    pool.shutdown(wait=False, cancel_futures=True)
    workers.close()


# --- Dask ----------------------------------------------------------------------------------------


class _Dask:
    """A Dask client (and the LocalCluster it owns, if any)."""

    def __init__(self, executor: Executor) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise InputError(executor.option, executor.address or True, "needs Dask: pip install 'sdreapf[dask]'") from None
        self.cluster: Any = None
        if executor.kind == "dask-local":
            try:
                self.cluster = LocalCluster(n_workers=executor.jobs, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR)
            except RuntimeError as err:  # its workers are spawned: they import the caller's __main__ again
                hint = '; a script that starts one needs `if __name__ == "__main__":` around it'
                raise InputError("--dask-local", executor.jobs, f"the Dask LocalCluster did not start ({err}){hint}") from None
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(executor.address, timeout=f"{executor.connect_timeout_s}s")
            except (OSError, TimeoutError, ValueError) as err:
                raise InputError("--scheduler", executor.address, f"cannot connect: {err}") from None

    def close(self) -> None:
        """Close the client and the cluster it started."""
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def run(self, batch: Batch[P, R], todo: Sequence[int], deliver: Callable[[int, R], None], log: Callable[[str], None]) -> bool:
        """Run ``todo``, ``2 x threads`` jobs in flight; return whether it was interrupted."""
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        window = max(2, 2 * sum(self.client.nthreads().values()))
        pending = deque(todo)
        by_key: dict[str, int] = {}
        futures = as_completed()

        def submit() -> None:
            i = pending.popleft()
            key = f"sdreapf-run-{batch.names[i]}-{uuid.uuid4().hex[:8]}"  # unique: identical calls must not merge
            by_key[key] = i
            futures.add(self.client.submit(batch.run, batch.payloads[i], key=key, pure=False))

        ended = False
        try:
            while pending and len(by_key) < window:
                submit()
            for future in futures:
                i = by_key.pop(future.key)
                result = _NOTHING
                try:
                    result = future.result()
                except KilledWorker:
                    log(f"run {batch.names[i]} killed its workers; left for the resume")
                except Exception as err:
                    if batch.on_error is None:
                        raise
                    result = batch.on_error(i, err)
                future.release()
                if result is not _NOTHING:
                    deliver(i, result)
                    if batch.keep_interrupted and batch.interrupted(result):
                        ended = True  # ends the batch as an interrupt in the client does
                        break
                if pending:
                    submit()
        except KeyboardInterrupt:
            ended = True
        except BaseException:
            for f in list(futures.futures):
                f.cancel()
            raise
        if ended:
            for f in list(futures.futures):
                f.cancel()
        return ended
