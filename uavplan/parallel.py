"""Work side by side on the machine's cores: how many workers, a map over forked processes, one call in a
forked process while this one goes on, and a pool of independent calls on this machine or a Dask cluster.

``UAVPLAN_WORKERS`` (a whole number; 1 = everything one after the other) caps them; by default
every CPU.  Two kinds of work inside one plan use them: the planner's SCA runs from several starts (threads —
Clarabel releases the GIL while it solves) and the envelope's probe flights (pure Python, so
forked processes).  Either gives the same numbers as one after the other, to the bit.  The pipeline
draws ``plan.png`` in a forked process while the export and the check run (:func:`fork_call`).

Many plans at once — a sweep's points, a campaign's sorties, the paper's figures — go through one
:class:`TaskPool`: a local process pool, or the workers of a Dask cluster (:func:`dask_client`).  Each task runs
with one worker of its own (:func:`one_worker`: its plan makes no threads or forks beside the pool's), set for the
task and restored after it — never in the caller's environment.
"""

from __future__ import annotations

import contextlib
import contextvars
import multiprocessing
import os
import pickle
import signal
import threading
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterator, Sequence

from uavplan.errors import InputError, LinkError

__all__ = ["workers", "one_worker", "fork_map", "fork_call", "Pending", "TaskPool", "dask_client"]

_CAP: contextvars.ContextVar[int | None] = contextvars.ContextVar("uavplan_workers_cap", default=None)
"""A cap on :func:`workers` for the work running in this context (a pool's task): see :func:`one_worker`."""


@contextlib.contextmanager
def one_worker() -> Iterator[None]:
    """Inside: :func:`workers` answers 1 (the work inside makes no threads or forks of its own); restored after,
    whatever happened.  Scoped to the running thread's context: the caller's other threads are not touched."""
    token = _CAP.set(1)
    try:
        yield
    finally:
        _CAP.reset(token)


def workers() -> int:
    """How many pieces of work go at once: 1 inside :func:`one_worker`, else ``UAVPLAN_WORKERS`` if set, else the
    CPU count."""
    cap = _CAP.get()
    if cap is not None:
        return cap
    value = os.environ.get("UAVPLAN_WORKERS", "").strip()
    if value:
        try:
            return max(1, int(value))
        except ValueError:
            raise InputError(f"UAVPLAN_WORKERS = {value!r}: give a whole number of parallel workers, "
                             "e.g. UAVPLAN_WORKERS=1 for one at a time") from None
    return max(1, _cpus())


def _cpus() -> int:
    """The CPUs this process may run on (its affinity mask, e.g. a container's or taskset's share)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _idle_thread(t: threading.Thread) -> bool:
    """A thread known to hold nothing a forked child needs: tqdm's progress-bar monitor (it only sleeps)."""
    return t.daemon and type(t).__name__ == "TMonitor"


_TASK: tuple[Callable[..., Any], Sequence[Any]] | None = None


def _run(i: int) -> Any:
    assert _TASK is not None        # the forking parent set it
    fn, items = _TASK
    return fn(items[i])


def _may_fork(n: int) -> bool:
    """More than one worker wanted, a platform that forks, and no other thread alive in this process but a
    progress bar's monitor (forking beside a working thread — a MAVLink reader, a status printer — could copy
    a lock it holds, stdout's included)."""
    others = [t for t in threading.enumerate() if t is not threading.current_thread() and not _idle_thread(t)]
    return n > 1 and "fork" in multiprocessing.get_all_start_methods() and not others


def fork_map(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """``[fn(x) for x in items]``, in forked worker processes when that can help: more than one item, more
    than one worker, a platform that forks, and no other thread alive in this process but a progress bar's
    monitor (forking beside a working thread — a MAVLink reader, a status printer — could copy a lock it
    holds, stdout's included).  ``fn`` and ``items`` reach the workers by the fork itself (nothing is pickled
    but the results).  A pool that cannot start or loses a worker falls back to one after the other here."""
    global _TASK
    n = min(workers(), len(items))
    if not _may_fork(n):
        return [fn(x) for x in items]
    _TASK = (fn, items)
    try:
        with ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("fork")) as pool:
            return list(pool.map(_run, range(len(items))))
    except (OSError, BrokenProcessPool):       # no semaphores, no /dev/shm, a worker killed: do it here
        return [fn(x) for x in items]
    finally:
        _TASK = None


