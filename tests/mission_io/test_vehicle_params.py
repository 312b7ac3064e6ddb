"""The vehicle check of ``upload`` / ``fly`` (:func:`mission_io.vehicle_params.check_vehicle_fits`) over real
UDP sockets on loopback: ``sim-vehicle``'s vehicle (:class:`sim.vehicle.SimVehicle`, which answers the
parameter protocol as ArduPilot: no answer to a name it does not have) behind a seeded lossy relay, and
MAVSDK's MissionRawServer (a mission server without parameters).

The founders' finding it answers: a plan for other parameters, uploaded through a 20 % lossy link, was
refused on two seeds and went through on the third — a lost answer was taken for "no parameters".
"""

from __future__ import annotations

import argparse
import contextlib
import threading
import time
from dataclasses import replace

import pytest

from mission_io.link import MavLink
from mission_io.transfer import TransferSettings
from mission_io.vehicle_params import PLAN_PARAMS, check_vehicle_fits, read_vehicle_params
from sim.vehicle import SimVehicle
from sim.vehicle_codec import ParamServer
from uavplan.app.vehicle_link import vehicle_check
from uavplan.arduplane.mission import Mission, MissionItem, home_item
from uavplan.errors import InputError
from uavplan.model.vehicle import PARAM_ALIASES, SITL_ALIASES, AutopilotParams

from .vehicles import LossyRelay, MavsdkVehicle, free_udp_port, mavlink2_id

PATIENCE = TransferSettings(timeout_s=0.1, retries=8)
"""The upload's patience scaled to loopback (the 1.5 s default to 0.1 s, as the upload tests' LOSSY: every answer
lost costs one timeout).  Nine attempts: at 20 % loss each way one fails with p = 0.36, so a list entry is lost
beyond the patience once in ~10 000 (at six, once in ~450: with ~6 entries re-requested a read, a test of two
reads failed about once in 40 whatever its seed — the seeded relay's drops depend on how the vehicle's timed
telemetry interleaves, so a seed is not a fixed pattern)."""
LOSS = 0.2
SEEDS = (1, 2, 3, 4, 5)
HEARTBEAT_WAIT_S = 10.0
SPEEDUP = 5.0
"""The idle vehicle's clock: its 1 Hz HEARTBEAT 5 times a wall second (upload and fly wait for a fresh one), the
parameter protocol unchanged."""
CHECK_BUDGET_S = 30.0
"""A check through 20 % loss at PATIENCE, the whole list included, ends well within this (about 1-3 s here): a bound
against a transfer that retries without end or at the 1.5 s default patience, loose enough for a loaded machine."""
SITL_PLANE = AutopilotParams(PERF_ARSPD_EAS2TAS=1.0, PERF_ARSPD_RATIO=1.99)
"""A plan (and a vehicle) with SITL's simulated pitot: SIM_ARSPD_RATIO 1.99 against ARSPD_RATIO 2."""
REAL_PLANE = AutopilotParams(PERF_ARSPD_EAS2TAS=0.0, PERF_ARSPD_RATIO=2.0)
"""The same airframe with a real, calibrated pitot (no SIM_* parameter on the vehicle)."""
OTHER = {"AIRSPEED_MAX": 25.0, "ROLL_LIMIT_DEG": 35.0}
PARAM_VALUE_ID = 22


def _mission() -> Mission:
    """A mission whose one airspeed command (20 m/s) every vehicle here accepts."""
    items = (MissionItem(command=16, frame=3, latitude_deg=-35.36, longitude_deg=149.16, altitude_m=100.0),
             MissionItem(command=178, frame=2, param1=0.0, param2=20.0, param3=-1.0),
             MissionItem(command=16, frame=3, latitude_deg=-35.37, longitude_deg=149.17, altitude_m=100.0))
    return Mission(items=items, home=home_item(-35.363262, 149.165237, 584.0), flavour="ardupilot")


class HidingParams(ParamServer):
    """A firmware without some of the names: PARAM_REQUEST_READ of one is not answered, and its list has none."""

    hidden: tuple[str, ...] = ("WP_LOITER_RAD",)

    def names(self) -> list[str]:
        return [n for n in super().names() if n not in self.hidden]


class HidingVehicle(SimVehicle):
    """A vehicle serving :class:`HidingParams`."""

    def __init__(self, *args, **kw) -> None:
        super().__init__(*args, **kw)
        self.param_server = HidingParams(self)


