"""``uavplan check --flown`` of logs real ArduPlane SITL wrote (tests/fixtures/sitl: uavplan plans flown by SITL
from its arming, recorded by an independent pymavlink ground station):

* ``flight.tlog`` — the ground station's telemetry log; ``flight.bin`` — SITL's own dataflash log (the
  messages the check reads, byte for byte; its arming is only in a MSG "Throttle armed", as ArduPlane
  SITL logged it: no ARM or EV record);
* ``weave/`` (the small-UAV example at its floor, planned with SITL's porpoising headroom): both logs PASS,
  judged with the airspeed tolerance of a simulated flight, every timed waypoint found, the flown rate at or
  above the guaranteed one;
* ``mid/`` (130-300 m, planned before that headroom, legs at its 16 m/s floor): SITL's plane dipped to
  15.2 m/s in the turns — far above AIRSPEED_MIN and inside the flight model's prediction: it PASSes; the same log
  with its airspeed moved 3 m/s off the prediction, or past AIRSPEED_MIN / AIRSPEED_MAX, FAILs on exactly that;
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
def test_a_plan_at_its_floor_dips_in_the_turns_and_passes(checks, log):
    """mid/'s legs were planned at its 16 m/s floor; SITL's plane lost up to 0.8 m/s in the turns: far above its
    AIRSPEED_MIN (the stall margin) and inside the flight model's prediction of the mission, so the airspeed is no
    reason — the rate, the interference, the timing and the energy are the verdict, and they hold."""
    rc, doc = checks[log]
    assert rc == 0 and doc["verdict"] == "PASS", doc["reasons"]
    errors = _errors(doc)
    assert len(errors) == 32 and all(e is not None for e in errors.values())
    assert doc["feasibility"]["airspeed_min_m_s"] < 16.0        # it did dip below the floor (true airspeed)


@pytest.mark.slow
@pytest.mark.parametrize("shift_m_s, reason", [(-3.0, "off the flight model's prediction"),
                                               (-7.0, "below AIRSPEED_MIN"), (+9.0, "above AIRSPEED_MAX")])
def test_a_recorded_airspeed_off_the_prediction_or_past_the_vehicles_limits_fails(shift_m_s, reason):
    """The same log with its airspeed moved: 3 m/s slow is beyond what the model predicts for the mission
    (1.5 m/s), 7 m/s slow passes below AIRSPEED_MIN (10 m/s: the stall margin), 9 m/s fast above AIRSPEED_MAX."""
    from dataclasses import replace as _replace

    from mission_io.vehicle_io import read_mission_file
    from sim.check import run_check
    from sim.flight_log import read_flight_log
    from uavplan.model.scenario import load_scenario
    from uavplan.model.vehicle import params_for

    sc = load_scenario(MID / "scenario.toml")
    params = params_for(sc)
    mission = read_mission_file(MID / "mission.plan")
    flown = read_flight_log(MID / "flight.tlog", mission, sc.frame, params, sc.weather.air())
    moved = _replace(flown, airspeed_m_s=flown.airspeed_m_s + shift_m_s)
    from mission_io.schedule import read_schedule

    result = run_check(mission, sc, params, schedule=read_schedule(MID / "power_schedule.csv"), flown=moved)
    assert any(reason in r for r in result.reasons), result.reasons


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


@pytest.mark.slow
def test_the_weave_at_the_floor_as_sitl_flew_it_passes_and_keeps_its_guarantee(tmp_path):
    """tests/fixtures/sitl/weave_floor: the small-UAV example planned at its 14 m/s floor (no comfort floor), flown
    open loop by real ArduPlane SITL; its .tlog, judged on the plan's clock, PASSes: every timed waypoint within the
    timing tolerance, the airspeed (dips to 13.5 m/s EAS in the turns) far above AIRSPEED_MIN and with the model's
    prediction, and the rate along SITL's own track at or above the plan's guarantee."""
    floor = FIXTURES / "sitl" / "weave_floor"
    out = tmp_path / "chk"
    rc = main(["check", str(floor / "mission.plan"), "--scenario", str(floor / "scenario.toml"), "--flown",
               str(floor / "flight.tlog"), "--out", str(out)])
    doc = json.loads((out / "check.json").read_text())
    assert rc == 0 and doc["verdict"] == "PASS", doc["reasons"]
    errors = _errors(doc)
    assert len(errors) == 32 and all(e is not None for e in errors.values())
    assert doc["min_rate_flown_bps_hz"] >= doc["guarantee"]["min_rate_bps_hz"] - 0.05
