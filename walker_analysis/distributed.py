"""Coarse chunks of work on local processes or on a Dask cluster, behind one Executor interface.

:func:`open_executor` gives a ``concurrent.futures.Executor``: in this process (``workers=1``),
a local process pool (``workers=N``), or the executor of a ``dask.distributed.Client`` connected
to an existing scheduler (``scheduler="tcp://HOST:PORT"``, started with ``dask scheduler`` and
``dask worker`` as on any cluster). :func:`run_chunks` maps a picklable module-level function
over the chunks and returns the results in the chunks' order whatever the completion order,
reporting each chunk as it completes. A chunk whose worker dies is run again (Dask reschedules it
by itself; a broken local pool is replaced and the unfinished chunks resubmitted), so no cell is
lost; an unreachable scheduler is one clear error within ``connect_timeout`` seconds.

Ctrl-C (or any exception) in the parent cancels the queued chunks and terminates the local worker
processes at once, rather than waiting for every queued chunk; the workers ignore SIGINT (the
parent ends them) and end themselves when the parent dies (PR_SET_PDEATHSIG on Linux, and a
check of the parent's pid before each chunk), so no worker outlives its command. On Dask the
client cancels its futures and closes; a chunk already running on a worker cannot be killed
there (it would take the worker), so the chunk functions call :func:`stop_if_cancelled` between
their cells and give the worker's thread back within a cell or so of the cancel.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os
import re
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from walker_analysis.model_args import UsageError

T = TypeVar("T")
R = TypeVar("R")

CONNECT_TIMEOUT = 5.0  # s
MAX_RERUNS = 3  # times a chunk is run again after its worker died
_ADDRESS = re.compile(r"tcp://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.-]+):(\d{1,5})")  # fullmatch


_PARENT: list[int] = []  # in a local pool's worker: the pid of the process that started it

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


class DistributedError(RuntimeError):
    """The cluster cannot be reached or lost the work; the message says which and why."""


class ChunkCancelledError(Exception):
    """Raised inside a chunk whose Dask future was cancelled: the chunk stops; nobody reads it."""


def _dask_task_state() -> str | None:
    """The worker's state of the Dask task this thread runs ("executing", "cancelled", ...), or
    None outside a Dask task. Looks only if distributed is imported (a worker has it)."""
    if "distributed" not in sys.modules:
        return None
    from dask.context import thread_state
    from distributed.worker import get_worker

    key = getattr(thread_state, "key", None)
    if key is None:
        return None
    try:
        task = get_worker().state.tasks.get(key)
    except ValueError:  # no worker in this thread
        return None
    return "released" if task is None else str(task.state)


def in_dask_task() -> bool:
    return _dask_task_state() is not None


def stop_if_cancelled() -> None:
    """In a chunk running as a Dask task whose future was cancelled (Ctrl-C in the client, or
    the client gone): raise ChunkCancelledError, so the worker is free for the next run. Elsewhere a
    no-op (local workers are terminated instead)."""
    state = _dask_task_state()
    if state is not None and state in ("cancelled", "released", "forgotten"):
        raise ChunkCancelledError("the run was cancelled")


class InlineExecutor(cf.Executor):
    """Runs each submitted call at once in this process (workers = 1): no pickling, same results."""

    def submit(self, fn: Callable[..., R], /, *args: Any, **kwargs: Any) -> cf.Future[R]:
        fut: cf.Future[R] = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # delivered through the future, as any executor does
            fut.set_exception(exc)
        return fut


def check_scheduler_address(text: str) -> str:
    """tcp://HOST:PORT with a port in 1..65535, else UsageError naming --scheduler."""
    m = _ADDRESS.fullmatch(text)  # not match: "$" would let a trailing newline through
    if m is None or not 0 < int(m.group(2)) < 65536:
        raise UsageError(f"--scheduler {text!r}: expected tcp://HOST:PORT (a dask.distributed scheduler)")
    return text


def connect(address: str, timeout: float = CONNECT_TIMEOUT) -> Any:
    """A dask.distributed Client on the scheduler at ``address``, or DistributedError."""
    from distributed import Client

    try:
        return Client(address, timeout=timeout, set_as_default=False)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError) as exc:
        raise DistributedError(
            f"--scheduler {address}: no Dask scheduler answered within {timeout:g} s ({exc})"
        ) from None


@contextlib.contextmanager
def open_executor(
    workers: int = 1, scheduler: str | None = None, connect_timeout: float = CONNECT_TIMEOUT
) -> Iterator[cf.Executor]:
    """The executor of a run: Dask when ``scheduler`` is given, else local (inline or processes)."""
    if scheduler is not None:
        client = connect(check_scheduler_address(scheduler), connect_timeout)
        executor = client.get_executor(pure=False)
        try:
            yield executor
        except BaseException:
            # Ctrl-C or an error: the queued and running chunks are cancelled on the scheduler
            # (running ones stop at their next stop_if_cancelled), not left for the cluster to
            # run; from a thread, so that a scheduler gone quiet cannot hold the exit up
            cancel = threading.Thread(target=_cancel_all, args=(executor,), daemon=True)
            cancel.start()
            cancel.join(connect_timeout)
            raise
        finally:
            client.close()
    elif workers <= 1:
        yield InlineExecutor()
    else:
        pool = process_pool(workers)
        try:
            yield pool
        except BaseException:
            stop_pool(pool)
            raise
        pool.shutdown(wait=True)


