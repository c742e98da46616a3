"""Many independent jobs at once: in this process, on a local Dask cluster, or on an existing one.

A *job* is a call ``fn(index, item)`` of a picklable function (a module-level function, or a
:func:`functools.partial` of one) that returns a picklable value. :func:`run_jobs` runs a list of
them and returns one :class:`JobResult` per job, in the order of the jobs, whatever the order in
which they finished:

* ``workers=1`` (and no scheduler): one after another in this process, without Dask;
* ``workers=N`` (default: the number of cores): a local ``dask.distributed`` cluster of N worker
  processes with one thread each, started for the call and closed after it;
* ``scheduler="tcp://HOST:PORT"`` (or the ``DASK_SCHEDULER_ADDRESS`` environment variable): the
  workers of an existing cluster; ``workers`` is then ignored.

Random numbers: a job that draws noise takes its generator from :func:`job_rng` (the root seed and
its own index, NumPy ``SeedSequence`` spawning), never from a shared stream, so that its result does
not depend on which worker ran it or when: the results are bit-identical for any number of
workers. Work that is expensive to set up and the same for every job (a scene, its compiled
kernels, a rendered image) goes through :func:`once`, a per-process memo: each worker builds it for
its first job and reuses it for the others.

A job that raises is recorded (:attr:`JobResult.error`, the exception's one-line text) and the run
goes on; so is a job that runs longer than ``job_timeout`` seconds (``status == "timeout"``: in
Dask mode its worker is restarted, which stops it; in-process an alarm interrupts it at the next
Python instruction). A worker that dies (killed, out of memory) has its jobs re-run elsewhere by
Dask (up to ``retries`` times per job); a job whose workers keep dying is recorded as an error.
Inside a job, BLAS and OpenMP use one thread (:func:`lp.threads.blas_threads`): the parallelism is
across jobs.
"""
from __future__ import annotations

import os
import signal
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from lp.errors import InputError
from lp.progress import progress as progress_bar
from lp.threads import blas_threads

__all__ = ["JobResult", "JobTimeout", "run_jobs", "job_rng", "job_seed", "once", "scheduler_address",
           "summary_counts", "default_workers"]

#: environment variable naming an existing Dask scheduler (Dask's own name for it)
SCHEDULER_VARIABLE = "DASK_SCHEDULER_ADDRESS"


@dataclass
class JobResult:
    """The outcome of one job.

    ``status`` is ``"ok"`` (``value`` holds the job's return value), ``"error"`` (the job raised, or
    its workers kept dying: ``error`` says which, in one line) or ``"timeout"`` (it ran longer than
    the run's ``job_timeout``). ``seconds`` is the job's own run time where known (``nan`` when its
    worker died), ``worker`` the address of the worker that ran it (``"local"`` in-process).
    """

    index: int
    status: str
    value: Any = None
    error: str | None = None
    seconds: float = float("nan")
    worker: str = "local"

    @property
    def ok(self) -> bool:
        """True when the job returned a value."""
        return self.status == "ok"


class JobTimeout(Exception):
    """Raised inside an in-process job when it exceeds the run's ``job_timeout``."""


def job_seed(root: int, index: int):
    """The ``numpy.random.SeedSequence`` of job ``index`` of a run seeded with ``root``: the
    ``index``-th child of ``SeedSequence(root)`` (the same as ``SeedSequence(root).spawn(n)[index]``
    for any n > index), so it depends on nothing but the two numbers."""
    import numpy as np

    if int(index) < 0:
        raise ValueError("a job index is >= 0")
    return np.random.SeedSequence(int(root), spawn_key=(int(index),))


def job_rng(root: int, index: int):
    """A ``numpy.random.Generator`` (PCG64) seeded by :func:`job_seed`."""
    import numpy as np

    return np.random.default_rng(job_seed(root, index))


_ONCE: dict = {}
_ONCE_LOCK = threading.Lock()


