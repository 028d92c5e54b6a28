"""walker_analysis.distributed against a real local Dask cluster (a scheduler and two worker
processes started here with the venv's ``dask scheduler`` / ``dask worker`` on 127.0.0.1, free
ports): a two-parameter sweep and a basin give the local run's CSVs byte for byte, a worker killed
mid-run loses no chunk, a dead local pool worker's chunk is rerun, an unreachable scheduler is
one error line, a malformed address a usage error."""

from __future__ import annotations

import concurrent.futures as cf
import functools
import io
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from walker_analysis import basin, distributed
from walker_analysis.cli import main as walker_main

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class Cluster:
    address: str
    workers: list[subprocess.Popen[bytes]]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    log = tmp_path_factory.mktemp("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs: list[subprocess.Popen[bytes]] = []

    def start(args: list[str], name: str) -> subprocess.Popen[bytes]:
        with open(log / f"{name}.log", "wb") as out:
            p = subprocess.Popen([str(BIN / "dask"), *args], stdout=out, stderr=subprocess.STDOUT, env=env)
        procs.append(p)
        return p

    start(["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], "scheduler")
    workers = [
        start(
            [
                "worker",
                address,
                "--host",
                "127.0.0.1",
                "--nthreads",
                "1",
                "--no-nanny",
                "--no-dashboard",
                "--name",
                f"w{i}",
            ],
            f"worker{i}",
        )
        for i in range(2)
    ]
    try:
        client = distributed.connect(address, timeout=60.0)
        try:
            client.wait_for_workers(2, timeout=120)
        finally:
            client.close()
        yield Cluster(address, workers)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


@dataclass
class Ran:
    """What the cluster's scheduler saw while a ``_on_the_cluster`` block ran: the tasks that
    finished (key, worker address), in order, and the workers by pid."""

    tasks: list[tuple[str, str]]
    workers: dict[int, str]


@contextmanager
def _on_the_cluster(cluster: Cluster) -> Iterator[tuple[Ran, Any]]:
    """The tasks the scheduler saw finish (its task stream) during the block, and a client of
    the block's own to ask the scheduler more."""
    from dask.utils import key_split
    from distributed import get_task_stream

    client = distributed.connect(cluster.address, timeout=60.0)
    try:
        workers = {pid: addr for addr, pid in client.run(os.getpid).items()}
        ran = Ran([], workers)
        with get_task_stream(client=client) as stream:
            yield ran, client
        for task in stream.data:
            assert task["status"] == "OK", task
            ran.tasks.append((str(task["key"]), str(task["worker"])))
            assert key_split(task["key"]) in ("safe_sweep_chunk", "run_chunk"), task["key"]
    finally:
        client.close()


def _count_chunks(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The number of chunks of each distributed.run_chunks call from now on."""
    counts: list[int] = []
    real: Callable[..., Any] = distributed.run_chunks

    def counting(fn: Any, chunks: Any, *args: Any, **kwargs: Any) -> Any:
        counts.append(len(chunks))
        return real(fn, chunks, *args, **kwargs)

    monkeypatch.setattr(distributed, "run_chunks", counting)
    return counts


def _walker(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = walker_main(list(argv))
    return code, out.getvalue(), err.getvalue()


MAP = ("sweep", "--param", "phi", "--values", "0.01:0.02:0.005", "--param2", "radius",
       "--values2", "0.3:0.5:0.2", "--no-progress")  # fmt: skip
BASIN = ("basin", "--x", "theta1:-0.36:-0.24:5", "--y", "dtheta2:0.3:1.4:4", "--steps", "15", "--no-progress")


def test_two_parameter_sweep_on_dask_equals_the_local_run(
    cluster: Cluster, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    code, _, err = _walker(*MAP, "--workers", "1", "--out", str(tmp_path / "local"))
    assert code == 0, err
    chunks = _count_chunks(monkeypatch)
    with _on_the_cluster(cluster) as (ran, _client):
        code, _, err = _walker(*MAP, "--scheduler", cluster.address, "--out", str(tmp_path / "dask"))
    assert code == 0, err
    # every chunk ran as a task on the cluster's workers, once
    assert len(chunks) == 1 and len(ran.tasks) == chunks[0] >= 2, (chunks, ran.tasks)
    assert len({key for key, _w in ran.tasks}) == chunks[0]
    assert {worker for _k, worker in ran.tasks} <= set(ran.workers.values())
    local = (tmp_path / "local" / "sweep_phi_radius.csv").read_text()
    assert (tmp_path / "dask" / "sweep_phi_radius.csv").read_text() == local
    rows = local.splitlines()
    assert len(rows) == 1 + 3 * 2 and rows[0].startswith("index,param,value,param2,value2")
    assert (tmp_path / "local" / "sweep_phi_radius.png").stat().st_size > 10_000


def test_basin_on_dask_equals_the_local_run(
    cluster: Cluster, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    code, _, err = _walker(*BASIN, "--workers", "1", "--out", str(tmp_path / "local"))
    assert code == 0, err
    chunks = _count_chunks(monkeypatch)
    with _on_the_cluster(cluster) as (ran, _client):
        code, _, err = _walker(*BASIN, "--scheduler", cluster.address, "--out", str(tmp_path / "dask"))
    assert code == 0, err
    # every chunk ran as a task on the cluster's workers, once
    assert len(chunks) == 1 and len(ran.tasks) == chunks[0] >= 1, (chunks, ran.tasks)
    assert len({key for key, _w in ran.tasks}) == chunks[0]
    assert {worker for _k, worker in ran.tasks} <= set(ran.workers.values())
    local = (tmp_path / "local" / "basin.csv").read_text()
    assert (tmp_path / "dask" / "basin.csv").read_text() == local
    assert len(local.splitlines()) == 1 + 20


# Two chunks (one per radius) of 1000 phi values, every one a gait with its robustness columns:
# some 0.1 s a value, minutes a chunk, so a worker still running a cancelled chunk would be busy
# for minutes; with the fix it stops within a value.
LONG_MAP = ("sweep", "--param", "phi", "--values", "0.005:0.01499:0.00001", "--param2", "radius",
            "--values2", "0.4:0.5:0.1", "--metrics", "robustness")  # fmt: skip


def _run_keys(client: Any) -> dict[str, list[str]]:
    """The keys of every task each live worker holds (executing, cancelled, waiting, ...)."""
    held: dict[str, list[str]] = client.run(lambda dask_worker: [str(k) for k in dask_worker.state.tasks])
    return held


def _until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    import time

    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, f"{what} did not happen within {timeout:g} s"
        time.sleep(0.1)


def test_ctrl_c_on_dask_cancels_the_run_and_leaves_the_cluster_usable(
    cluster: Cluster, tmp_path: Path
) -> None:
    from distributed import Client

    out = tmp_path / "interrupted"
    client = Client(cluster.address, timeout=60, set_as_default=False)
    try:
        workers = list(client.scheduler_info()["workers"])
        proc = subprocess.Popen(
            [sys.executable, "-m", "walker_analysis.cli", *LONG_MAP, "--scheduler", cluster.address,
             "--out", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        )  # fmt: skip
        try:
            # mid-run: every worker is running one of the run's chunks
            _until(
                lambda: all(client.processing().get(w) for w in workers) or proc.poll() is not None,
                120,
                "every worker processing a chunk",
            )
            assert proc.poll() is None, proc.communicate()
            proc.send_signal(signal.SIGINT)
            stdout, stderr = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
        err = stderr.decode()
        assert proc.returncode == 130, err[-1000:]
        assert stdout == b"" and "Traceback" not in err
        assert (
            err.strip().split("\n")[-1] == "walker sweep: interrupted: 0 of 2000 points done, nothing written"
        )
        assert not out.exists() or list(out.iterdir()) == []
        # the cancelled chunks leave the workers within a value or so (each held minutes of work),
        # and the scheduler forgets them
        _until(lambda: not any(_run_keys(client).values()), 30, "the workers dropping the cancelled chunks")
        _until(
            lambda: not client.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.tasks)),
            30,
            "the scheduler forgetting the run",
        )
    finally:
        client.close()
    # the same cluster runs the next sweep, and only its chunks
    with _on_the_cluster(cluster) as (ran, _client):
        code, _, err = _walker(*MAP, "--scheduler", cluster.address, "--out", str(tmp_path / "next"))
    assert code == 0, err
    assert len(ran.tasks) == 2 and all(key.startswith("safe_sweep_chunk") for key, _w in ran.tasks), ran.tasks
    assert (tmp_path / "next" / "sweep_phi_radius.csv").exists()


def _basin_job() -> tuple[basin.BasinJob, list[list[basin.Cell]]]:
    # 160 cells that never count as converged (tol 1e-12), 60 heel strikes each unless they fall:
    # 16 chunks of 10 cells, long enough that a worker is killed while chunks are in flight.
    import argparse

    from walker_analysis.model_args import add_model_arguments

    p = argparse.ArgumentParser()
    add_model_arguments(p)
    args = p.parse_args([])
    fp = (-0.3001310130093143, 1.1185826004828414, 0.8408012079056443)
    cells = basin.grid(basin.Axis("theta1", -0.34, -0.26, 16), basin.Axis("dtheta2", 0.7, 1.0, 10), fp)
    job = basin.BasinJob(basin._model_dict(args), fp, 60, 1e-12)
    return job, basin.split(cells, 1, chunk_size=10)


def test_a_worker_killed_mid_run_loses_no_cell(cluster: Cluster) -> None:
    job, chunks = _basin_job()
    fn = functools.partial(basin.run_chunk, job)
    local = distributed.run_chunks(fn, chunks, None)
    victim = cluster.workers[1]
    done: list[int] = []
    in_flight: list[str] = []  # the chunks (task keys) the victim had when it was killed

    with _on_the_cluster(cluster) as (ran, client):
        killed = ran.workers[victim.pid]
        (survivor,) = set(ran.workers.values()) - {killed}

        def kill_after_first(i: int, _r: object) -> None:
            done.append(i)
            if len(done) == 1:
                victim.send_signal(signal.SIGSTOP)  # frozen, it finishes nothing more: then ask
                in_flight.extend(client.processing(workers=[killed]).get(killed, ()))
                victim.send_signal(signal.SIGKILL)

        with distributed.open_executor(scheduler=cluster.address) as ex:
            remote = distributed.run_chunks(fn, chunks, ex, kill_after_first)
    assert victim.wait(timeout=10) == -signal.SIGKILL
    assert remote == local  # every cell, in order, the same outcome
    assert sorted(done) == list(range(len(chunks)))
    # Every chunk ran on the cluster, and the victim was killed with chunks in flight, which
    # the survivor ran again (all but any that finished just as the victim was frozen).
    assert len({key for key, _w in ran.tasks}) == len(chunks)
    assert {worker for _k, worker in ran.tasks} <= {killed, survivor}
    assert in_flight, "the victim had no chunk in flight when killed: the test proves nothing"
    rerun = {key for key in in_flight if (key, survivor) in ran.tasks}
    finished_on_victim = {key for key in in_flight if (key, killed) in ran.tasks}
    assert rerun and rerun == set(in_flight) - finished_on_victim, (in_flight, ran.tasks)


def _die_once(marker: str, chunk: list[int]) -> int:
    """A chunk function whose first call on chunk [3] kills its worker process."""
    if chunk == [3] and not os.path.exists(marker):
        Path(marker).write_text("died")
        os._exit(1)
    return sum(chunk)


def test_a_dead_local_worker_is_replaced_and_its_chunk_rerun(tmp_path: Path) -> None:
    chunks = [[1], [2], [3], [4], [5]]
    fn = functools.partial(_die_once, str(tmp_path / "marker"))
    with cf.ProcessPoolExecutor(2) as pool:
        out = distributed.run_chunks(fn, chunks, pool, make_executor=lambda: cf.ProcessPoolExecutor(2))
    assert out == [1, 2, 3, 4, 5]
    assert (tmp_path / "marker").exists()


def test_unreachable_scheduler_is_one_error_line(tmp_path: Path) -> None:
    port = _free_port()  # nobody listens there
    code, out, err = _walker(*MAP, "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path))
    assert code == 1 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "no Dask scheduler answered" in lines[0] and str(port) in lines[0], err
    assert "within 5 s" in lines[0]  # not a hang: the CLI gave up after its connect timeout, 5 s
    assert not (tmp_path / "sweep_phi_radius.csv").exists()


@pytest.mark.parametrize("command", [MAP, BASIN])
@pytest.mark.parametrize(
    "address", ["localhost:8786", "tcp://host", "tcp://h:99999", "http://h:1", "tcp://h:1\n"]
)
def test_malformed_scheduler_address_is_a_usage_error(
    command: tuple[str, ...], address: str, tmp_path: Path
) -> None:
    code, _, err = _walker(*command, "--scheduler", address, "--out", str(tmp_path))
    assert code == 2
    assert f"--scheduler {address!r}: expected tcp://HOST:PORT" in err


def test_sweep_two_parameter_flags_bad_input(tmp_path: Path) -> None:
    base = ("sweep", "--param", "phi", "--values", "0.01:0.02:0.005", "--out", str(tmp_path))
    cases = [
        ((*base, "--values2", "0.3:0.5:0.1"), "--values2 needs --param2"),
        ((*base, "--param2", "radius"), "--param2 radius needs --values2"),
        ((*base, "--param2", "phi", "--values2", "0.3:0.5:0.1"), "expected a parameter other than"),
        (
            (*base, "--param2", "radius", "--values2", "0.3:0.5:0"),
            "--values2 '0.3:0.5:0': STEP must not be 0",
        ),
        ((*base, "--param2", "mu", "--values2", "2:3:1"), "--param mu needs --controller ctr"),
        ((*base, "--param2", "radius", "--values2", "0.01:0.9:0.0001"), "at most 1000"),
    ]
    for argv, needle in cases:
        code, _, err = _walker(*argv)
        assert code == 2 and needle in err, (argv, err)
    assert not any(tmp_path.iterdir())


def _raise_from(filename: str, exc: BaseException) -> BaseException:
    """``exc`` raised by code whose file is ``filename`` (as a traceback records it)."""
    code = compile("raise exc", filename, "exec")
    try:
        exec(code, {"exc": exc})
    except BaseException as raised:
        return raised
    raise AssertionError("not raised")


def test_a_failure_of_dasks_executor_adapter_counts_as_a_lost_chunk() -> None:
    # distributed's cfexecutor once failed itself on a killed worker's future (ValueError: too many
    # values to unpack): the chunk is run again. The same error from a task's own code is not.
    adapter = _raise_from("/venv/site-packages/distributed/cfexecutor.py", ValueError("too many values"))
    own = _raise_from("/repo/walker_analysis/basin.py", ValueError("too many values"))
    assert distributed._lost_worker(adapter)
    assert not distributed._lost_worker(own)
    assert not distributed._lost_worker(ValueError("never raised"))


def test_a_lost_chunk_is_run_again_in_order() -> None:
    calls: list[int] = []

    class Flaky(cf.Executor):
        def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
            fut: cf.Future[Any] = cf.Future()
            calls.append(args[0])
            if args[0] == 2 and calls.count(2) == 1:  # the first run of chunk 2 loses its worker
                fut.set_exception(_raise_from("/x/distributed/cfexecutor.py", ValueError("unpack")))
            else:
                fut.set_result(fn(*args))
            return fut

    assert distributed.run_chunks(lambda c: c * 10, [0, 1, 2, 3], Flaky()) == [0, 10, 20, 30]
    assert calls.count(2) == 2


def test_a_cancelled_dask_chunk_stops_between_its_cells(monkeypatch: pytest.MonkeyPatch) -> None:
    # what a chunk does on a worker once its future is cancelled (the worker's task state says
    # so): basin and sweep chunks raise between cells instead of running on; a live task walks
    # its basin cells in sub-batches with the same results as one batch
    from walker_analysis import sweep
    from walker_analysis.cli import build_parser

    job, chunks = _basin_job()
    cells = [c for chunk in chunks for c in chunk]  # 160 cells: 10 sub-batches on Dask
    whole = basin.run_chunk(job, cells)
    args = build_parser("sweep").parse_args(
        ["sweep", "--param", "phi", "--values", "0.01:0.02:0.01", "--out", "x"]
    )
    monkeypatch.setattr(distributed, "_dask_task_state", lambda: "executing")
    assert distributed.in_dask_task()
    assert basin.run_chunk(job, cells) == whole
    monkeypatch.setattr(distributed, "_dask_task_state", lambda: "cancelled")
    with pytest.raises(distributed.ChunkCancelledError):
        basin.run_chunk(job, cells)
    with pytest.raises(distributed.ChunkCancelledError):  # not "worker failed" rows
        sweep.safe_sweep_chunk(args, [(0, 0.01, None)])
    monkeypatch.setattr(distributed, "_dask_task_state", lambda: None)  # not on Dask: a no-op
    distributed.stop_if_cancelled()
    assert not distributed.in_dask_task()