class OldNamesParams(ParamServer):
    """ArduPlane before 4.5: ARSPD_FBW_MIN and TRIM_ARSPD_CM (cm/s) where 4.5 has AIRSPEED_MIN, AIRSPEED_CRUISE."""

    renamed = {"AIRSPEED_MIN": "ARSPD_FBW_MIN", "AIRSPEED_CRUISE": "TRIM_ARSPD_CM"}

    def names(self) -> list[str]:
        return [self.renamed.get(n, n) for n in super().names()]

    def send(self, k: int, *, index: int | None = None) -> None:
        names = self.names()
        current, scale = PARAM_ALIASES.get(names[k], (names[k], 1.0))
        value = getattr(self.vehicle.params, SITL_ALIASES.get(current, current)) / scale
        self.vehicle._send(self.vehicle.mav.param_value_send, names[k].encode(), value, 9, len(names),
                           k if index is None else index)


class OldNamesVehicle(SimVehicle):
    """A vehicle serving :class:`OldNamesParams`."""

    def __init__(self, *args, **kw) -> None:
        super().__init__(*args, **kw)
        self.param_server = OldNamesParams(self)


class NoParamsVehicle(SimVehicle):
    """A mission server with no parameter protocol: every PARAM_* message is ignored."""

    def _handle(self, msg) -> None:
        if not msg.get_type().startswith("PARAM_"):
            super()._handle(msg)


def _param_value_named(data: bytes) -> str | None:
    """The param_id of a MAVLink 2 PARAM_VALUE datagram (None for anything else)."""
    if mavlink2_id(data) != PARAM_VALUE_ID:
        return None
    payload = data[10:10 + data[1]]          # param_value, param_count, param_index, then param_id[16]
    return payload[8:24].rstrip(b"\x00").decode(errors="replace")


def _dropping(name: str, *, first: int | None = None):
    """A relay ``drop_if`` losing the vehicle's PARAM_VALUEs of ``name`` (by name, in the list, by index):
    the first ``first`` of them, or all."""
    state = {"dropped": 0}

    def drop_if(direction: str, data: bytes) -> bool:
        if direction != "up" or _param_value_named(data) != name or (first is not None and state["dropped"] >= first):
            return False
        state["dropped"] += 1
        return True

    drop_if.state = state
    return drop_if


@contextlib.contextmanager
def _served(params: AutopilotParams, *, drop: float = 0.0, seed: int = 0, drop_if=None, cls=SimVehicle):
    """(link, target, vehicle, relay): a ground station's link to ``cls`` serving ``params`` through a seeded
    lossy relay (the vehicle is the UDP client, as ArduPlane SITL; it sends "up")."""
    gcs_port = free_udp_port()
    relay = LossyRelay(gcs_port, drop=drop, seed=seed, drop_if=drop_if)
    relay.start()
    vehicle = cls(f"udpout:127.0.0.1:{relay.port}", params, speedup=SPEEDUP)
    thread = threading.Thread(target=vehicle.run, daemon=True)
    thread.start()
    try:
        with MavLink(f"udpin:127.0.0.1:{gcs_port}") as link:
            yield link, link.wait_autopilot(timeout_s=HEARTBEAT_WAIT_S), vehicle, relay
    finally:
        vehicle.stop()
        thread.join(5.0)
        relay.stop()


def _check(link, target, planned, *, force: bool):
    """check_vehicle_fits at PATIENCE: (its result, the lines it said, the wall time [s])."""
    said: list[str] = []
    t0 = time.monotonic()
    fit = check_vehicle_fits(link, target, _mission(), planned, force=force, settings=PATIENCE, say=said.append)
    return fit, said, time.monotonic() - t0


def _refusal(link, target, planned) -> str:
    t0 = time.monotonic()
    with pytest.raises(InputError) as exc:
        check_vehicle_fits(link, target, _mission(), planned, force=False, settings=PATIENCE, say=lambda text: None)
    assert time.monotonic() - t0 < CHECK_BUDGET_S
    return str(exc.value)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_a_plan_for_other_parameters_is_refused_through_20_percent_loss(seed):
    """Every seed refuses (the finding: one in three went through), naming each difference; --force goes on
    with a warning for each."""
    vehicle_params = replace(SITL_PLANE, **OTHER)
    with _served(vehicle_params, drop=LOSS, seed=seed) as (link, target, _, relay):
        text = _refusal(link, target, SITL_PLANE)
        for name, value in OTHER.items():
            assert f"{name}: the plan was made for {getattr(SITL_PLANE, name):g}, the vehicle has {value:g}" in text
        assert "the vehicle will not fly this mission as planned" in text and "--force" in text
        assert "could not all be checked" not in text           # nothing lost beyond the patience
        fit, said, _ = _check(link, target, SITL_PLANE, force=True)
        assert relay.counts["dropped"] > 0
    assert fit["checked"] and len(fit["differences"]) == len(OTHER) and fit["unread"] == {}
    assert [line for line in said if line.startswith("warning (--force): ")] == \
        [f"warning (--force): {d}" for d in fit["differences"]]
    assert set(PLAN_PARAMS) <= set(fit["parameters"]) and fit["airspeed_sensor"] == "sitl"