def once(key, factory: Callable[[], Any]):
    """``factory()`` the first time ``key`` (hashable) is asked for in this process, the same object
    afterwards. Used inside jobs for set-up that every job of a run shares (each Dask worker process
    builds it once). The key must name everything the object depends on (e.g. a file's path and its
    modification time). Not for objects a job changes."""
    with _ONCE_LOCK:
        if key in _ONCE:
            return _ONCE[key]
    value = factory()
    with _ONCE_LOCK:
        return _ONCE.setdefault(key, value)


def default_workers() -> int:
    """The local cluster's default number of workers: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def scheduler_address(scheduler: str | None = None) -> str | None:
    """The scheduler to use: ``scheduler`` if given, else ``$DASK_SCHEDULER_ADDRESS`` if set and not
    empty, else None (a local cluster or in-process). Raises :class:`lp.errors.InputError` for an
    address that is not ``tcp://HOST:PORT``, ``tls://HOST:PORT`` or ``inproc://...``."""
    source = "--scheduler"
    if not scheduler:
        scheduler, source = os.environ.get(SCHEDULER_VARIABLE, "").strip() or None, SCHEDULER_VARIABLE
    if scheduler is None:
        return None
    scheme, sep, rest = scheduler.partition("://")
    if not sep or scheme not in ("tcp", "tls", "inproc") or not rest:
        raise InputError(None, source, f"{scheduler!r} is not a scheduler address (tcp://HOST:PORT)")
    if scheme in ("tcp", "tls"):
        host, colon, port = rest.rpartition(":")
        if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise InputError(None, source, f"{scheduler!r} has no valid port (tcp://HOST:PORT)")
    return scheduler


def summary_counts(results: Sequence[JobResult]) -> dict:
    """``{"jobs": n, "ok": ..., "error": ..., "timeout": ...}`` over ``results``."""
    out = {"jobs": len(results), "ok": 0, "error": 0, "timeout": 0}
    for r in results:
        out[r.status] = out.get(r.status, 0) + 1
    return out


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


_NONE = object()


def _call(fn, index, item, shared=_NONE):
    """Run one job on a worker: (status, value, error, seconds, worker)."""
    worker = "local"
    try:
        from distributed import get_worker

        worker = get_worker().address
    except (ImportError, ValueError):
        pass
    t0 = time.perf_counter()
    try:
        with blas_threads(1):
            value = fn(index, item) if shared is _NONE else fn(index, item, shared)
    except Exception as exc:  # a failed job is a result of the run, not its end
        return "error", None, _one_line(exc), time.perf_counter() - t0, worker
    return "ok", value, None, time.perf_counter() - t0, worker


def _alarm(signum, frame):
    raise JobTimeout("the job ran longer than its time limit")


def _run_here(fn, items, job_timeout, bar, shared=_NONE) -> list:
    use_alarm = job_timeout is not None and threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGALRM, _alarm) if use_alarm else None
    results = []
    try:
        for i, item in enumerate(items):
            t0 = time.perf_counter()
            try:
                if use_alarm:
                    signal.setitimer(signal.ITIMER_REAL, float(job_timeout))
                status, value, error, seconds, worker = _call(fn, i, item, shared)
            except JobTimeout:
                status, value, error, seconds, worker = ("timeout", None, f"longer than {job_timeout:g} s",
                                                         time.perf_counter() - t0, "local")
            finally:
                if use_alarm:
                    signal.setitimer(signal.ITIMER_REAL, 0)
            if status == "error" and error.startswith("JobTimeout"):
                status, error = "timeout", f"longer than {job_timeout:g} s"
            results.append(JobResult(i, status, value, error, seconds, worker))
            bar.update(1)
    finally:
        if use_alarm:
            signal.signal(signal.SIGALRM, old)
    return results


def _call_batch(fn, start, items, shared=_NONE) -> list:
    """Run jobs ``start``, ``start + 1``, ... of one task on a worker: a list of :func:`_call` tuples."""
    return [_call(fn, start + k, item, shared) for k, item in enumerate(items)]


