"""Work side by side on the machine's cores: how many workers, and a map over forked processes.

``UAVPLAN_WORKERS`` (a whole number; 1 = everything one after the other) caps both; by default
every CPU.  Two kinds of work use them: the planner's SCA runs from several starts (threads —
Clarabel releases the GIL while it solves) and the envelope's probe flights (pure Python, so
forked processes).  Either gives the same numbers as one after the other, to the bit.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Sequence

from uavplan.errors import InputError

__all__ = ["workers", "fork_map"]


def workers() -> int:
    """How many pieces of work go at once: ``UAVPLAN_WORKERS`` if set, else the CPU count."""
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
    fn, items = _TASK
    return fn(items[i])


def fork_map(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """``[fn(x) for x in items]``, in forked worker processes when that can help: more than one item, more
    than one worker, a platform that forks, and no other thread alive in this process but a progress bar's
    monitor (forking beside a working thread — a MAVLink reader, a status printer — could copy a lock it
    holds, stdout's included).  ``fn`` and ``items`` reach the workers by the fork itself (nothing is pickled
    but the results).  A pool that cannot start or loses a worker falls back to one after the other here."""
    global _TASK
    n = min(workers(), len(items))
    others = [t for t in threading.enumerate() if t is not threading.current_thread() and not _idle_thread(t)]
    if n <= 1 or "fork" not in multiprocessing.get_all_start_methods() or others:
        return [fn(x) for x in items]
    _TASK = (fn, items)
    try:
        with ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("fork")) as pool:
            return list(pool.map(_run, range(len(items))))
    except (OSError, BrokenProcessPool):       # no semaphores, no /dev/shm, a worker killed: do it here
        return [fn(x) for x in items]
    finally:
        _TASK = None
