"""sim-vehicle's behaviour without a socket: :class:`sim.vehicle_core.PlaneCore` driven call by call.

Each test stores a mission through the vehicle's own mission protocol (encoded as the upload encodes it), then
arms, changes modes and steps simulated time, and reads what the vehicle says (its outbox) against ArduPlane's
behaviour as its source states it (``AP_Arming``, ``mode.cpp``, ``commands_logic.cpp``, ``AP_BattMonitor``):
no port, no wall clock — the whole file runs in about a second.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sim.vehicle_core import (
    ACCEPTED,
    DENIED,
    FAILED,
    FORCE_DISARM,
    PLANE_MODES,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    PlaneCore,
    mission_from_rows,
)
from uavplan.arduplane.mission import Mission, MissionItem, home_item
from uavplan.frames import LocalFrame
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air

HOME = (-35.363262, 149.165237, 584.0)
FRAME = LocalFrame(*HOME)
TAKEOFF_ALT_M = 40.0
CALM = Air.constant(0.0, 0.0)


def _geo(north_m: float, east_m: float) -> tuple[float, float]:
    lat, lon, _ = FRAME.local_to_geodetic(east_m, north_m, 0.0)
    return float(lat), float(lon)


def _mission(*, extra: tuple[MissionItem, ...] = ()) -> Mission:
    """Takeoff to 40 m, 20 m/s, a waypoint 500 m north and one 500 m east of it (then the mission ends)."""
    items = (MissionItem(command=22, frame=3, param1=10.0, latitude_deg=0.0, longitude_deg=0.0,
                         altitude_m=TAKEOFF_ALT_M),
             MissionItem(command=178, frame=2, param1=0.0, param2=20.0, param3=-1.0),
             MissionItem(command=16, frame=3, latitude_deg=_geo(500.0, 0.0)[0], longitude_deg=_geo(500.0, 0.0)[1],
                         altitude_m=60.0),
             MissionItem(command=16, frame=3, latitude_deg=_geo(500.0, 500.0)[0],
                         longitude_deg=_geo(500.0, 500.0)[1], altitude_m=60.0)) + extra
    return Mission(items=items, home=home_item(*HOME), flavour="ardupilot")


def _core(params: AutopilotParams | None = None, mission: Mission | None = None, **kw) -> PlaneCore:
    core = PlaneCore(params or AutopilotParams(), home=HOME, air=CALM, **kw)
    core.load_mission(mission or _mission())
    return core


def _texts(events) -> list[str]:
    return [e.text for e in events if e.kind == "text"]


def _fly_until(core: PlaneCore, done, limit_s: float = 300.0) -> list:
    """Step until ``done(core, events_so_far)``; every event said on the way."""
    said = []
    t_end = core.sim_t_s + limit_s
    while core.sim_t_s < t_end:
        core.step()
        said += core.drain()
        if done(core, said):
            return said
    raise AssertionError(f"not done in {limit_s} s: {_texts(said)[-5:]}")


def _airborne_auto(core: PlaneCore) -> list:
    assert core.arm(True) == ACCEPTED
    assert core.set_mode(PLANE_MODES["AUTO"]) == ACCEPTED
    return _fly_until(core, lambda c, said: any(t.startswith("Takeoff complete") for t in _texts(said)))


def test_the_stored_mission_is_what_was_loaded():
    core = _core()
    got = mission_from_rows(core.mission_rows, HOME)
    want = _mission()
    assert len(core.mission_rows) == len(want.items) + 1           # ArduPilot keeps home at seq 0
    assert [i.command for i in got.items] == [i.command for i in want.items]
    for a, b in zip(got.items, want.items):
        if b.command == 16:
            assert a.latitude_deg == pytest.approx(b.latitude_deg, abs=1e-7)
            assert a.longitude_deg == pytest.approx(b.longitude_deg, abs=1e-7)


def test_arming_refused_for_a_mission_it_cannot_fly_says_prearm():
    servo = MissionItem(command=183, frame=2, param1=9.0, param2=1500.0)       # DO_SET_SERVO: not simulated
    core = _core(mission=_mission(extra=(servo,)))
    assert core.arm(True) == FAILED
    events = core.drain()
    assert not core.armed
    assert _texts(events) == ["PreArm: mission item 5: command 183 is not simulated"]
    assert [e.kind for e in events] == ["text"]                    # no heartbeat: nothing changed


def test_arming_says_so_sends_home_then_the_armed_heartbeat():
    core = _core()
    assert core.arm(True) == ACCEPTED
    assert [(e.kind, e.text) for e in core.drain()] == [("text", "Throttle armed"), ("home", ""), ("heartbeat", "")]
    assert core.arm(True) == ACCEPTED and core.drain() == []        # already armed: nothing more


def test_nothing_moves_on_the_runway_outside_auto():
    core = _core()
    core.arm(True)
    for _ in range(100):
        core.step()
    assert core.state_neu()[:3] == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)          # home, on the ground
    assert core.sim_t_s == pytest.approx(2.0)


def test_auto_takes_off_and_says_each_command_as_arduplane():
    core = _core()
    core.arm(True)
    core.drain()
    core.set_mode(PLANE_MODES["AUTO"])
    assert _texts(core.drain()) == ["Mission: 1 Takeoff"]
    said = _fly_until(core, lambda c, s: any(t.startswith("Mission: 3") for t in _texts(s)))
    texts = _texts(said)
    climbed_m = float(texts[0].split(" at ")[1].rstrip("m"))
    assert climbed_m == pytest.approx(TAKEOFF_ALT_M, abs=2.0)       # completes at the takeoff altitude
    assert texts[1:] == ["Mission: 2 ChangeSpeed", "Set airspeed 20 m/s", "Mission: 3 WP"]
    # MISSION_ITEM_REACHED carries the last DO item run after the NAV item (ArduPilot's one deferred index)
    assert [e.seq for e in said if e.kind == "reached"] == [2]
    assert core.flight.runner.airspeed_target_m_s == 20.0


def test_the_mission_end_switches_to_rtl():
    core = _core()
    _airborne_auto(core)
    said = _fly_until(core, lambda c, s: c.mode == "RTL")
    texts = _texts(said)
    assert texts[-1] == "Mission complete, changing mode to RTL"
    assert "Passed waypoint #3 dist" in " ".join(texts) or "Reached waypoint #3 dist" in " ".join(texts)
    assert [e.seq for e in said if e.kind == "reached"] == [3, 4]


def test_disarm_in_flight_needs_the_force_code():
    core = _core()
    _airborne_auto(core)
    assert core.arm(False) == FAILED and core.armed
    assert _texts(core.drain()) == ["Arm: cannot disarm in flight (force with 21196)"]
    assert core.command(400, [0.0, FORCE_DISARM, 0, 0, 0, 0, 0], None) == ACCEPTED and not core.armed


def test_a_speed_outside_the_envelope_is_ignored_and_said():
    p = AutopilotParams()
    core = _core(p)
    _airborne_auto(core)
    before = core.flight.runner.airspeed_target_m_s
    assert core.change_speed(p.AIRSPEED_MAX + 1.0) == FAILED
    assert core.flight.runner.airspeed_target_m_s == before
    assert _texts(core.drain()) == [f"Airspeed {p.AIRSPEED_MAX + 1.0:g} m/s ignored: outside [AIRSPEED_MIN, "
                                    "AIRSPEED_MAX]"]
    inside = 0.5 * (p.AIRSPEED_MIN + p.AIRSPEED_MAX)
    assert core.command(178, [0.0, inside, -1, 0, 0, 0, 0], None) == ACCEPTED
    assert core.flight.runner.airspeed_target_m_s == inside


def test_loiter_then_auto_resumes_the_current_command():
    core = _core()
    _airborne_auto(core)
    seq = core.flight.current_seq
    assert core.set_mode(PLANE_MODES["LOITER"]) == ACCEPTED and core.mode == "LOITER"
    for _ in range(250):
        core.step()
    core.drain()
    assert core.set_mode(PLANE_MODES["AUTO"]) == ACCEPTED
    assert _texts(core.drain()) == [f"Mission: {seq} WP"] and core.flight.current_seq == seq
    assert core.set_mode(99) == FAILED and core.mode == "AUTO"


def test_set_current_jumps_without_a_mode_change_and_refuses_out_of_range():
    core = _core()
    _airborne_auto(core)
    assert core.set_current(len(core.mission_rows)) == DENIED
    assert core.set_current(4) == ACCEPTED
    assert core.mode == "AUTO" and core.flight.current_seq == 4
    assert [e.kind for e in core.drain()] == ["mission_current"]


def test_reposition_needs_a_flying_vehicle_then_circles_the_point_in_guided():
    core = _core()
    lat, lon = _geo(300.0, -200.0)
    assert core.reposition(lat, lon, 80.0) == TEMPORARILY_REJECTED      # no flight yet
    _airborne_auto(core)
    assert core.command(192, [-1, 1, 0, math.nan, 0, 0, 0], (lat, lon, 80.0)) == ACCEPTED
    assert core.mode == "GUIDED"
    assert core.flight.runner.loiter_center == pytest.approx((300.0, -200.0, 80.0), abs=0.01)
    radii_m = []
    for _ in range(4000):                                  # 80 s: there, and circling it at WP_LOITER_RAD
        core.step()
        n, e, u = core.state_neu()[:3]
        radii_m.append(math.hypot(n - 300.0, e + 200.0))
    circling = radii_m[-1000:]                            # the last 20 s: a steady circle about the point
    assert max(circling) - min(circling) < 2.0
    assert core.params.WP_LOITER_RAD <= min(circling) < 1.5 * core.params.WP_LOITER_RAD


def test_the_battery_failsafe_says_it_and_flies_home():
    p = AutopilotParams(BATT_CAPACITY=3300.0, BATT_LOW_MAH=3000.0, BATT_FS_LOW_ACT=1.0)
    core = _core(p, battery_drain=10.0)               # 10 x the model's current: 300 mAh gone in a minute or two
    core.arm(True)
    core.set_mode(PLANE_MODES["AUTO"])
    said = _fly_until(core, lambda c, s: c.mode == "RTL")
    texts = _texts(said)
    low = next(t for t in texts if t.startswith("Battery 1 is low"))
    assert texts[texts.index(low) + 1] == "Battery failsafe: RTL, changing mode to RTL"
    assert core.battery.remaining_mah < 3000.0 and core.battery.failsafe == "low"
    assert said[-1].kind == "heartbeat"


def test_link_commands_are_not_the_cores():
    core = _core()
    assert core.command(511, [33, 1e5, 0, 0, 0, 0, 0], None) == UNSUPPORTED      # SET_MESSAGE_INTERVAL: the shell's


def test_two_vehicles_in_one_process_are_independent():
    """The fleet's premise: nothing shared between cores (their own protocol, flight, battery, clock)."""
    a, b = _core(), _core(AutopilotParams(AIRSPEED_CRUISE=18.0))
    _airborne_auto(a)
    assert not b.armed and b.flight is None and b.sim_t_s == 0.0 and b.battery.consumed_mah == 0.0
    assert a.protocol is not b.protocol and a.mission_rows is not b.mission_rows


