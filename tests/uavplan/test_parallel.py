"""Work side by side: forked workers give the numbers of one-after-the-other, and refuse to fork beside a thread."""

import os
import threading

import pytest

from uavplan.arduplane.envelope import flight_envelope
from uavplan.errors import InputError
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import params_for
from uavplan.parallel import fork_map, workers


def test_fork_map_keeps_the_order_and_uses_other_processes(monkeypatch):
    monkeypatch.setenv("UAVPLAN_WORKERS", "2")
    out = fork_map(lambda x: (x * x, os.getpid()), list(range(6)))
    assert [v for v, _ in out] == [x * x for x in range(6)]
    if (os.cpu_count() or 1) > 1:
        assert all(pid != os.getpid() for _, pid in out)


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


def test_a_worker_that_dies_leaves_the_work_to_this_process(monkeypatch):
    """A forked worker killed mid-way (BrokenProcessPool): the items are done here, one after the other."""
    monkeypatch.setenv("UAVPLAN_WORKERS", "2")
    parent = os.getpid()

    def fn(x):
        if x == 2 and os.getpid() != parent:
            os._exit(1)
        return x + 1

    assert fork_map(fn, [0, 1, 2, 3]) == [1, 2, 3, 4]


def test_the_envelope_from_forked_probes_is_the_serial_one(monkeypatch):
    """The position margin is the largest of the probe flights' deviations, flown side by side or not: equal to
    the bit (a windy scene: eight probe flights)."""
    import uavplan.arduplane.envelope as envelope

    sc = PRESETS["paper"].replace(**{"weather.wind_speed_m_s": 5.0, "weather.wind_from_deg": 200.0})
    p = params_for(sc)
    got = {}
    monkeypatch.setenv("UAVPLAN_CACHE_DIR", "off")
    for n in ("1", "2"):
        monkeypatch.setenv("UAVPLAN_WORKERS", n)
        envelope._ENVELOPES.clear()
        got[n] = flight_envelope(sc, p)
    assert got["1"] == got["2"]
    assert got["1"].position_margin_m > 1.0


def test_a_bad_worker_count_names_the_variable(monkeypatch):
    monkeypatch.setenv("UAVPLAN_WORKERS", "two")
    with pytest.raises(InputError, match="UAVPLAN_WORKERS"):
        workers()
