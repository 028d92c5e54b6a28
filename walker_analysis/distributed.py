"""Coarse chunks of work on local processes or on a Dask cluster, behind one Executor interface.

:func:`open_executor` gives a ``concurrent.futures.Executor``: in this process (``workers=1``),
a local process pool (``workers=N``), or the executor of a ``dask.distributed.Client`` connected
to an existing scheduler (``scheduler="tcp://HOST:PORT"``, started with ``dask scheduler`` and
``dask worker`` as on any cluster). :func:`run_chunks` maps a picklable module-level function
over the chunks and returns the results in the chunks' order whatever the completion order,
reporting each chunk as it completes. A chunk whose worker dies is run again (Dask reschedules it
by itself; a broken local pool is replaced and the unfinished chunks resubmitted), so no cell is
lost; an unreachable scheduler is one clear error within ``connect_timeout`` seconds.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import re
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from walker_analysis.model_args import UsageError

T = TypeVar("T")
R = TypeVar("R")

CONNECT_TIMEOUT = 5.0  # s
MAX_RERUNS = 3  # times a chunk is run again after its worker died
_ADDRESS = re.compile(r"^tcp://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.-]+):(\d{1,5})$")


class DistributedError(RuntimeError):
    """The cluster cannot be reached or lost the work; the message says which and why."""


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
    m = _ADDRESS.match(text)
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
        try:
            yield client.get_executor(pure=False)
        finally:
            client.close()
    elif workers <= 1:
        yield InlineExecutor()
    else:
        with cf.ProcessPoolExecutor(max_workers=workers) as pool:
            yield pool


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
    try:
        for attempt in range(MAX_RERUNS + 1):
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
    finally:
        for f in fresh:
            f.shutdown(wait=True, cancel_futures=True)
    return [results[i] for i in range(len(chunks))]