def test_a_landed_vehicle_armed_again_flies_a_fresh_battery():
    """The campaign's turnaround: landed (NAV_LAND disarms), the next mission stored, armed again: the consumed charge
    starts from zero and the new flight from home."""
    land = MissionItem(command=21, frame=3, latitude_deg=HOME[0], longitude_deg=HOME[1], altitude_m=0.0)
    core = _core(mission=_mission(extra=(land,)))
    _airborne_auto(core)
    _fly_until(core, lambda c, s: c.landed, limit_s=900.0)
    used = core.battery.consumed_mah
    assert not core.armed and used > 50.0
    core.load_mission(_mission())
    assert core.arm(True) == ACCEPTED
    assert core.battery.consumed_mah == 0.0 and core.state_neu()[:3] == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)


def _wp(north_m: float, east_m: float, alt_m: float = 60.0) -> MissionItem:
    lat, lon = _geo(north_m, east_m)
    return MissionItem(command=16, frame=3, latitude_deg=lat, longitude_deg=lon, altitude_m=alt_m)


def test_a_mission_uploaded_in_flight_runs_on_from_the_command_in_progress():
    """``AP_Mission``: MISSION_COUNT truncates, each item is stored as it arrives, the NAV command in progress runs on
    from its copy in memory and the next advance reads the new items — twice in a row, no mode change, no text of a
    restart; the replaced command in progress is not restarted (its target stands)."""
    base = _mission()
    core = _core(mission=base)
    assert core.arm(True) == ACCEPTED and core.set_mode(PLANE_MODES["AUTO"]) == ACCEPTED
    _fly_until(core, lambda c, ev: c.flight.current_seq == 3)          # on the leg to the waypoint 500 m north
    target = core.flight.runner.next
    # the second waypoint moved 500 m west instead of east; item 3 (in progress) rewritten 100 m off
    first = replace(base, items=base.items[:2] + (_wp(600.0, 0.0), _wp(500.0, -500.0), _wp(0.0, -500.0)))
    core.load_mission(first)
    said = _fly_until(core, lambda c, ev: c.flight.current_seq == 4)
    assert core.flight.runner.next[:2] == pytest.approx((500.0, -500.0), abs=0.5)   # the new item 4
    assert "Mission: 4 WP" in _texts(said) and core.mode == "AUTO"
    # the waypoint reached was the one in progress (500 m north), not its rewritten copy
    assert target[:2] == pytest.approx((500.0, 0.0), abs=0.5)
    # and again, while flying to the new item 4: item 5 changes
    second = replace(first, items=first.items[:4] + (_wp(1000.0, -500.0),))
    core.load_mission(second)
    _fly_until(core, lambda c, ev: c.flight.current_seq == 5)
    assert core.flight.runner.next[:2] == pytest.approx((1000.0, -500.0), abs=0.5)


