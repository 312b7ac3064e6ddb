"""The battery cores without I/O: sim-vehicle's battery as ArduPlane's monitor and failsafe report and act, and
fly's watch of it (running ahead of the plan, the charge home, the bingo point) — against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.battery import SimBattery
from sim.bingo import BatteryWatch
from uavplan.model.vehicle import SITL_AIRFRAME, AutopilotParams
from uavplan.model.weather import Air

SITL = AutopilotParams(**SITL_AIRFRAME)


def _sitl_amps(eas: float) -> float:
    """SIM_Plane.cpp's current at the polar's level-flight throttle (by hand)."""
    q = 0.5 * 1.225 * eas * eas
    thr = (0.04401 * q + 75.19 / q) / (2.0 * 9.80665 / 0.7)
    return 50.0 * thr * thr * (12.6 - 0.7 * thr) / 12.6


def test_sim_battery_integrates_the_models_current_times_the_drain():
    for drain in (1.0, 1.3):
        b = SimBattery(SITL, drain=drain)
        for k in range(601):                                 # ten minutes at 22 m/s, updated every second
            b.update(float(k), drawing=True, eas_m_s=22.0, tas_m_s=22.0)
        assert b.consumed_mah == pytest.approx(_sitl_amps(22.0) * drain * 600 / 3.6, rel=1e-9)
        assert b.remaining_pct == int(100 * (3300 - b.consumed_mah) / 3300)


def test_sim_battery_draws_nothing_on_the_ground_and_full_throttle_on_the_takeoff():
    b = SimBattery(SITL)
    b.update(0.0, drawing=False)
    b.update(50.0, drawing=True, full_throttle=True)         # 50 s armed on the ground: nothing drawn
    assert b.consumed_mah == 0.0
    b.update(60.0, drawing=False)                            # 10 s of takeoff at full throttle: 47.2 A
    assert b.consumed_mah == pytest.approx(50.0 * 11.9 / 12.6 * 10 / 3.6, rel=1e-9)
    assert b.voltage_v == pytest.approx(12.6)


def test_the_failsafe_triggers_once_below_its_threshold_and_takes_its_action():
    p = AutopilotParams(**{**SITL_AIRFRAME, "BATT_CAPACITY": 1000.0, "BATT_LOW_MAH": 300.0, "BATT_CRT_MAH": 100.0,
                           "BATT_FS_LOW_ACT": 1.0, "BATT_FS_CRT_ACT": 2.0})
    b = SimBattery(p)
    seen = []
    for k in range(4000):
        which = b.update(float(k), drawing=True, eas_m_s=20.0, tas_m_s=20.0)
        if which:
            seen.append((which, round(b.remaining_mah)))
    assert [w for w, _ in seen] == ["low", "critical"]
    assert 290 <= seen[0][1] <= 300 and 90 <= seen[1][1] <= 100     # within one second's draw of the threshold
    assert b.action("low") == "RTL" and b.action("critical") == "land"
    assert b.status_text("low").startswith("Battery 1 is low 1")


def test_the_charge_home_is_distance_over_ground_speed_times_the_cruise_current():
    """4 km from home at 22 m/s against a 5 m/s headwind: 4000 / 17 s at the level-flight current, +10 %."""
    p = AutopilotParams(**SITL_AIRFRAME, AIRSPEED_CRUISE=22.0, RTL_ALTITUDE=0.0)
    air = Air(layers=((0.0, 5.0, 0.0),))                   # blowing east: a headwind for a flight home westwards
    w = BatteryWatch(params=p, capacity_mah=3300.0, reserve_mah=660.0, plan_t_s=np.array([0.0, 1000.0]),
                     plan_mah=np.array([0.0, 1000.0]), home_m=np.zeros(3), air=air)
    home = w.home_mah(np.array([4000.0, 0.0, 100.0]))
    assert home == pytest.approx(_sitl_amps(22.0) * 4000.0 / 17.0 / 3.6 * 1.1, rel=1e-3)
    assert w.home_mah(np.array([0.0, 4000.0, 100.0])) == pytest.approx(
        _sitl_amps(22.0) * 4000.0 / math.sqrt(22.0 ** 2 - 25.0) / 3.6 * 1.1, rel=1e-3)     # a crosswind
    assert w.home_mah(np.array([4000.0, 0.0, 100.0]), 1.3) == pytest.approx(1.3 * home)


def test_running_ahead_is_warned_once_then_bingo_when_the_margin_is_gone():
    """The plan draws 1 mAh/s; the battery 1.3: the warning when 10 % ahead (and 33 mAh), bingo when the charge
    left less the charge home reaches the reserve, the drain measured."""
    p = AutopilotParams(**SITL_AIRFRAME, RTL_ALTITUDE=0.0)
    w = BatteryWatch(params=p, capacity_mah=3300.0, reserve_mah=660.0, plan_t_s=np.array([0.0, 5000.0]),
                     plan_mah=np.array([0.0, 5000.0]), home_m=np.zeros(3))
    said = []
    t_ahead = t_bingo = None
    for k in range(0, 3000):
        reading, lines = w.step(float(k), 1.3 * k, np.array([3000.0, 0.0, 100.0]))
        for line in lines:
            said.append(line)
            if line.startswith("battery:"):
                t_ahead = k
            if line.startswith("BINGO"):
                t_bingo = k
                break
        if t_bingo is not None:
            break
    assert t_ahead is not None and t_bingo is not None and t_ahead < t_bingo
    assert 1.3 * t_ahead - t_ahead == pytest.approx(max(0.1 * t_ahead, 33.0), abs=1.0)
    assert reading.drain_ratio == pytest.approx(1.3, rel=1e-6)
    home = _sitl_amps(22.0) * 3000.0 / 22.0 / 3.6 * 1.1 * 1.3
    assert 3300.0 - 1.3 * t_bingo - home - 660.0 == pytest.approx(0.0, abs=2.0)
    assert sum(line.startswith("BINGO") for line in said) == 1


def test_a_flight_faster_than_planned_is_not_a_weak_battery():
    """The drain that scales the charge home is the battery's against the model along the flight *as flown*: a
    flight drawing 1.3 x the plan because it flies faster (the model says so too) keeps a drain of 1; a battery
    drawing 1.3 x the model for the same flight gets 1.3."""
    p = AutopilotParams(**SITL_AIRFRAME, RTL_ALTITUDE=0.0)

    def watch():
        return BatteryWatch(params=p, capacity_mah=3300.0, reserve_mah=660.0, plan_t_s=np.array([0.0, 5000.0]),
                            plan_mah=np.array([0.0, 5000.0]), home_m=np.zeros(3))

    fast, weak = watch(), watch()
    model_a = 1.3 * 3.6            # the model's current for the flight as flown: 1.3 mAh/s
    for k in range(200):
        fast_reading, _ = fast.step(float(k), 1.3 * k, np.array([3000.0, 0.0, 100.0]), model_a)
        weak_reading, _ = weak.step(float(k), 1.69 * k, np.array([3000.0, 0.0, 100.0]), model_a)
    assert fast_reading.drain_ratio == pytest.approx(1.0)
    assert weak_reading.drain_ratio == pytest.approx(1.3, rel=1e-6)
    assert weak_reading.home_mah == pytest.approx(1.3 * fast_reading.home_mah, rel=1e-6)
