"""Work side by side: forked workers give the numbers of one-after-the-other, and refuse to fork beside a thread."""

import os
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

from uavplan.errors import InputError
from uavplan.parallel import fork_map, workers


def _fresh_python(code: str) -> str:
    """Run ``code`` in a new interpreter (no threads left by other tests: forking is allowed there)."""
    env = {**os.environ, "UAVPLAN_WORKERS": "2", "UAVPLAN_CACHE_DIR": "off"}
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[2], timeout=300)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_fork_map_keeps_the_order_and_uses_other_processes():
    out = _fresh_python("""
        import os
        from uavplan.parallel import fork_map
        res = fork_map(lambda x: (x * x, os.getpid()), list(range(6)))
        print([v for v, _ in res], all(pid != os.getpid() for _, pid in res))
    """)
    values, forked = out.strip().rsplit(" ", 1)
    assert values == str([x * x for x in range(6)])
    assert forked == "True"           # UAVPLAN_WORKERS=2 asks for two, whatever the CPUs (one, under taskset)


def test_fork_map_runs_in_this_process_beside_a_live_thread(monkeypatch):
    monkeypatch.setenv("UAVPLAN_WORKERS", "2")
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert {pid for pid in fork_map(lambda x: os.getpid(), [1, 2, 3])} == {os.getpid()}
    finally:
        stop.set()
        t.join()


def test_a_worker_that_dies_leaves_the_work_to_this_process():
    """A forked worker killed mid-way (BrokenProcessPool): the items are done here, one after the other."""
    out = _fresh_python("""
        import os
        from uavplan.parallel import fork_map
        parent = os.getpid()
        def fn(x):
            if x == 2 and os.getpid() != parent:
                os._exit(1)
            return (x + 1, os.getpid() == parent)
        print(fork_map(fn, [0, 1, 2, 3]))
    """)
    res = eval(out)
    assert [v for v, _ in res] == [1, 2, 3, 4]
    if len(os.sched_getaffinity(0)) > 1:
        assert all(here for _, here in res)        # the pool broke: all of it redone in the parent


@pytest.mark.slow
def test_the_envelope_from_forked_probes_is_the_serial_one():
    """The position margin is the largest of the probe flights' deviations, flown side by side (in a fresh
    interpreter, where forking is allowed) or one after the other: equal to the bit (a windy scene: eight probe
    flights)."""
    out = _fresh_python("""
        import os
        import uavplan.arduplane.envelope as envelope
        import uavplan.parallel as parallel
        from uavplan.model.scenario import PRESETS
        from uavplan.model.vehicle import params_for
        sc = PRESETS["paper"].replace(**{"weather.wind_speed_m_s": 5.0, "weather.wind_from_deg": 200.0})
        p = params_for(sc)
        forks = []
        real = parallel.ProcessPoolExecutor
        def counting(*a, **k):
            forks.append(1)
            return real(*a, **k)
        parallel.ProcessPoolExecutor = counting
        got = {}
        for n in ("1", "2"):
            os.environ["UAVPLAN_WORKERS"] = n
            envelope._ENVELOPES.clear()
            got[n] = envelope.flight_envelope(sc, p)
        print(repr(got["1"]) == repr(got["2"]), got["1"].position_margin_m, len(forks))
    """)
    same, eps, forks = out.split()
    assert same == "True" and float(eps) > 1.0
    assert int(forks) == 1             # only the two-worker run forked (UAVPLAN_WORKERS=2, whatever the CPUs)


def test_a_bad_worker_count_names_the_variable(monkeypatch):
    monkeypatch.setenv("UAVPLAN_WORKERS", "two")
    with pytest.raises(InputError, match="UAVPLAN_WORKERS"):
        workers()


def test_fork_call_answers_from_a_child_and_raises_what_it_raised():
    out = _fresh_python("""
        import os, signal
        from uavplan.parallel import fork_call
        parent = os.getpid()
        a = fork_call(lambda x, y=0: (x + y, os.getpid()), 2, y=3)
        b = fork_call(lambda: 1 / 0)
        c = fork_call(lambda: os.kill(os.getpid(), signal.SIGKILL))
        value, pid = a.result()
        try:
            b.result()
            raised = None
        except ZeroDivisionError:
            raised = "ZeroDivisionError"
        try:
            c.result()
            died = None
        except RuntimeError as exc:
            died = "without an answer" in str(exc)
        print(value, pid != parent, raised, died)
    """)
    assert out.split() == ["5", "True", "ZeroDivisionError", "True"]     # UAVPLAN_WORKERS=2 there: it forks


def test_fork_call_works_here_with_one_worker_or_beside_a_thread(monkeypatch):
    from uavplan.parallel import fork_call

    monkeypatch.setenv("UAVPLAN_WORKERS", "1")
    assert fork_call(os.getpid).result() == os.getpid()
    with pytest.raises(ValueError, match="here too"):
        fork_call(lambda: (_ for _ in ()).throw(ValueError("here too"))).result()
    monkeypatch.setenv("UAVPLAN_WORKERS", "2")
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert fork_call(os.getpid).result() == os.getpid()
    finally:
        stop.set()
        t.join()


def test_fork_call_cancel_stops_the_child_and_an_exception_that_does_not_unpickle_comes_back_as_text():
    out = _fresh_python("""
        import os, time
        from uavplan.parallel import fork_call
        class Odd(Exception):
            def __init__(self, a, b):
                super().__init__(f"{a}/{b}")
        def odd():
            raise Odd(1, 2)
        slow = fork_call(time.sleep, 600)
        pid = slow._pid
        t0 = time.monotonic()
        slow.cancel()
        quick = time.monotonic() - t0 < 60     # killed, not waited for (600 s)
        try:
            os.waitpid(pid, os.WNOHANG)
            reaped = False
        except ChildProcessError:
            reaped = True
        try:
            fork_call(odd).result()
            text = None
        except RuntimeError as exc:
            text = "Odd: 1/2" in str(exc)
        print(quick, reaped, text)
    """)
    assert out.split() == ["True", "True", "True"]