def _upload_over_steps(core: PlaneCore, mission: Mission, steps_between: int) -> None:
    """``mission`` stored as a ground station's upload over a link would: MISSION_COUNT, then each item
    ``steps_between`` simulation steps after the one before (the vehicle flies on while the items arrive)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from mission_io.transfer import Target, item_message

    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    target = Target(1, 1, 3, 1)
    items = [mission.home or home_item(*HOME), *mission.items]
    core.protocol.handle("MISSION_COUNT", (255, 190), mav.mission_count_encode(1, 1, len(items), 0), core.sim_t_s)
    replies = []
    for seq, item in enumerate(items):
        for _ in range(steps_between):
            core.step()
        replies = core.protocol.handle("MISSION_ITEM_INT", (255, 190), item_message(mav, target, seq, item),
                                       core.sim_t_s)
    assert replies and replies[-1].kind == "MISSION_ACK" and replies[-1].fields[0] == ACCEPTED, replies


def _reached(core: PlaneCore, seq: int, limit_s: float = 120.0) -> tuple[float, tuple[float, float]]:
    """Step until NAV item ``seq`` completes (its "reached" said); (when, where: north, east)."""
    t_end = core.sim_t_s + limit_s
    while core.sim_t_s < t_end:
        core.step()
        if any(e.kind == "reached" for e in core.drain()) and core.flight.current_seq > seq:
            n, e = core.state_neu()[:2]
            return core.sim_t_s, (n, e)
        if core.flight.current_seq is not None and core.flight.current_seq > seq:
            n, e = core.state_neu()[:2]
            return core.sim_t_s, (n, e)
    raise AssertionError(f"item {seq} not reached in {limit_s} s")


@pytest.mark.parametrize("short_s", [1.0, 2.0, 4.0, 7.0, 10.0])
@pytest.mark.parametrize("steps_between", [0, 3])
@pytest.mark.parametrize("wp_radius_m", [90.0, 30.0])
def test_an_upload_a_few_seconds_short_of_the_waypoint_keeps_it_in_progress(short_s, steps_between, wp_radius_m):
    """``AP_Mission::replace_cmd``: a re-plan joined to the mission (the same items up to the waypoint the vehicle
    flies to, new ones after) uploaded ``short_s`` before the vehicle reaches that waypoint — the items arriving
    at once or over the vehicle's steps — neither completes it early nor restarts it: it is reached when and where
    the flight without the upload reaches it (within a step), inside WP_RADIUS of it, and the vehicle then flies
    the new item."""
    params = AutopilotParams(WP_RADIUS=wp_radius_m)
    base = _mission()
    ref = _core(params, base)
    assert ref.arm(True) == ACCEPTED and ref.set_mode(PLANE_MODES["AUTO"]) == ACCEPTED
    _fly_until(ref, lambda c, ev: c.flight.current_seq == 3)
    t_ref, where_ref = _reached(ref, 3)

    core = _core(params, base)
    assert core.arm(True) == ACCEPTED and core.set_mode(PLANE_MODES["AUTO"]) == ACCEPTED
    _fly_until(core, lambda c, ev: c.sim_t_s >= t_ref - short_s)
    assert core.flight.current_seq == 3
    joined = replace(base, items=base.items[:3] + (_wp(500.0, -500.0), _wp(0.0, -500.0)))
    _upload_over_steps(core, joined, steps_between)
    t, where = _reached(core, 3)
    assert t == pytest.approx(t_ref, abs=core.dt_s + 1e-9)
    assert math.dist(where, where_ref) < 1.0
    assert math.dist(where, (500.0, 0.0)) <= params.WP_RADIUS + 1.0
    assert core.flight.runner.next[:2] == pytest.approx((500.0, -500.0), abs=0.5)   # the new item 4