@pytest.mark.parametrize("seed", (1, 2, 3))
def test_matching_parameters_pass_through_20_percent_loss(seed):
    with _served(SITL_PLANE, drop=LOSS, seed=seed) as (link, target, _, relay):
        fit, said, wall_s = _check(link, target, SITL_PLANE, force=False)
        assert relay.counts["dropped"] > 0
    assert fit["checked"] and fit["differences"] == [] and fit["unread"] == {} and said == []
    assert fit["parameters"]["SIM_ARSPD_RATIO"] == pytest.approx(1.99) and fit["airspeed_sensor"] == "sitl"
    assert {n: fit["parameters"][n] for n in PLAN_PARAMS} == pytest.approx({n: getattr(SITL_PLANE, n)
                                                                            for n in PLAN_PARAMS})
    assert wall_s < CHECK_BUDGET_S


def test_a_first_request_unanswered_twice_is_asked_again():
    """The finding's mechanism: the first parameter's first two answers lost no longer mean "no parameters"."""
    drop_if = _dropping("AIRSPEED_MIN", first=2)
    with _served(replace(SITL_PLANE, **OTHER), drop_if=drop_if) as (link, target, _, _relay):
        text = _refusal(link, target, SITL_PLANE)
    assert drop_if.state["dropped"] == 2
    assert "AIRSPEED_MAX: the plan was made for 30, the vehicle has 25" in text


@pytest.mark.slow
def test_a_parameter_lost_beyond_the_patience_is_refused_naming_it():
    """Every answer naming TECS_SINK_MAX lost (by name, in the list, by index): unread, so refused; --force
    goes on with a warning that names it."""
    drop_if = _dropping("TECS_SINK_MAX")
    with _served(SITL_PLANE, drop_if=drop_if) as (link, target, _, _relay):
        text = _refusal(link, target, SITL_PLANE)
        fit, said, _ = _check(link, target, SITL_PLANE, force=True)
    assert "the vehicle's parameters could not all be checked against the plan's — TECS_SINK_MAX: no answer to " \
           "9 requests by name of 0.1 s each, and 1 of its" in text
    assert "a longer --timeout, more --retries" in text and "--force" in text
    assert list(fit["unread"]) == ["TECS_SINK_MAX"] and fit["differences"] == []
    assert any(line.startswith("warning (--force): TECS_SINK_MAX not checked: no answer") for line in said), said


@pytest.mark.slow
@pytest.mark.parametrize("seed", (1, 2))
def test_a_parameter_the_vehicle_does_not_have_is_refused_naming_it(seed):
    """Unanswered by name is ambiguous (ArduPilot does not answer a name it lacks); the complete list, read
    through the loss, settles it.  Through ``uavplan.app.vehicle_link.vehicle_check``, with the upload's
    --timeout/--retries."""
    args = argparse.Namespace(timeout=PATIENCE.timeout_s, retries=PATIENCE.retries, force=False, target_system=None,
                              target_component=None)
    with _served(SITL_PLANE, drop=LOSS, seed=seed, cls=HidingVehicle) as (link, target, vehicle, _relay):
        n_served = len(vehicle._param_names())
        with pytest.raises(InputError) as exc:
            vehicle_check(args, link, HEARTBEAT_WAIT_S, _mission(), SITL_PLANE)
        args.force = True
        fit = vehicle_check(args, link, HEARTBEAT_WAIT_S, _mission(), SITL_PLANE)
    assert f"WP_LOITER_RAD: the vehicle does not have it (not in its complete list of {n_served} parameters)" \
        in str(exc.value) and "--force" in str(exc.value)
    assert list(fit["unread"]) == ["WP_LOITER_RAD"] and fit["checked"]


