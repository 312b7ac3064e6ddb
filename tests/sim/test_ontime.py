"""fly --on-time's speed law without sockets: each edge in milliseconds (on time, late and early launches, the
clamp and its note, the band's floor, a wind step, lost link / out of AUTO, the control period, a refused
command) — the mission is a plan of examples/small_uav.toml (made once, in memory), its clock the
simulator's flight of it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mission_io.export import make_export
from sim.ontime import ON_TIME_OVERSHOOT_M_S, OnTimeLaw, Telemetry, WindEstimate, timed_mission
from uavplan.arduplane.envelope import command_band_m_s, flight_envelope
from uavplan.arduplane.tecs import eas2tas
from uavplan.model.scenario import load_scenario
from uavplan.model.vehicle import params_for
from uavplan.model.weather import Air
from uavplan.optimise.planner import plan_scenario
from uavplan.optimise.result import read_result

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "small_uav.toml"


@pytest.fixture(scope="module")
def plan():
    sc = load_scenario(EXAMPLE)
    p = params_for(sc)
    exp = make_export(read_result(plan_scenario(sc, params=p).doc), params=p)
    tm = timed_mission(exp.mission, sc.frame, p, exp.schedule, sc.weather.air())
    return sc, p, tm


def _law(plan, **kw):
    sc, p, tm = plan
    return OnTimeLaw(mission=tm, params=p, air=sc.weather.air(),
                     speed_band_m_s=command_band_m_s(sc, flight_envelope(sc, p)),
                     service_s=sc.time.slots * sc.time.slot_s, **kw)


def _on_plan(plan, k_timed: int = 6, *, late_s: float = 0.0, wind=(0.0, 0.0), auto=True, at=0.5):
    """Telemetry on the calm flight ``at`` of the way along the leg into the k-th timed waypoint, ``late_s``
    behind the plan's clock (t_launch 0), in an estimated ``wind``."""
    sc, p, tm = plan
    seq = tm.timed[k_timed]
    idx = np.flatnonzero(tm.calm.seq == seq)
    i = idx[int(at * (len(idx) - 1))]
    pos = tm.calm.pos_local_m[i]
    t = float(tm.calm.t_s[i]) + tm.after_launch_s[seq] - tm.calm_arrival_s[seq] + late_s
    return Telemetry(t_s=t, pos_m=pos, eas_m_s=float(tm.calm.airspeed_m_s[i]),
                     alt_amsl_m=sc.origin.alt_amsl_m + float(pos[2]), seq=seq, auto_armed=auto,
                     wind_en_m_s=np.asarray(wind, dtype=float))


def _band(plan, tel):
    """The law's band in service [EAS]: down to the legs' command floor (the plan's floor less the corner cut, the
    plan's legs 0.3 m/s above it) but TECS's overshoot above AIRSPEED_MIN, up to the scenario's ceiling less it."""
    sc, p, _ = plan
    ratio = eas2tas(p, tel.alt_amsl_m, sc.weather.air())
    lo, hi = command_band_m_s(sc, flight_envelope(sc, p))
    return max(p.AIRSPEED_MIN + ON_TIME_OVERSHOOT_M_S, lo / ratio), (hi - ON_TIME_OVERSHOOT_M_S) / ratio


def test_on_time_in_the_forecast_wind_the_missions_commands_stand(plan):
    law = _law(plan)
    for k in (3, 6, 12, 20):
        assert law.step(_on_plan(plan, k), 0.0) is None
        law.last_decision_s = -1e9
    assert law.last_cmd_m_s is None


@pytest.mark.parametrize("late_s", [4.0, -4.0])
def test_a_late_launch_flies_faster_and_an_early_one_slower(plan, late_s):
    law = _law(plan)
    tel = _on_plan(plan, late_s=late_s)
    cmd = law.step(tel, 0.0)
    assert cmd is not None and cmd.late_s == pytest.approx(late_s, abs=0.5)
    assert (cmd.eas_m_s > cmd.plan_eas_m_s) == (late_s > 0)
    lo, hi = _band(plan, tel)
    assert lo <= cmd.eas_m_s <= hi and law.last_cmd_m_s == cmd.eas_m_s


def test_far_off_the_command_is_clamped_to_the_band_and_said_once(plan):
    law = _law(plan)
    for late_s, edge in ((60.0, 1), (-60.0, 0)):
        law = _law(plan)
        tel = _on_plan(plan, 15, late_s=late_s)                   # well inside the service: the band applies
        cmd = law.step(tel, 0.0)
        lo, hi = _band(plan, tel)
        assert cmd.eas_m_s == pytest.approx((lo, hi)[edge])       # the band's ceiling, or its floor
        assert (cmd.required_eas_m_s > hi) if edge else (cmd.required_eas_m_s < lo)
        for dt in range(1, 13):                                    # pinned there for 12 s more
            t2 = Telemetry(**{**tel.__dict__, "t_s": tel.t_s + dt})
            law.step(t2, 0.0)
        assert len(law.notes) == 1 and ("late" if edge else "early") in law.notes[0]
        assert "beyond what the speed range recovers" in law.notes[0]


