"""The endurance budget: the energy model's current along a flight against closed forms, the phases of a
mission, the reserve the vehicle's failsafe keeps, and plans the battery cannot fly refused."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from uavplan.arduplane.endurance import battery_refusal, flight_endurance, reserve_of
from uavplan.arduplane.energy import track_current_a
from uavplan.model.vehicle import SITL_AIRFRAME, AutopilotParams, with_sitl_sensor

RHO0 = 1.225
G = 9.80665


def _level_track(eas_m_s: float, duration_s: float, *, alt_m: float = 0.0, bank_deg: float = 0.0, climb_m_s=0.0,
                 dt_s: float = 0.5):
    t = np.arange(0.0, duration_s + dt_s / 2, dt_s)
    z = alt_m + climb_m_s * t
    return SimpleNamespace(t_s=t, airspeed_m_s=np.full(t.shape, eas_m_s), bank_deg=np.full(t.shape, bank_deg),
                           climb_m_s=np.full(t.shape, climb_m_s), pos_local_m=np.column_stack([0 * t, 0 * t, z]),
                           seq=np.full(t.shape, 3), nav_started_t_s={3: 0.0})


SITL = AutopilotParams(**SITL_AIRFRAME)


@pytest.mark.parametrize("eas", [14.0, 18.0, 22.0, 26.0])
@pytest.mark.parametrize("bank", [0.0, 30.0])
def test_sitl_planes_current_in_level_flight_is_the_closed_form(eas, bank):
    """SIM_Plane.cpp's current at the polar's throttle, by hand: T = CdA q + K n^2 / q, thr = T / (m g / 0.7),
    I = 50 thr^2 (12.6 - 0.7 thr) / 12.6."""
    q = 0.5 * RHO0 * eas * eas
    n = 1.0 / math.cos(math.radians(bank))
    thr = (0.04401 * q + 75.19 * n * n / q) / (2.0 * G / 0.7)
    amps = 50.0 * thr * thr * (12.6 - 0.7 * thr) / 12.6
    got = track_current_a(_level_track(eas, 10.0, bank_deg=bank), SITL)
    assert got == pytest.approx(np.full(got.shape, amps), rel=1e-3)


def test_a_propeller_airframes_current_is_shaft_power_over_efficiency():
    """(T TAS / eta + P_avionics) / V, at 3 km where TAS = EAS sqrt(rho0 / rho) (ISA: rho 0.9093 kg/m^3)."""
    p = AutopilotParams()
    eas, alt = 30.0, 3000.0
    q = 0.5 * RHO0 * eas * eas
    thrust = p.PERF_CD0_AREA_M2 * q + p.PERF_INDUCED_N_PA / q
    tas = eas * math.sqrt(RHO0 / 0.90925)
    amps = (thrust * tas / p.PERF_PROP_EFF + p.PERF_AVIONICS_W) / p.PERF_BATT_VOLTAGE
    got = track_current_a(_level_track(eas, 10.0, alt_m=alt), p)
    assert got == pytest.approx(np.full(got.shape, amps), rel=2e-3)


def test_climbing_costs_the_potential_energy_over_the_efficiency():
    """A steady climb at 3 m/s adds m g climb / TAS of thrust: m g climb / eta of electrical power."""
    p = AutopilotParams()
    level = track_current_a(_level_track(25.0, 20.0), p)
    climb = track_current_a(_level_track(25.0, 20.0, climb_m_s=3.0), p)
    extra_w = (climb[5] - level[5]) * p.PERF_BATT_VOLTAGE
    assert extra_w == pytest.approx(p.PERF_MASS_KG * G * 3.0 / p.PERF_PROP_EFF, rel=0.01)   # TAS ~ EAS near 0 m


def test_the_budget_integrates_the_current_and_splits_it_by_phase():
    """An hour at a constant current draws current x 1000 mAh; the phases add up to the whole."""
    p = AutopilotParams()
    track = _level_track(25.0, 3600.0, alt_m=100.0)
    amps = float(track_current_a(track, p)[0])
    items = [(1, SimpleNamespace(command=22), None), (3, SimpleNamespace(command=16), None)]
    b = flight_endurance(track, items, p, lead_s=600.0, service_s=1200.0, radio_t_s=[0.0], radio_w=[2.0])
    radio_a = 2.0 / p.PERF_RADIO_EFF / p.PERF_BATT_VOLTAGE
    assert b.consumed_mah == pytest.approx(amps * 1000.0 + radio_a * 1000.0 * 1200.0 / 3600.0, rel=1e-3)
    assert b.radio_mah == pytest.approx(radio_a * 1000.0 / 3.0, rel=1e-3)
    phases = b.phase_mah()
    assert sum(phases.values()) == pytest.approx(b.consumed_mah, rel=1e-9)
    assert b.phases_s["service"] == (600.0, 1800.0)
    assert b.margin_mah == pytest.approx(p.BATT_CAPACITY * 0.8 - b.consumed_mah)


def test_the_reserve_is_the_failsafes_threshold_else_a_stated_share():
    p = AutopilotParams(BATT_CAPACITY=5000.0)
    assert reserve_of(p)[0] == pytest.approx(1000.0) and "20 %" in reserve_of(p)[1]
    assert reserve_of(replace(p, BATT_LOW_MAH=800.0, BATT_CRT_MAH=400.0)) == (800.0, pytest.approx(
        "BATT_LOW_MAH, the battery failsafe's threshold"))
    assert reserve_of(replace(p, BATT_CRT_MAH=600.0))[0] == 600.0
    assert reserve_of(p, 1234.0) == (1234.0, "[battery] reserve_mah")


def test_a_sitl_vehicle_is_sitls_plane_and_battery():
    sitl = with_sitl_sensor({})
    assert sitl["BATT_CAPACITY"] == 3300.0 and sitl["PERF_PROP_EFF"] == 0.0 and sitl["PERF_BATT_VOLTAGE"] == 12.6
    assert with_sitl_sensor({"BATT_CAPACITY": 5000.0})["BATT_CAPACITY"] == 5000.0


def test_a_refusal_names_the_battery_what_it_needs_and_what_it_has():
    p = AutopilotParams(BATT_CAPACITY=1000.0)
    items = [(1, SimpleNamespace(command=22), None)]
    b = flight_endurance(_level_track(25.0, 3600.0), items, p, lead_s=0.0, service_s=600.0)
    msg = battery_refusal(b)
    assert msg.startswith("battery: the flight needs") and "more than the battery holds" in msg
    fits = flight_endurance(_level_track(25.0, 3600.0), items, replace(p, BATT_CAPACITY=b.consumed_mah * 1.1),
                            lead_s=0.0, service_s=600.0)
    assert "fits only without the reserve" in battery_refusal(fits)
    roomy = flight_endurance(_level_track(25.0, 3600.0), items, replace(p, BATT_CAPACITY=b.consumed_mah * 2),
                             lead_s=0.0, service_s=600.0)
    assert battery_refusal(roomy) is None


@pytest.mark.slow
@pytest.mark.parametrize("capacity, fragment", [(10000, "more than the battery holds"),
                                                (13000, "fits only without the reserve")])
def test_plan_refuses_a_flight_the_battery_cannot_bring_home(tmp_path, capsys, capacity, fragment):
    """The paper preset's sortie draws about 30 500 mAh as optimised for the rate alone and 11 600 planned
    economically (the transit and the flight home at the best-range airspeed, the service's legs capped): with
    less than that, or with it but not its 20 % reserve, `uavplan plan` exits 3 naming the battery and what was
    tried, and writes nothing."""
    from uavplan.app.cli import main

    scen = tmp_path / "s.toml"
    scen.write_text(f"[battery]\ncapacity_mah = {capacity}\n")
    out = tmp_path / "out"
    code = main(["plan", str(scen), "--out", str(out), "--no-check"])
    err = capsys.readouterr().err
    assert code == 3 and not out.exists()
    assert "infeasible: battery: the flight needs" in err and fragment in err, err
    assert "planned economically, nothing fits" in err and "best-range airspeeds" in err and "legs <=" in err


@pytest.mark.slow
def test_a_battery_that_binds_is_spent_where_the_rate_gains_most(tmp_path, monkeypatch):
    """The founders' bar, on a small UAV: examples/small_uav.toml with 1 900 mAh (SITL's plane; its plan as optimised
    for the rate alone draws about 1 620 mAh, over the 1 520 usable).  Planned with the energy, the transit and the
    flight home at the best-range airspeed (17 m/s against RTL's 22: SITL's current rises with the square of the
    throttle) bring the flight to about 1 030 mAh with the *same* guaranteed rate: the service already flies its
    envelope's floor, so the energy costs no dB.  Cut down instead (the rate-alone plan's service shortened until
    the flight fits), the ship goes unserved for the rest of its voyage: a guaranteed minimum of 0."""
    from pathlib import Path

    from uavplan.app.pipeline import BatteryRefusal, run_pipeline
    from uavplan.model.scenario import load_scenario

    example = Path(__file__).resolve().parents[3] / "examples" / "small_uav.toml"
    sc = load_scenario(example).replace(**{"battery.capacity_mah": 1900.0})
    with pytest.raises(BatteryRefusal) as refused:
        run_pipeline(sc, fit_battery=False, check=False)
    blind = refused.value.run
    solves = _counting_solves(monkeypatch)
    run = run_pipeline(sc)
    fit = run.outcome.doc["endurance"]["fit"]
    # the transit's airspeed is the export's: the plan is the one solved for the refused flight, solved once
    assert len(solves) == 1 and fit["service_speed_cap_m_s"] is None
    assert run.outcome.doc["slots"] == blind.outcome.doc["slots"]
    assert fit["limited_by_battery"] and fit["transit_speed_m_s"] < 20.0 and fit["return_speed_m_s"] < 20.0
    assert run.outcome.doc["min_rate_bps_hz"] >= blind.outcome.doc["min_rate_bps_hz"] - 1e-9
    assert run.endurance.margin_mah >= 0 and run.endurance.consumed_mah < 0.8 * blind.endurance.consumed_mah
    assert run.check.passed, run.check.reasons
    assert "the battery, not the radio, limited the plan" in fit["description"]
    # `uavplan export result.json` of the fitted plan is the same mission (the fit's airspeeds are in result.json)
    from mission_io.export import make_export
    from uavplan.optimise.result import read_result

    again = make_export(read_result(run.outcome.doc))
    assert again.mission.wire_items() == run.export.mission.wire_items()


@pytest.mark.slow
def test_a_battery_that_binds_harder_trades_the_services_speed_for_the_rate(monkeypatch):
    """The paper preset with 15 000 mAh: the best-range transit and return are not enough (12 328 mAh, 2 328 over
    the usable 12 000), so the service's legs are capped — the guaranteed rate drops a little (from 10.054) for the
    energy, and the plan fits."""
    from uavplan.app.pipeline import run_pipeline
    from uavplan.model.scenario import Scenario
    from uavplan.optimise.planner import plan_scenario

    sc = Scenario().replace(**{"battery.capacity_mah": 15000.0})
    solves = _counting_solves(monkeypatch)
    run = run_pipeline(sc, check=False)
    fit = run.outcome.doc["endurance"]["fit"]
    assert fit["service_speed_cap_m_s"] is not None and run.endurance.margin_mah >= 0
    assert fit["min_rate_bps_hz"] <= fit["unconstrained_min_rate_bps_hz"] + 1e-9
    assert fit["min_rate_bps_hz"] > 0.99 * fit["unconstrained_min_rate_bps_hz"]
    # one solve for each speed cap tried (and the uncapped plan): the plan exported is the one the fit flew,
    # the same as a fresh solve at its cap
    caps = [c for c, _ in solves]
    assert caps[0] is None and len(caps) == len(set(caps)) == 1 + sum(t.startswith("legs <=") for t in fit["tried"])
    assert fit["service_speed_cap_m_s"] in caps
    fresh = plan_scenario(sc, speed_cap_m_s=fit["service_speed_cap_m_s"]).doc
    assert run.outcome.doc["slots"] == fresh["slots"] and run.outcome.doc["min_rate_bps_hz"] == fresh["min_rate_bps_hz"]


def _counting_solves(monkeypatch) -> list[tuple]:
    """The pipeline's solves from now on: (speed cap, the scenario's slots) of each plan_scenario call."""
    import uavplan.app.pipeline as pipeline

    calls: list[tuple] = []
    solve = pipeline.plan_scenario

    def counted(scenario, **kw):
        calls.append((kw.get("speed_cap_m_s"), scenario.time.slots))
        return solve(scenario, **kw)

    monkeypatch.setattr(pipeline, "plan_scenario", counted)
    return calls


def test_plan_reports_its_budget_and_the_check_the_flown_one(tmp_path, capsys):
    from uavplan.app.cli import main

    out = tmp_path / "out"
    assert main(["plan", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "battery: the flight draws" in text
    doc = json.loads((out / "result.json").read_text())
    e = doc["endurance"]
    assert e["capacity_mah"] == 60000.0 and e["reserve_mah"] == 12000.0
    assert e["margin_mah"] == pytest.approx(e["capacity_mah"] - e["reserve_mah"] - e["consumed_mah"], abs=0.2)
    assert sum(e["phases_mah"].values()) == pytest.approx(e["consumed_mah"], abs=0.5)
    check = json.loads((out / "check.json").read_text())
    assert check["endurance"]["consumed_mah"] == pytest.approx(e["consumed_mah"], rel=1e-6)   # the same flight
    timed = [w for w in check["waypoints"] if w["planned_t_s"] is not None]
    used = [w["consumed_mah"] for w in timed]
    assert len(used) == len(doc["slots"]) + 1 and used == sorted(used)
    assert check["endurance"]["remaining_at_service_start_mah"] > check["endurance"]["remaining_at_return_start_mah"]


def test_a_flight_flown_past_its_reserve_fails_its_check():
    """The paper preset's mission checked against a 32 000 mAh battery: it fits, but not with 20 % in reserve."""
    from mission_io.export import make_export
    from sim.check import run_check
    from uavplan.model.scenario import Scenario
    from uavplan.model.vehicle import params_for
    from uavplan.optimise.planner import plan_scenario
    from uavplan.optimise.result import read_result

    sc = Scenario()
    exp = make_export(read_result(plan_scenario(sc).doc), params=params_for(sc))
    small = sc.replace(**{"battery.capacity_mah": 32000.0})
    result = run_check(exp.mission, small, params_for(small), schedule=exp.schedule)
    assert not result.passed
    reason = next(r for r in result.reasons if r.startswith("battery"))
    assert "the flight flown draws" in reason and "fits only without the reserve" in reason
    assert result.doc["endurance"]["capacity_mah"] == 32000.0 and result.doc["endurance"]["margin_mah"] < 0


@pytest.mark.slow
def test_a_check_without_options_flies_from_the_runway_the_mission_was_exported_for():
    """run_pipeline with no check options (as `uavplan campaign` calls it): the check flies the scenario's launch
    heading, so its flight is the one the battery budget was made of — the same charge to the tenth of a mAh.  (It
    flew north whatever the runway: a campaign's sortie planned 5 mAh inside its battery came home 14 mAh into its
    reserve in its own check.)"""
    from pathlib import Path

    from uavplan.app.pipeline import run_pipeline
    from uavplan.model.scenario import load_scenario

    example = Path(__file__).resolve().parents[3] / "examples" / "small_uav.toml"
    sc = load_scenario(example).replace(**{"flight.launch_heading_deg": 120.0})
    run = run_pipeline(sc)
    assert run.check.doc["options"]["launch_heading_deg"] == 120.0
    assert run.check.doc["endurance"]["consumed_mah"] == pytest.approx(run.endurance.consumed_mah, abs=0.1)
