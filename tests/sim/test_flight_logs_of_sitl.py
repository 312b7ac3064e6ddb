"""``uavplan check --flown`` of logs real ArduPlane SITL wrote (tests/fixtures/sitl: uavplan plans flown by SITL
from its arming, recorded by an independent pymavlink ground station):

* ``flight.tlog`` — the ground station's telemetry log; ``flight.bin`` — SITL's own dataflash log (the
  messages the check reads, byte for byte; its arming is only in a MSG "Throttle armed", as ArduPlane
  SITL logged it: no ARM or EV record);
* ``weave/`` (the small-UAV example at its floor, planned with SITL's porpoising headroom): both logs PASS,
  judged with the airspeed tolerance of a simulated flight, every timed waypoint found, the flown rate at or
  above the guaranteed one;
* ``mid/`` (130-300 m, planned before that headroom, legs at its 16 m/s floor): SITL's plane dipped to
  15.2 m/s in the turns, and the check FAILs it on exactly that, nothing else;
* ``mid/``'s two logs agree: their arrival errors (on the plan's clock, launch = the
  arming) agree within 0.3 s (the telemetry's 5 Hz) with each other, and with the arrivals the recorder's own rows give
  (MISSION_CURRENT switches plus NAV_CONTROLLER_OUTPUT's distance left,
  :func:`sim.sitl_compare.log_arrivals_s`) within 0.3 s but for one constant: the recorder takes the
  arming from the 1 Hz HEARTBEAT, so its clock starts up to 1 s late.
"""

from __future__ import annotations

import json

import pytest

from sim.sitl_compare import log_arrivals_s, read_flight_log_csv
from uavplan.app.cli import main

from ..conftest import FIXTURES

MID = FIXTURES / "sitl" / "mid"
WEAVE = FIXTURES / "sitl" / "weave"


def _check_logs(tmp_path_factory, flight):
    out = {}
    for log in ("flight.tlog", "flight.bin"):
        d = tmp_path_factory.mktemp(f"{flight.name}_{log.replace('.', '_')}") / "chk"
        rc = main(["check", str(flight / "mission.plan"), "--scenario", str(flight / "scenario.toml"), "--flown",
                   str(flight / log), "--out", str(d)])
        out[log] = (rc, json.loads((d / "check.json").read_text()))
    return out


@pytest.fixture(scope="module")
def checks(tmp_path_factory):
    return _check_logs(tmp_path_factory, MID)


@pytest.fixture(scope="module")
def weave_checks(tmp_path_factory):
    return _check_logs(tmp_path_factory, WEAVE)


def _errors(doc):
    return {w["seq"]: w["error_s"] for w in doc["waypoints"] if w["planned_t_s"] is not None}


@pytest.mark.slow
@pytest.mark.parametrize("log", ["flight.tlog", "flight.bin"])
def test_a_sitl_log_passes_its_check(weave_checks, log):
    rc, doc = weave_checks[log]
    assert rc == 0 and doc["verdict"] == "PASS", doc["reasons"]
    errors = _errors(doc)
    assert len(errors) == 32 and all(e is not None for e in errors.values())
    assert max(abs(e) for e in errors.values()) <= doc["tolerances"]["timing_s"]
    assert doc["min_rate_flown_bps_hz"] >= doc["min_rate_planned_bps_hz"] - 0.05


@pytest.mark.slow
@pytest.mark.parametrize("log", ["flight.tlog", "flight.bin"])
def test_a_plan_without_the_headroom_fails_on_the_airspeed_alone(checks, log):
    """mid/'s legs were planned at its 16 m/s floor; SITL's plane lost up to 0.8 m/s in the turns (and a
    recorded flight is judged with a simulated one's 0.5 m/s): the one reason is the airspeed band."""
    rc, doc = checks[log]
    assert rc == 3 and len(doc["reasons"]) == 1 and "flown airspeed during service" in doc["reasons"][0], doc["reasons"]
    errors = _errors(doc)
    assert len(errors) == 32 and all(e is not None for e in errors.values())


def test_tlog_bin_and_the_recorders_rows_agree(checks):
    tlog, dbin = _errors(checks["flight.tlog"][1]), _errors(checks["flight.bin"][1])
    doc = checks["flight.tlog"][1]
    lead = doc["launch_lead_s"]
    planned = {w["seq"]: w["planned_t_s"] for w in doc["waypoints"] if w["planned_t_s"] is not None}
    rows = log_arrivals_s(read_flight_log_csv(MID / "flight_log.csv"))
    independent = {seq: rows[seq] - lead - t for seq, t in planned.items()}
    offset = sum(independent[s] - tlog[s] for s in planned) / len(planned)
    assert -1.0 <= offset <= 0.0, offset      # the recorder's late clock start
    for seq in planned:
        assert abs(tlog[seq] - dbin[seq]) < 0.3, (seq, tlog[seq], dbin[seq])
        assert abs(tlog[seq] - independent[seq] + offset) < 0.3, (seq, tlog[seq], independent[seq], offset)
