"""``uavplan sim-vehicle`` on the wire against what real ArduPlane SITL sent (tests/fixtures/sitl).

* Unasked telemetry: a ground station that only sends its HEARTBEAT hears, from the idle vehicle,
  the messages SITL sent at SITL's rates (ArduPlane's default 1 Hz streams; HOME_POSITION with
  GPS_GLOBAL_ORIGIN every 6 s while disarmed) — and nothing SITL did not send
  (``telemetry_census.json``: SITL's census over 40 s).
* Requests: SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM change the rate of the messages asked for.
* A flight: the same mission flown on sim-vehicle says what SITL said, STATUSTEXT by STATUSTEXT
  ("Mission: 3 WP", "Set airspeed 15 m/s", "Reached waypoint #3 dist 5m", "Takeoff complete at
  100.09m", "Throttle armed", ...), in the same order (``recording.json`` of each recorded flight).
"""

from __future__ import annotations

import json
import re
import threading
import time
from collections import Counter

import pytest

from mission_io.link import MavLink
from mission_io.transfer import TransferSettings
from mission_io.vehicle_io import read_mission_file, upload_and_verify
from sim.vehicle import SimVehicle
from uavplan.model.vehicle import AutopilotParams, load_param_file

from ..conftest import FIXTURES, LIVENESS_WALL_S, LOCKSTEP_PATIENCE_S, free_udp_port

SITL = FIXTURES / "sitl"
HOME = (36.0, 120.9, 0.0)
SIMULATED = {"HEARTBEAT", "SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
             "ATTITUDE", "VFR_HUD", "WIND", "SYSTEM_TIME", "HOME_POSITION", "GPS_GLOBAL_ORIGIN"}
"""The messages of SITL's idle census sim-vehicle produces (docs/guide/fly.md lists the others)."""


def _params():
    return AutopilotParams(**load_param_file(SITL / "arduplane_4.7_sitl_plane.parm"))


class _Vehicle:
    def __init__(self, speedup: float):
        self.port = free_udp_port()
        self.vehicle = SimVehicle(f"udpout:127.0.0.1:{self.port}", _params(), home=HOME, speedup=speedup,
                                  lockstep=True,      # the link answers its TIMESYNC: rates on a loaded machine too
                                  lockstep_patience_s=LOCKSTEP_PATIENCE_S)
        self.thread = threading.Thread(target=self.vehicle.run, daemon=True)
        self.thread.start()
        self.link = MavLink(f"udpin:127.0.0.1:{self.port}")

    def listen(self, sim_s: float, types=None) -> list:
        """Every message for ``sim_s`` simulated seconds (the vehicle's SYSTEM_TIME / time_boot_ms clock)."""
        got, t_end = [], None
        wall_end = time.monotonic() + LIVENESS_WALL_S    # a bound for a vehicle that stopped; it ends on its clock
        while time.monotonic() < wall_end:
            msg = self.link.recv(types, 0.1)
            if msg is not None:
                got.append((self.vehicle.sim_t_s, msg))
                if t_end is None:
                    t_end = self.vehicle.sim_t_s + sim_s
            if t_end is not None and self.vehicle.sim_t_s >= t_end:   # also when the awaited kind stops coming
                break
        return got

    def close(self):
        self.vehicle.stop()
        self.thread.join(5.0)
        self.link.close()


@pytest.fixture
def vehicle():
    made = []

    def make(speedup=5.0):
        v = _Vehicle(speedup)
        made.append(v)
        return v

    yield make
    for v in made:
        v.close()


@pytest.mark.slow
def test_unasked_telemetry_is_sitls(vehicle):
    census = json.loads((SITL / "telemetry_census.json").read_text())["idle_rates_hz"]
    v = vehicle(speedup=30.0)
    v.link.heartbeat(force=True)
    v.listen(8.0)                              # settle: the first HOME_POSITION is at boot
    got = v.listen(60.0)
    span = got[-1][0] - got[0][0]
    rates = {k: n / span for k, n in Counter(m.get_type() for _, m in got).items()}
    for kind in SIMULATED:
        assert rates.get(kind, 0.0) == pytest.approx(census[kind], rel=0.25, abs=0.03), (kind, rates.get(kind))
    assert set(rates) <= set(census), set(rates) - set(census)        # nothing SITL did not send


@pytest.mark.slow
def test_message_interval_and_data_stream_requests(vehicle):
    v = vehicle(speedup=5.0)                 # 5 Hz asked: under the 40 a wall second the vehicle allows
    v.link.heartbeat(force=True)
    v.listen(2.0)
    target = (1, 1)
    v.link.mav.command_long_send(*target, 511, 0, 33.0, 200000.0, 0, 0, 0, 0, 0)        # GLOBAL_POSITION_INT 5 Hz
    v.link.mav.request_data_stream_send(*target, 11, 4, 1)                               # EXTRA2 (VFR_HUD) 4 Hz
    v.link.mav.command_long_send(*target, 511, 0, 30.0, -1.0, 0, 0, 0, 0, 0)            # ATTITUDE off
    v.link.mav.command_long_send(*target, 511, 0, 65.0, 200000.0, 0, 0, 0, 0, 0)        # RC_CHANNELS: not simulated
    acks = {m.command if m.command != 511 else None: m.result for _, m in v.listen(2.0, ["COMMAND_ACK"])}
    got = v.listen(20.0)
    span = got[-1][0] - got[0][0]
    rates = {k: n / span for k, n in Counter(m.get_type() for _, m in got).items()}
    assert rates["GLOBAL_POSITION_INT"] == pytest.approx(5.0, rel=0.15)
    assert rates["VFR_HUD"] == pytest.approx(4.0, rel=0.15)
    assert rates.get("ATTITUDE", 0.0) == 0.0
    assert rates["SYS_STATUS"] == pytest.approx(1.0, rel=0.2)                          # the other streams unchanged
    assert acks, "no COMMAND_ACK"


def _said(texts: list[str]) -> list[str]:
    """The mission's own STATUSTEXTs, without the distances (they differ by metres)."""
    keep = re.compile(r"^(Mission: \d+ \w+|Reached waypoint #\d+|Passed waypoint #\d+|Set airspeed \d+ m/s|"
                      r"Takeoff complete|Throttle armed|Mission complete)")
    out = []
    for t in texts:
        m = keep.match(t)
        if m:
            out.append(re.sub(r"^(Reached|Passed) waypoint", "waypoint", m.group(1)))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mid"])
def test_a_flight_says_what_sitl_said(tmp_path, vehicle, name):
    rec = json.loads((SITL / name / "recording.json").read_text())
    sitl = _said(rec["statustext"])
    mission = read_mission_file(SITL / name / "mission.plan")
    v = vehicle(speedup=300.0)
    upload_and_verify(mission, v.link, settings=TransferSettings(), wait_s=10.0)
    v.link.mav.command_long_send(1, 1, 176, 0, 1.0, 10.0, 0, 0, 0, 0, 0)     # AUTO
    v.link.mav.command_long_send(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0)       # arm
    texts = []
    wall_end = time.monotonic() + LIVENESS_WALL_S
    while time.monotonic() < wall_end and len(_said(texts)) < len(sitl):
        msg = v.link.recv(["STATUSTEXT"], 1.0)
        if msg is not None:
            texts.append(msg.text)
    ours = _said(texts)
    assert ours[:len(sitl)] == sitl, next((i, a, b) for i, (a, b) in enumerate(zip(ours, sitl)) if a != b)