def _run_dask(fn, items, client, job_timeout, bar, batch_size: int, shared=_NONE) -> list:
    token = uuid.uuid4().hex[:12]
    starts = list(range(0, len(items), batch_size))
    extra = () if shared is _NONE else (client.scatter(shared, broadcast=True, hash=False),)
    futures = [client.submit(_call_batch, fn, a, items[a:a + batch_size], *extra, key=f"lp-job-{token}-{a}",
                             pure=False) for a in starts]
    index = {f.key: t for t, f in enumerate(futures)}
    spans = [(a, min(a + batch_size, len(items))) for a in starts]
    results: list = [None] * len(items)
    started: dict = {}
    pending = dict(enumerate(futures))
    next_check = time.monotonic()
    while pending:
        done = [t for t, f in pending.items() if f.done()]
        for t in done:
            f = pending.pop(t)
            a, b = spans[t]
            if f.status == "finished":
                for k, (status, value, error, seconds, worker) in enumerate(f.result()):
                    results[a + k] = JobResult(a + k, status, value, error, seconds, worker)
            else:
                try:
                    f.result()
                    error = "the job ended without a result"
                except Exception as exc:  # its workers kept dying (KilledWorker), or it was cancelled
                    error = _one_line(exc)
                for i in range(a, b):
                    results[i] = JobResult(i, "error", None, error)
            bar.update(b - a)
        if not done and pending:
            if job_timeout is not None and time.monotonic() >= next_check:
                _check_timeouts(client, index, spans, started, job_timeout, results, pending, bar)
                next_check = time.monotonic() + 0.25
            time.sleep(0.02)
    return results


def _executing(dask_worker) -> list:
    """The keys of the tasks a Dask worker is executing now (run on the worker by ``Client.run``)."""
    return [ts.key for ts in dask_worker.state.executing]


def _check_timeouts(client, index, spans, started, job_timeout, results, pending, bar) -> None:
    """Record as timed out the tasks that have been executing longer than ``job_timeout`` per job,
    cancel them and restart their workers (the only way to stop a running task). A task's clock
    starts when a worker is seen executing it (every worker is asked about four times a second)."""
    now = time.monotonic()
    try:
        executing = client.run(_executing, on_error="return")
    except Exception:  # a worker restarting while asked: try again at the next poll
        return
    running = {k: addr for addr, keys in executing.items() if isinstance(keys, list) for k in keys if k in index}
    for k in list(started):
        if k not in running:
            del started[k]
    restart = set()
    for k, addr in running.items():
        t0 = started.setdefault(k, now)
        t = index[k]
        a, b = spans[t]
        if now - t0 > job_timeout * (b - a) and t in pending:
            f = pending.pop(t)
            for i in range(a, b):
                results[i] = JobResult(i, "timeout", None, f"longer than {job_timeout:g} s", now - t0, addr)
            bar.update(b - a)
            f.cancel()
            restart.add(addr)
            del started[k]
    if restart:
        client.restart_workers(sorted(restart), timeout=60, raise_for_error=False)


