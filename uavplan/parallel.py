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
    return max(1, os.cpu_count() or 1)


_TASK: tuple[Callable[..., Any], Sequence[Any]] | None = None


def _run(i: int) -> Any:
    fn, items = _TASK
    return fn(items[i])


def fork_map(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """``[fn(x) for x in items]``, in forked worker processes when that can help: more than one item, more
    than one worker, a platform that forks, and no other non-daemon thread alive in this process (forking
    beside a working thread could copy a lock it holds; daemon threads — a progress bar's monitor — idle).
    ``fn`` and ``items`` reach the workers by the fork itself (nothing is pickled but the results)."""
    global _TASK
    n = min(workers(), len(items))
    others = [t for t in threading.enumerate() if t is not threading.current_thread() and not t.daemon]
    if n <= 1 or "fork" not in multiprocessing.get_all_start_methods() or others:
        return [fn(x) for x in items]
    _TASK = (fn, items)
    try:
        with ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("fork")) as pool:
            return list(pool.map(_run, range(len(items))))
    finally:
        _TASK = None