def _cancel_all(executor: cf.Executor) -> None:
    """Cancel a Dask executor's futures (its shutdown without waiting); quiet about failures."""
    with contextlib.suppress(Exception):
        executor.shutdown(wait=False)


def _worker_init() -> None:
    """A local pool worker: Ctrl-C is the parent's to handle; die with the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _PARENT[:] = [os.getppid()]
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != _PARENT[0]:  # the parent died before prctl took effect
        os._exit(1)


def _guarded(fn: Callable[[T], R], chunk: T) -> R:
    """fn(chunk), unless this is a local pool worker whose parent has gone: then exit at once."""
    if _PARENT and os.getppid() != _PARENT[0]:
        os._exit(1)
    return fn(chunk)


def process_pool(workers: int) -> cf.ProcessPoolExecutor:
    """A local process pool whose workers ignore SIGINT and die with this process."""
    return cf.ProcessPoolExecutor(max_workers=workers, initializer=_worker_init)


def stop_pool(pool: cf.Executor) -> None:
    """Cancel the queued chunks and, for a local pool, terminate its workers now (no waiting
    for the running chunks)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(timeout=2.0)
            if p.is_alive():
                p.kill()
                p.join(timeout=2.0)


def interrupted(
    command: str, done: int, total: int | None, unit: str, progress_shown: bool, written: Sequence[str] = ()
) -> int:
    """The one line of a run stopped by Ctrl-C: how much was done (of ``total``, when known), and
    what was written (the files complete before it; none by sweep and basin); exit code 130."""
    if progress_shown:
        sys.stderr.write("\n")
    wrote = f"wrote {', '.join(written)}" if written else "nothing written"
    of = f" of {total}" if total is not None else ""
    print(f"walker {command}: interrupted: {done}{of} {unit} done, {wrote}", file=sys.stderr)
    return 130


def _broken_pool(exc: BaseException) -> bool:
    # imported here: concurrent.futures.process (multiprocessing) is not on `walker simulate`'s
    # path, which imports this module for DistributedError
    from concurrent.futures.process import BrokenProcessPool

    return isinstance(exc, BrokenProcessPool)


def _raised_in_dask_executor(exc: BaseException) -> bool:
    """Raised by distributed's concurrent.futures adapter itself, not passed on from a task: its
    _cascade_future unpacks the result of a future whose worker was killed as (type, exc, tb) and
    failed so once in a full test run (ValueError: too many values to unpack)."""
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    path = tb.tb_frame.f_code.co_filename.replace("\\", "/")
    return path.endswith("/distributed/cfexecutor.py")


def _lost_worker(exc: BaseException) -> bool:
    """A failure of the machinery (the worker died), not of the chunk's own code."""
    if _broken_pool(exc) or _raised_in_dask_executor(exc):
        return True
    return type(exc).__name__ in ("KilledWorker", "CommClosedError", "FutureCancelledError")


def run_chunks(
    fn: Callable[[T], R],
    chunks: Sequence[T],
    executor: cf.Executor | None,
    on_done: Callable[[int, R], None] | None = None,
    make_executor: Callable[[], cf.Executor] | None = None,
) -> list[R]:
    """fn over the chunks on ``executor`` (None: in this process), results in the chunks' order.

    ``on_done(index, result)`` is called as each chunk completes (progress). A chunk lost with its
    worker is run again, up to MAX_RERUNS times, on ``executor`` or, when a local pool broke, on a
    fresh one from ``make_executor``."""
    results: dict[int, R] = {}
    todo = list(range(len(chunks)))
    ex: cf.Executor = executor if executor is not None else InlineExecutor()
    fresh: list[cf.Executor] = []
    ok = False
    try:
        for attempt in range(MAX_RERUNS + 1):
            if isinstance(ex, cf.ProcessPoolExecutor):  # local workers check their parent first
                futures = {ex.submit(_guarded, fn, chunks[i]): i for i in todo}
            else:
                futures = {ex.submit(fn, chunks[i]): i for i in todo}
            lost: list[int] = []
            broken = False
            for fut in cf.as_completed(futures):
                i = futures[fut]
                try:
                    results[i] = fut.result()
                except BaseException as exc:
                    if not _lost_worker(exc):
                        raise
                    lost.append(i)
                    broken = broken or _broken_pool(exc)
                    continue
                if on_done is not None:
                    on_done(i, results[i])
            if not lost:
                break
            if attempt == MAX_RERUNS:
                raise DistributedError(
                    f"{len(lost)} chunks were lost with their workers {MAX_RERUNS + 1} times"
                )
            todo = sorted(lost)
            if broken:
                if make_executor is None:
                    raise DistributedError(
                        "the local worker pool broke (a worker died) and cannot be renewed"
                    )
                ex = make_executor()
                fresh.append(ex)
        ok = True
    finally:
        for f in fresh:
            if ok:
                f.shutdown(wait=True, cancel_futures=True)
            else:
                stop_pool(f)
    return [results[i] for i in range(len(chunks))]
