"""Where independent tasks run: in this process, on a Dask ``LocalCluster``, or on an existing
Dask scheduler (``dask.distributed``).

A task is one call ``function(*args)`` of a module-level function (whole scenario runs for the
sweeps, one draw for the spacecraft Monte Carlo). ``run_tasks`` hands each result to
``on_result(key, value)`` in the driver process as soon as it arrives, so that a caller can write
it to disk at once; results come in completion order, never in submission order.

Failures are of two kinds and are kept apart:

- the function raised: ``on_error(key, exception)`` is called (default: the exception propagates
  and the remaining tasks are cancelled). Dask does not retry these: a deterministic error would
  only repeat.
- the infrastructure lost the task (a worker process died with it, the connection dropped):
  Dask's scheduler re-runs it on another worker, up to ``distributed.scheduler.allowed-failures``
  times (3 by default); a task lost more often than that is reported in ``TaskRun.lost`` and
  never handed to ``on_error``, so that a caller's resume runs it again.

No task state lives in this module: each call makes its own client (and cluster) and closes it.
"""

from __future__ import annotations

import logging
import math
import os
import re
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field

from .errors import InvalidInputError

_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://[^\s/]+$")

CONNECT_TIMEOUT_S = 10.0
"""How long ``scheduler=ADDRESS`` waits for the scheduler before the address is refused."""


@dataclass(frozen=True)
class Placement:
    """``workers`` processes on a LocalCluster of this machine (1: this process, no Dask), or an
    existing scheduler at ``scheduler`` (``tcp://HOST:PORT``), which then decides the workers."""

    workers: int = 1
    scheduler: str | None = None
    timeout_s: float = CONNECT_TIMEOUT_S

    def __post_init__(self):
        timeout = self.timeout_s
        if isinstance(timeout, bool) or not isinstance(timeout, int | float) or not (
                math.isfinite(timeout) and timeout > 0):
            raise InvalidInputError(f"the connect timeout must be a positive number of "
                                    f"seconds, got {timeout!r}")
        if self.scheduler is not None:
            if not isinstance(self.scheduler, str) or not _ADDRESS.match(self.scheduler):
                raise InvalidInputError(
                    f"scheduler {self.scheduler!r}: expected an address like tcp://HOST:PORT")
            return
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or (
                self.workers < 1):
            raise InvalidInputError(
                f"workers must be a positive integer (1 runs in this process), got "
                f"{self.workers!r}")

    @property
    def in_process(self) -> bool:
        return self.scheduler is None and self.workers == 1

    def describe(self) -> str:
        if self.scheduler is not None:
            return f"the Dask scheduler at {self.scheduler}"
        if self.in_process:
            return "this process"
        return f"a local Dask cluster of {self.workers} worker processes"