def test_a_headwind_off_the_forecast_is_flown_against_at_once(plan):
    """Just out of the deadband (0.6 s late), the estimated wind 4 m/s against the leg (the forecast: calm): a
    faster command than the same lateness in the forecast wind — the wind is compensated as it is found, not
    once it has made the aircraft late; a tailwind: slower (the airspeed it asks for; the plan's legs fly at the
    floor, so what is sent is the band's floor)."""
    sc, p, tm = plan
    tel = _on_plan(plan, 12, late_s=0.6)
    leg = tm.nav[tm.nav_index[tel.seq]][1][:2] - tel.pos_m[:2]
    u = leg / np.linalg.norm(leg)
    calm = _law(plan).step(tel, 0.0)
    for sign in (-1.0, 1.0):
        cmd = _law(plan).step(_on_plan(plan, 12, late_s=0.6, wind=sign * 4.0 * u), 0.0)
        assert cmd is not None and cmd.late_s == pytest.approx(calm.late_s)
        if sign < 0:
            assert cmd.eas_m_s > calm.eas_m_s + 2.0, (sign, cmd)
        else:
            assert cmd.required_eas_m_s < calm.required_eas_m_s - 2.0, (sign, cmd)
            assert cmd.eas_m_s == pytest.approx(_band(plan, tel)[0]) and cmd.eas_m_s <= calm.eas_m_s


def test_out_of_auto_or_unarmed_nothing_is_commanded_and_the_period_is_kept(plan):
    law = _law(plan)
    assert law.step(_on_plan(plan, late_s=5.0, auto=False), 0.0) is None        # a lost link / mode change
    tel = _on_plan(plan, late_s=5.0)
    assert law.step(tel, 0.0) is not None
    assert law.step(Telemetry(**{**tel.__dict__, "t_s": tel.t_s + 0.5}), 0.0) is None   # within the period
    # the same decision a second later (as late: the launch 1 s later too) is not sent again; after a refusal it is
    again = Telemetry(**{**tel.__dict__, "t_s": tel.t_s + 1.0})
    assert law.step(again, 1.0) is None
    law.refused()
    assert law.step(Telemetry(**{**tel.__dict__, "t_s": tel.t_s + 2.0}), 2.0) is not None


def test_the_takeoff_and_after_the_service_are_left_alone(plan):
    sc, p, tm = plan
    law = _law(plan)
    tel = _on_plan(plan, late_s=10.0)
    assert law.step(Telemetry(**{**tel.__dict__, "seq": 1}), 0.0) is None             # NAV_TAKEOFF
    home = tm.items[-1][0]                                     # the NAV_RETURN_TO_LAUNCH after the service
    assert law.step(Telemetry(**{**tel.__dict__, "seq": home, "t_s": tel.t_s + 5}), 0.0) is None
    beyond = [s for s in tm.nav_index if tm.nav_index[s] > tm.nav_index[tm.timed[-1]]]   # straight on after it
    for seq in beyond:
        assert law.step(Telemetry(**{**tel.__dict__, "seq": seq, "t_s": tel.t_s + 10}), 0.0) is None


def test_the_wind_estimate_is_ground_minus_air_velocity_filtered():
    """Flying north at 20 m/s EAS (sea level: TAS 20) over the ground at 23 m/s north, 2 east: a wind of (2, 3),
    reached at the filter's rate (1 - (1 - 0.03)^n)."""
    from uavplan.model.vehicle import AutopilotParams

    p = AutopilotParams()
    est = WindEstimate(params=p, air=Air())
    for _ in range(200):
        est.update(20.0, 0.0, (23.0, 2.0), 0.0)
    tas = 20.0 * eas2tas(p, 0.0, Air())                       # the pitot's calibration: within 0.1 % of 20
    assert tas == pytest.approx(20.0, rel=1e-3)
    assert est.wind_en_m_s == pytest.approx([2.0 * (1 - 0.97 ** 200), (23.0 - tas) * (1 - 0.97 ** 200)], rel=1e-9)
    before = est.wind_en_m_s.copy()
    est.update(2.0, 0.0, (23.0, 2.0), 0.0)                     # on the runway: no estimate
    assert np.array_equal(est.wind_en_m_s, before)