class Pending:
    """A call under way in a forked child (or already made here): :meth:`result` waits for it and returns what
    it returned, or raises what it raised."""

    def __init__(self, pid: int | None = None, read_fd: int | None = None, value: Any = None,
                 error: BaseException | None = None) -> None:
        self._pid, self._fd, self._value, self._error = pid, read_fd, value, error

    def result(self) -> Any:
        if self._pid is not None:
            pid, fd, data, status = self._pid, self._fd, b"", None
            assert fd is not None           # (a child's pipe, with its pid)
            self._pid = self._fd = None
            try:
                with os.fdopen(fd, "rb") as pipe:
                    data = pipe.read()
            finally:                      # reaped even when the wait is interrupted (Ctrl-C): no zombie
                _, status = os.waitpid(pid, 0)
            try:
                ok, payload = pickle.loads(data)
            except Exception:  # noqa: BLE001 — the child died before it could answer (a signal, out of memory)
                ok, payload = False, RuntimeError(f"the forked worker ended without an answer (wait status {status})")
            if ok:
                self._value = payload
            else:
                self._error = payload
        if self._error is not None:
            raise self._error
        return self._value

    def cancel(self) -> None:
        """Stop the child (if one is still at work) and reap it; what it would have answered is dropped."""
        if self._pid is not None:
            try:
                os.kill(self._pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            assert self._fd is not None
            os.close(self._fd)
            os.waitpid(self._pid, 0)
            self._pid = self._fd = None


def fork_call(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Pending:
    """``fn(*args, **kwargs)`` in a forked child while the caller goes on (where :func:`fork_map` would fork;
    else here, at once); the arguments reach the child by the fork, the answer or the exception comes back
    pickled through a pipe.  The child makes no thread of its own here, so the caller may fork again."""
    if not _may_fork(workers()):
        return _call_here(fn, *args, **kwargs)
    read_fd, write_fd = os.pipe()
    try:
        pid = os.fork()
    except OSError:
        os.close(read_fd)
        os.close(write_fd)
        return _call_here(fn, *args, **kwargs)
    if pid == 0:  # the child: answer through the pipe, then leave without running the parent's exit handlers
        code = 0
        try:
            os.close(read_fd)
            try:
                answer = (True, fn(*args, **kwargs))
            except BaseException as exc:  # noqa: BLE001 — every failure goes back to the parent
                answer, code = (False, exc), 1
            try:
                data = pickle.dumps(answer)
                pickle.loads(data)        # an exception that pickles but does not unpickle: sent as text below
            except Exception as exc:  # noqa: BLE001 — an answer that does not travel
                what = "".join(traceback.format_exception(answer[1])) if not answer[0] else repr(exc)
                data, code = pickle.dumps((False, RuntimeError(f"in the forked worker: {what}"))), 1
            with os.fdopen(write_fd, "wb") as pipe:
                pipe.write(data)
        finally:
            os._exit(code)
    os.close(write_fd)
    return Pending(pid=pid, read_fd=read_fd)


def _call_here(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Pending:
    """:func:`fork_call`'s answer made in this process."""
    try:
        return Pending(value=fn(*args, **kwargs))
    except Exception as exc:  # noqa: BLE001 — raised by result(), as from a child
        return Pending(error=exc)


# -- many independent tasks: a local process pool or a Dask cluster ------------------------------------------------
def _pool_worker_init() -> None:
    """A pool process runs its tasks one at a time on its own core: one worker each (its main thread's context)."""
    _CAP.set(1)


def _one_worker_call(fn: Callable[..., Any], *args: Any) -> Any:
    with one_worker():
        return fn(*args)


class TaskPool:
    """Independent calls of functions side by side: ``workers`` processes of this machine (default: the CPUs; one
    or a single task: here, one after the other), or the workers of a Dask cluster (``client``, see
    :func:`dask_client`).  A pool is kept for its whole life (its processes import once); every task runs with one
    worker of its own.  Use as a context manager, or :meth:`close` it."""

    def __init__(self, workers: int | None = None, client: Any = None) -> None:
        self.client = client
        self._pool: ProcessPoolExecutor | None = None
        if client is not None:
            self.capacity = max(1, sum(client.nthreads().values()))
        else:
            self.capacity = max(1, workers or _cpus())

    def run(self, fn: Callable[..., Any], calls: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        """``(k, fn(*calls[k]))`` for every call, in the order they finish; an exception raised by a call is raised
        here (the calls still running are left to finish or to :meth:`close`)."""
        if not calls:
            return
        if self.client is not None:
            yield from self._run_on_cluster(fn, calls)
            return
        if len(calls) == 1 and self.capacity > 1:      # one task: here, with the machine's workers for it
            yield 0, fn(*calls[0])
            return
        if self.capacity <= 1:
            for k, args in enumerate(calls):
                yield k, _one_worker_call(fn, *args)
            return
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.capacity, initializer=_pool_worker_init)
        futures = {self._pool.submit(fn, *args): k for k, args in enumerate(calls)}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()

    def _run_on_cluster(self, fn: Callable[..., Any], calls: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        from dask.distributed import as_completed as dask_completed

        futures = {self.client.submit(_one_worker_call, fn, *args, pure=False): k for k, args in enumerate(calls)}
        for fut in dask_completed(futures):
            yield futures[fut], fut.result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> "TaskPool":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def dask_client(scheduler: Any) -> Any:
    """A Dask client for ``scheduler`` (an address, or a client passed through); an address is
    validated, must accept a connection within 5 s (a refused one fails at once) and then answer within 5 s."""
    if not isinstance(scheduler, str):
        return scheduler
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'uavplan[dask]'") from None
    import re
    import socket

    m = re.fullmatch(r"(?:(tcp|tls)://)?([^:/\s]+):(\d+)", scheduler.strip())
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise InputError(f"--scheduler {scheduler!r}: expected HOST:PORT or tcp://HOST:PORT with a port in 1-65535, "
                         "e.g. tcp://127.0.0.1:8786")
    try:
        socket.getaddrinfo(m.group(2), int(m.group(3)))
    except (socket.gaierror, UnicodeError):
        raise InputError(f"--scheduler {scheduler!r}: host {m.group(2)!r} cannot be resolved") from None
    address = f"{m.group(1) or 'tcp'}://{m.group(2)}:{m.group(3)}"
    import logging

    for name in ("distributed", "distributed.client", "distributed.comm", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        # nothing listening there is known at once (Dask's Client would retry a refused connection for its
        # whole timeout); a scheduler that listens gets the timeout to answer
        socket.create_connection((m.group(2), int(m.group(3))), timeout=5.0).close()
        return Client(address, timeout="5s")
    except (OSError, TimeoutError) as exc:
        raise LinkError(f"--scheduler {scheduler}: no Dask scheduler answers there ({type(exc).__name__}); start one "
                        "(dask scheduler) or run locally without --scheduler") from None