def default_workers() -> int:
    """The cores this process may use (``os.sched_getaffinity`` where it exists)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


class TasksLostError(RuntimeError):
    """Tasks that Dask gave up on because the workers running them died too often."""


@dataclass
class TaskRun:
    """What happened to the tasks of one ``run_tasks`` call."""

    done: int = 0
    failed: int = 0
    lost: list = field(default_factory=list)
    wall_time_s: float = 0.0

    def require_complete(self, what: str) -> None:
        """TasksLostError naming the lost tasks, for callers that need every result."""
        if self.lost:
            raise TasksLostError(
                f"{what}: {len(self.lost)} task(s) ({', '.join(map(str, self.lost[:5]))}) lost "
                "with their workers more often than Dask retries; run again, or with "
                "--workers 1")


class _Meter:
    """Progress: tasks done, running and failed, and the time left (tqdm on a TTY, else silent)."""

    def __init__(self, total: int, description: str, enabled: bool):
        from .progress import progress_meter

        self._bar = progress_meter(total, description, enabled, unit="task")
        self._failed = 0
        self._running = 0

    def finished(self, failed: bool, running: int) -> None:
        self._failed += int(failed)
        self._running = running
        self._show()
        self._bar.update(1)

    def started(self, running: int) -> None:
        self._running = running
        self._show()

    def _show(self) -> None:
        set_postfix = getattr(self._bar, "set_postfix_str", None)
        if set_postfix is not None:
            set_postfix(f"running {self._running}, failed {self._failed}", refresh=False)

    def close(self) -> None:
        self._bar.close()


def connect(placement: Placement, *, n_tasks: int | None = None):
    """A ``distributed.Client`` for ``placement`` (not for in-process runs), and the cluster it
    owns (None for an existing scheduler). An unreachable scheduler is refused within
    ``placement.timeout_s`` with an error naming the address; so is one whose workers cannot import
    this package, or import another version of it."""
    from distributed import Client, LocalCluster

    if placement.scheduler is None:
        workers = placement.workers if n_tasks is None else max(1, min(placement.workers,
                                                                     n_tasks))
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=":0",
                               silence_logs=logging.ERROR)
        return Client(cluster), cluster
    try:
        client = Client(placement.scheduler, timeout=f"{placement.timeout_s}s")
    except Exception as exc:  # refused, timed out, or an address Dask cannot parse
        raise InvalidInputError(
            f"scheduler {placement.scheduler}: unreachable within {placement.timeout_s:g} s "
            f"({type(exc).__name__}: {exc})") from exc
    _check_workers(client, placement.scheduler)
    return client, None


def _package_version() -> str:
    from . import __version__

    return __version__


def _check_workers(client, address: str) -> None:
    from . import __version__

    try:
        found = client.run(_package_version)
    except Exception as exc:  # a worker without the package fails to unpickle the function
        client.close()
        raise InvalidInputError(
            f"scheduler {address}: its workers cannot run unfalsified_opt ({exc}); install "
            "the same version of the package on every worker") from exc
    if not found:
        client.close()
        raise InvalidInputError(f"scheduler {address}: no workers are connected")
    other = sorted({v for v in found.values() if v != __version__})
    if other:
        client.close()
        raise InvalidInputError(
            f"scheduler {address}: workers run unfalsified_opt {', '.join(other)}, this process "
            f"{__version__}; the results would not be comparable")


def run_tasks(function: Callable, tasks: Sequence[tuple[Hashable, tuple]], *,
              placement: Placement = Placement(),
              on_result: Callable[[Hashable, object], None],
              on_error: Callable[[Hashable, BaseException], None] | None = None,
              progress: bool = False, description: str = "tasks", client=None) -> TaskRun:
    """Run ``function(*args)`` for every ``(key, args)`` of ``tasks`` where ``placement`` says;
    call ``on_result(key, value)`` (or ``on_error(key, exc)``) in this process as each finishes.

    ``client``: an already connected ``distributed.Client`` to use instead of ``placement`` (the
    caller then owns it). Ctrl-C cancels what has not finished, closes the cluster and re-raises
    ``KeyboardInterrupt``; everything handed to ``on_result`` before stays handed."""
    started = time.perf_counter()
    record = TaskRun()
    meter = _Meter(len(tasks), description, progress)
    try:
        if client is None and placement.in_process:
            _run_here(function, tasks, on_result, on_error, record, meter)
        elif tasks:
            owned = None
            if client is None:
                client, owned = connect(placement, n_tasks=len(tasks))
                owned = (client, owned)
            try:
                _run_on(client, function, tasks, on_result, on_error, record, meter)
            finally:
                if owned is not None:
                    _close(*owned)
    finally:
        meter.close()
        record.wall_time_s = time.perf_counter() - started
    return record


def _run_here(function, tasks, on_result, on_error, record: TaskRun, meter: _Meter) -> None:
    for key, args in tasks:
        meter.started(1)
        try:
            value = function(*args)
        except Exception as exc:
            if on_error is None:
                raise
            on_error(key, exc)
            record.failed += 1
            meter.finished(True, 0)
            continue
        on_result(key, value)
        record.done += 1
        meter.finished(False, 0)


def _run_on(client, function, tasks, on_result, on_error, record: TaskRun, meter: _Meter):
    from distributed import as_completed
    from distributed.client import FutureCancelledError

    futures = {}
    for key, args in tasks:
        future = client.submit(function, *args, pure=False, retries=0)
        futures[future] = key
    workers = max(1, _n_threads(client))
    pending = len(futures)
    meter.started(min(workers, pending))
    completed = as_completed(list(futures))
    try:
        for future in completed:
            key = futures.pop(future)
            pending -= 1
            running = min(workers, pending)
            if future.status == "finished":
                on_result(key, future.result())
                record.done += 1
                meter.finished(False, running)
            elif _lost(future):
                record.lost.append(key)
                meter.finished(True, running)
            else:
                try:
                    exc = future.exception()
                except FutureCancelledError as cancelled:
                    exc = cancelled
                if on_error is None:
                    raise exc
                on_error(key, exc)
                record.failed += 1
                meter.finished(True, running)
            future.release()
    except BaseException:
        client.cancel(list(futures))
        raise


def _lost(future) -> bool:
    """True when Dask gave the (finished, erred) task up because workers died running it
    (KilledWorker), not because the function raised."""
    from distributed.scheduler import KilledWorker

    if future.status != "error":
        return False
    try:
        exc = future.exception()
    except Exception:
        return False
    return isinstance(exc, KilledWorker)


def _n_threads(client) -> int:
    try:
        return int(sum(client.nthreads().values()))
    except Exception:  # a scheduler that does not answer is found by the tasks themselves
        return 1


def _close(client, cluster) -> None:
    client.close()
    if cluster is not None:
        cluster.close()


def overhead_per_task(placement: Placement, n_tasks: int = 200) -> dict:
    """Median time per trivial task (``math.fsum`` of three numbers) through ``run_tasks`` on
    ``placement``, cluster start excluded, and the start-up time itself, in seconds."""
    started = time.perf_counter()
    client, cluster = (None, None) if placement.in_process else connect(placement)
    startup = time.perf_counter() - started
    try:
        tasks = [(i, ((1.0, float(i), 2.0),)) for i in range(n_tasks)]
        sink = {}
        rounds = []
        for _ in range(3):
            t0 = time.perf_counter()
            run_tasks(math.fsum, tasks, placement=placement, client=client,
                      on_result=sink.__setitem__)
            rounds.append((time.perf_counter() - t0) / n_tasks)
    finally:
        if client is not None:
            _close(client, cluster)
    return {"per_task_s": sorted(rounds)[1], "startup_s": startup, "tasks": n_tasks}