def run_jobs(fn: Callable[[int, Any], Any], items: Sequence, *, workers: int | None = None,
             scheduler: str | None = None, job_timeout: float | None = None, retries: int = 2,
             progress: bool = True, desc: str = "jobs", batch_size: int = 1, shared=None) -> list:
    """Run ``fn(index, items[index])`` for every item and return the :class:`JobResult` list in
    item order.

    ``workers``: 1 runs in this process without Dask; N > 1 starts a local cluster of N processes
    (one thread each); None takes :func:`default_workers`, capped at the number of jobs. ``scheduler``
    (or ``$DASK_SCHEDULER_ADDRESS``) connects to an existing cluster instead. ``job_timeout``: seconds
    after which a job is recorded as timed out (None: no limit). ``retries``: how many times Dask
    re-runs a job whose worker died before recording it as an error. ``progress`` shows one bar over
    all jobs on a terminal (:func:`lp.progress.progress`). ``batch_size``: jobs per Dask task (many short
    jobs pay the scheduler's per-task cost once per batch; a timed-out or lost task takes its whole
    batch with it, and its time limit is ``job_timeout`` times the batch's size). ``shared``: a
    zero-argument callable whose result every job also receives, ``fn(index, item, value)``: it is
    called once, in this process (while a local cluster starts, in parallel with it), and the value
    is sent once to every worker (Dask's broadcast scatter): set-up that is the same for all jobs and
    cheaper to ship than to redo (it must pickle).

    Raises :class:`lp.errors.InputError` for a bad ``workers``, ``job_timeout`` or scheduler address,
    and when the scheduler cannot be reached (one line naming it); a job's own exception never
    propagates.
    """
    items = list(items)
    address = scheduler_address(scheduler)
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise InputError(None, "--workers", f"{workers!r} is not a positive whole number")
    if job_timeout is not None and not (float(job_timeout) > 0):
        raise InputError(None, "--job-timeout", f"{job_timeout!r} is not a positive number of seconds")
    n = len(items)
    if address is None:
        workers = min(default_workers() if workers is None else int(workers), max(n, 1))
    bar = progress_bar(total=n, desc=desc, unit="job", enabled=progress)
    with bar:
        if address is None and workers == 1:
            return _run_here(fn, items, job_timeout, bar, _NONE if shared is None else shared())
        if n == 0:
            return []
        starting = _client(address, workers, retries)
        value = _NONE
        if shared is not None:  # the shared set-up here while the cluster starts in a thread
            box: dict = {}
            t = threading.Thread(target=lambda: box.update(_enter(starting)), daemon=True)
            t.start()
            try:
                value = shared()
            except BaseException:
                t.join()
                starting.close()
                raise
            t.join()
            if "error" in box:
                starting.close()
                raise box["error"]
        with starting as client:
            return _run_dask(fn, items, client, job_timeout, bar, max(1, int(batch_size)), value)


def _enter(starting) -> dict:
    """Start the client of ``starting`` (a :class:`_client`); ``{"error": exc}`` when that raised."""
    try:
        starting.start()
        return {}
    except BaseException as exc:  # re-raised in the caller's thread
        return {"error": exc}


class _client:
    """A context manager giving a ``distributed.Client``: to ``address``, or to a local cluster of
    ``workers`` processes started for it (closed on exit)."""

    def __init__(self, address, workers, retries):
        self.address, self.workers, self.retries = address, workers, retries
        self.cluster = self.client = self.config = self.environ = None

    def __enter__(self):
        if self.client is None:
            self.start()
        return self.client

    def start(self):
        """Start the cluster (if local) and connect; raises InputError for an unreachable scheduler."""
        import logging

        import dask
        from distributed import Client, LocalCluster

        # distributed sets OMP_NUM_THREADS and friends in this process's environment for the workers it
        # spawns; the caller's environment is put back on exit
        self.environ = dict(os.environ)
        self.config = dask.config.set({"distributed.scheduler.allowed-failures": int(self.retries)})
        self.config.__enter__()
        if self.address is None:
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(self.address, timeout=10)
            except OSError as exc:
                self.__exit__(None, None, None)
                raise InputError(None, "--scheduler", f"cannot reach {self.address}: {_one_line(exc)}") from None

    def close(self) -> None:
        """Close what :meth:`start` opened (nothing when it did not get that far)."""
        if self.config is not None:
            self.__exit__(None, None, None)

    def __exit__(self, *exc):
        try:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        finally:
            if self.config is not None:
                self.config.__exit__(None, None, None)
                self.config = None
            if self.environ is not None:
                for k in [k for k in os.environ if k not in self.environ]:
                    del os.environ[k]
                for k, v in self.environ.items():
                    if os.environ.get(k) != v:
                        os.environ[k] = v
        return False