def test_older_parameter_names_are_read_in_the_current_units():
    """A vehicle before ArduPilot 4.5: ARSPD_FBW_MIN, TRIM_ARSPD_CM (cm/s) for AIRSPEED_MIN, AIRSPEED_CRUISE."""
    with _served(SITL_PLANE, drop=LOSS, seed=4, cls=OldNamesVehicle) as (link, target, _, _relay):
        fit, said, _ = _check(link, target, SITL_PLANE, force=False)
    assert fit["differences"] == [] and fit["unread"] == {} and said == []
    assert fit["parameters"]["AIRSPEED_MIN"] == pytest.approx(SITL_PLANE.AIRSPEED_MIN)
    assert fit["parameters"]["AIRSPEED_CRUISE"] == pytest.approx(SITL_PLANE.AIRSPEED_CRUISE)


@pytest.fixture
def mavsdk_vehicle():
    v = MavsdkVehicle(timeout_s=0.1)
    yield v
    v.close()


def test_mavsdk_mission_server_without_parameters_is_noted_not_refused(mavsdk_vehicle):
    """MAVSDK's server answers each PARAM_REQUEST_READ with PARAM_ERROR (does not exist) and no PARAM_VALUE."""
    said: list[str] = []
    with MavLink(f"udpout:127.0.0.1:{mavsdk_vehicle.port}") as link:
        target = link.wait_autopilot(timeout_s=HEARTBEAT_WAIT_S)
        fit = check_vehicle_fits(link, target, _mission(), replace(SITL_PLANE, **OTHER), force=False,
                                 settings=PATIENCE, say=said.append)
    assert fit["checked"] is False and fit["airspeed_sensor"] is None
    assert len(said) == 1 and "a mission server without parameters" in said[0]


def test_a_vehicle_silent_to_parameter_requests_is_noted_after_the_whole_patience():
    with _served(SITL_PLANE, cls=NoParamsVehicle) as (link, target, _, _relay):
        fit, said, wall_s = _check(link, target, replace(SITL_PLANE, **OTHER), force=False)
    assert fit["checked"] is False and len(said) == 1 and "sent no parameter (PARAM_VALUE" in said[0]
    patience_s = PATIENCE.timeout_s * (PATIENCE.retries + 1)
    assert patience_s <= wall_s < 3 * patience_s + 5.0      # the whole patience, not the default's (13.5 s)


@pytest.mark.slow
@pytest.mark.parametrize("seed", (1, 3))
def test_a_plan_for_sitls_pitot_on_a_real_pitot_is_refused(seed):
    """The vehicle has no SIM_ARSPD_RATIO (known from its complete list): a real pitot, not the SITL one the
    plan's timing assumed.  (Were SIM_ARSPD_RATIO's list entry lost beyond the patience, the sensor would be
    unknown, not calibrated — a parameter lost beyond the patience, which the test above covers.)"""
    with _served(REAL_PLANE, drop=LOSS, seed=seed) as (link, target, _, _relay):
        text = _refusal(link, target, SITL_PLANE)
        fit, _, _ = _check(link, target, SITL_PLANE, force=True)
    assert "airspeed sensor: the plan was made for ArduPilot SITL's simulated pitot" in text
    assert "the vehicle has a real, calibrated pitot, which reads EAS (it has no SIM_ARSPD_RATIO)" in text
    assert "uavplan plan --params FILE" in text
    assert fit["airspeed_sensor"] == "calibrated" and "SIM_ARSPD_RATIO" not in fit["parameters"]


@pytest.mark.parametrize("seed", (1, 2))
def test_a_plan_for_a_real_pitot_on_sitl_is_refused(seed):
    """The vehicle shows SIM_ARSPD_RATIO 1.99: SITL's pitot, and a true ratio other than the plan's 2."""
    with _served(SITL_PLANE, drop=LOSS, seed=seed) as (link, target, _, _relay):
        text = _refusal(link, target, REAL_PLANE)
    assert "airspeed sensor: the plan was made for a real, calibrated pitot, which reads EAS (PERF_ARSPD_EAS2TAS = 0)" \
           ", the vehicle has ArduPilot SITL's simulated pitot, which reads EAS / EAS2TAS (it shows " \
           "SIM_ARSPD_RATIO = 1.99)" in text
    assert "SIM_ARSPD_RATIO: the plan was made for a pitot of true ratio PERF_ARSPD_RATIO = 2, the vehicle (SITL) " \
           "has 1.99" in text
    assert "uavplan plan --params FILE" in text


