"""The check never crashes on a mission: unreachable waypoints, flights that never finish,
winds above the airspeed, absurd altitudes and speed commands all end as FAIL with reasons (or
one input error naming the item), and every JSON written is strict JSON (null where undefined)."""

from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim.check import CheckOptions, run_check
from uavplan.app.pipeline import write_check_outputs
from uavplan.arduplane.mission import MAV_CMD, Mission, MissionItem, home_item
from uavplan.errors import UavplanError
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import params_for
from uavplan.output import dump_json

SCENARIO = PRESETS["paper"]
HOME = (35.2505, -75.5288)  # the ground below the default scenario's TBS (at the origin)

NAV = st.fixed_dictionaries({
    "dlat": st.floats(-0.6, 0.6), "dlon": st.floats(-0.6, 0.6),
    "alt": st.one_of(st.floats(-3000.0, 40000.0), st.sampled_from([0.0, -1.0, 1e5, 2600.0, 5000.0])),
    "frame": st.sampled_from([0, 3]),
})
ITEM = st.one_of(
    NAV.map(lambda d: ("wp", d)),
    st.one_of(st.floats(-50.0, 1000.0), st.sampled_from([0.0, -1.0, 10.0, 30.0, 60.0])).map(lambda v: ("speed", v)),
    st.just(("rtl", None)),
    NAV.map(lambda d: ("land", d)),
)


def _mission(takeoff_alt, items) -> Mission:
    out = []
    if takeoff_alt is not None:
        out.append(MissionItem(command=MAV_CMD["NAV_TAKEOFF"], frame=3, param1=15.0, latitude_deg=HOME[0],
                               longitude_deg=HOME[1], altitude_m=takeoff_alt))
    for kind, d in items:
        if kind == "speed":
            out.append(MissionItem(command=MAV_CMD["DO_CHANGE_SPEED"], frame=2, param1=0.0, param2=d, param3=-1.0))
        elif kind == "rtl":
            out.append(MissionItem(command=MAV_CMD["NAV_RETURN_TO_LAUNCH"], frame=2))
        else:
            out.append(MissionItem(command=MAV_CMD["NAV_WAYPOINT" if kind == "wp" else "NAV_LAND"], frame=d["frame"],
                                   latitude_deg=HOME[0] + d["dlat"], longitude_deg=HOME[1] + d["dlon"],
                                   altitude_m=d["alt"]))
    return Mission(items=tuple(out), home=home_item(*HOME, 0.0), flavour="ardupilot")


@pytest.mark.slow
@settings(max_examples=int(__import__("os").environ.get("UAVPLAN_FUZZ_EXAMPLES", "20")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(takeoff_alt=st.one_of(st.none(), st.floats(-100.0, 20000.0)), items=st.lists(ITEM, min_size=0, max_size=5),
       wind=st.tuples(st.floats(-70.0, 70.0), st.floats(-70.0, 70.0)), heading=st.floats(-360.0, 360.0))
def test_any_mission_ends_as_pass_or_fail_with_strict_json(tmp_path_factory, takeoff_alt, items, wind, heading):
    mission = _mission(takeoff_alt, items)
    options = CheckOptions(wind_en_m_s=wind, launch_heading_deg=heading, max_flight_s=1500.0, dt_s=0.05)
    try:
        result = run_check(mission, SCENARIO, params_for(SCENARIO), options=options)
    except UavplanError as exc:  # e.g. a mission with no positional item
        assert str(exc) and "\n" not in str(exc)
        return
    doc = result.doc
    assert doc["verdict"] in ("PASS", "FAIL")
    assert (doc["verdict"] == "FAIL") == bool(doc["reasons"])
    json.loads(dump_json(doc), parse_constant=lambda c: (_ for _ in ()).throw(AssertionError(c)))
    out = tmp_path_factory.mktemp("c")
    write_check_outputs(out, result, SCENARIO)
    json.loads((out / "check.json").read_text(), parse_constant=lambda c: (_ for _ in ()).throw(AssertionError(c)))


def test_unreachable_and_unfinished_flights_fail_with_the_reason(tmp_path):
    """A wind above the airspeed: the waypoints are never reached, the flight does not finish —
    FAIL naming both, the arrival times null in check.json."""
    mission = _mission(100.0, [("wp", {"dlat": 0.2, "dlon": 0.0, "alt": 3000.0, "frame": 3})])
    options = CheckOptions(wind_en_m_s=(0.0, -65.0), max_flight_s=900.0)
    result = run_check(mission, SCENARIO, params_for(SCENARIO), options=options)
    assert result.doc["verdict"] == "FAIL"
    text = " ".join(result.doc["reasons"])
    assert "was never reached" in text and "did not finish" in text
    write_check_outputs(tmp_path, result, SCENARIO)
    doc = json.loads((tmp_path / "check.json").read_text())
    wp = [w for w in doc["waypoints"] if w["seq"] == 2][0]
    assert wp["reached_t_s"] is None and wp["arrival_t_s"] is None and wp["closest_m"] is not None