def test_a_sitl_pitot_ratio_other_than_the_plans_is_refused():
    with _served(replace(SITL_PLANE, PERF_ARSPD_RATIO=1.9)) as (link, target, _, _relay):
        text = _refusal(link, target, SITL_PLANE)
    assert "SIM_ARSPD_RATIO: the plan was made for a pitot of true ratio PERF_ARSPD_RATIO = 1.99, the vehicle " \
           "(SITL) has 1.9" in text and "airspeed sensor:" not in text


def test_a_plan_for_a_real_pitot_on_a_real_vehicle_passes_without_the_whole_list():
    """Where SIM_ARSPD_RATIO's absence would not change the verdict, the vehicle's list (long over a telemetry
    radio) is not read for it: the sensor stays unknown, the check passes."""
    with _served(REAL_PLANE, drop=LOSS, seed=5) as (link, target, _, _relay):
        fit, said, _ = _check(link, target, REAL_PLANE, force=False)
    assert fit["checked"] and fit["differences"] == [] and fit["unread"] == {} and said == []
    assert fit["airspeed_sensor"] is None


@pytest.mark.slow
def test_sim_vehicle_serves_ardupilot_names_only():
    """No PERF_* name (no vehicle has one); SIM_ARSPD_RATIO exactly when it simulates SITL's pitot; a name it
    does not have gets no answer; PARAM_SET of SIM_ARSPD_RATIO sets the model's PERF_ARSPD_RATIO."""
    with _served(REAL_PLANE) as (link, target, vehicle, _relay):
        assert not any(n.startswith(("PERF_", "SIM_")) for n in vehicle._param_names())
        got = read_vehicle_params(link, target, ("AIRSPEED_MAX", "PERF_TKOFF_ACCEL"), settings=PATIENCE)
        assert got.values == {"AIRSPEED_MAX": REAL_PLANE.AIRSPEED_MAX} and "PERF_TKOFF_ACCEL" in got.absent
    with _served(SITL_PLANE) as (link, target, vehicle, _relay):
        assert [n for n in vehicle._param_names() if n.startswith(("PERF_", "SIM_"))] == ["SIM_ARSPD_RATIO",
                                                                                  "SIM_BATT_VOLTAGE"]
        link.mav.param_set_send(target.system, target.component, b"SIM_ARSPD_RATIO", 1.95, 9)
        echo = link.recv(["PARAM_VALUE"], 5.0)
        assert echo.param_id == "SIM_ARSPD_RATIO" and echo.param_value == pytest.approx(1.95)
        assert vehicle.params.PERF_ARSPD_RATIO == pytest.approx(1.95)


def test_a_plan_for_another_battery_or_a_failsafe_that_is_off_is_refused_naming_the_parameter():
    """The battery budget was made for one capacity, and its reserve for a failsafe that acts: a vehicle with
    another BATT_CAPACITY, or with BATT_FS_LOW_ACT 0 under a reserve of BATT_LOW_MAH, is refused (a real vehicle
    side over UDP: sim-vehicle serves BATT_* as ArduPlane names them)."""
    with _served(replace(SITL_PLANE, BATT_CAPACITY=5000.0), drop=0.0, seed=1) as (link, target, _, relay):
        text = _refusal(link, target, SITL_PLANE)
    assert (f"BATT_CAPACITY: the plan was made for {SITL_PLANE.BATT_CAPACITY:g}, the vehicle has 5000 (another "
            "battery") in text
    relies = replace(SITL_PLANE, BATT_LOW_MAH=700.0)
    with _served(relies, drop=0.0, seed=1) as (link, target, _, relay):
        text = _refusal(link, target, relies)
        fit, said, _ = _check(link, target, replace(relies, BATT_FS_LOW_ACT=1.0), force=True)
    assert "BATT_FS_LOW_ACT: 0, the battery failsafe is off, while the plan's reserve is BATT_LOW_MAH = 700 mAh" in text
    assert any("BATT_FS_LOW_ACT: the plan was made for 1, the vehicle has 0" in d for d in fit["differences"])
    with _served(replace(relies, BATT_FS_LOW_ACT=1.0), drop=0.0, seed=1) as (link, target, _, relay):
        fit, said, _ = _check(link, target, replace(relies, BATT_FS_LOW_ACT=1.0), force=False)
    assert fit["differences"] == [] and fit["parameters"]["BATT_LOW_MAH"] == 700.0
