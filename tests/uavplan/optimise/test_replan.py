"""The re-plan of a service's remainder from a flying vehicle (pure, in memory): examples/small_uav.toml planned, its
ship turning 60 deg and slowing mid-service (as AIS reports), the rest re-planned from the waypoint the vehicle is
committed to — and the joined mission.  Checked against what does not come from the re-plan's own code: the
geodesic dead reckoning of geographiclib, the leg geometry in numpy, the check's evaluation of the nominal path, the
mission checks of ``match_inputs``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic

from mission_io.export import make_export
from mission_io.remainder import join_remainder
from sim.check import match_inputs
from sim.comms import comms_at
from uavplan.arduplane.envelope import flight_envelope
from uavplan.arduplane.mission import MAV_CMD
from uavplan.errors import InfeasibleError
from uavplan.model.channel import link_model
from uavplan.model.rate import ergodic_rate
from uavplan.model.scenario import load_scenario
from uavplan.model.vehicle import params_for
from uavplan.optimise.planner import plan_scenario
from uavplan.optimise.replan import live_scenario, replan_remainder
from uavplan.optimise.result import read_result
from uavplan.optimise.waypoints import turn_chord_m
from uavplan.voyage.ais import AisReport

from ...live_ais import turning_ship

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "small_uav.toml"
T0 = 1_780_000_000
K = 13                      # the vehicle is on the leg into waypoint 13 (t = 130 s), the ship turned at 100 s


@pytest.fixture(scope="module")
def case():
    sc = load_scenario(EXAMPLE)
    params = params_for(sc)
    plan = plan_scenario(sc, params=params)
    wp = read_result(plan.doc).waypoints_m
    _, rows = turning_ship(sc, start_unix_s=T0, turn_at_s=100.0, turn_deg=60.0, slow_to=0.6, mmsi=1)
    heard = [AisReport(mmsi=1, t_unix_s=r[0], lat_deg=r[1], lon_deg=r[2], sog_m_s=r[3], cog_deg=r[4], where="")
             for r in rows if r[0] <= T0 + 124]                   # what has been heard by t = 124 s
    live = live_scenario(sc, heard, start_unix_s=T0)
    used_j = float(sum(s["power_w"] for s in plan.doc["slots"][:K]) * sc.time.slot_s)
    env = flight_envelope(sc, params)
    rp = replan_remainder(sc, live, params, wp, K, sc.uav.energy_budget_j - used_j, envelope=env,
                          old_model=plan.model)
    return sc, params, plan, wp, heard, live, rp, env, used_j


def test_the_live_forecast_dead_reckons_the_last_report_on_the_geodesic(case):
    sc, _, plan, _, heard, live, _, _, _ = case
    ship = live.ship_positions_m()
    last = heard[-1]
    for k in range(15, sc.time.slots):                       # slot times after the last report
        ahead = T0 + k * sc.time.slot_s - last.t_unix_s
        g = Geodesic.WGS84.Direct(last.lat_deg, last.lon_deg, last.cog_deg, last.sog_m_s * ahead)
        x, y, _ = sc.frame.geodetic_to_local(g["lat2"], g["lon2"], 0.0)
        assert np.hypot(ship[k, 0] - x, ship[k, 1] - y) < 0.5
    # before the turn the live track is the forecast the plan was made for (the reports follow it)
    assert np.max(np.hypot(*(ship[:10, :2] - plan.model.ship_m[:10, :2]).T)) < 2.0
    assert np.hypot(*(ship[-1, :2] - plan.model.ship_m[-1, :2])) > 1000.0


def test_the_replan_starts_where_the_vehicle_is_committed_and_keeps_the_leg_limits_from_it(case):
    sc, _, _, wp, _, _, rp, env, _ = case
    new = rp.waypoints_m
    assert len(new) == sc.time.slots - K + 1
    assert np.linalg.norm(new[0] - wp[K]) < 0.01                               # pinned
    dt = sc.time.slot_s
    legs = np.diff(np.vstack([wp[K - 1], new]), axis=0)                         # still air: the legs are the air's
    speeds = np.linalg.norm(legs, axis=1) / dt
    assert speeds.min() >= env.speed_min_m_s - 1e-3 and speeds.max() <= env.speed_max_m_s + 1e-3
    assert np.max(np.abs(np.diff(speeds))) <= env.speed_change_m_s + 1e-3
    assert np.max(np.linalg.norm(np.diff(legs, axis=0), axis=1)) <= turn_chord_m(env, dt) + 1e-2


def test_the_replan_is_never_worse_than_the_rest_of_the_old_plan_and_its_guarantee_is_a_lower_bound(case):
    sc, _, _, _, _, _, rp, _, used_j = case
    assert rp.guarantee_bps_hz >= rp.old_guarantee_bps_hz - 1e-9
    assert rp.guarantee_bps_hz > rp.old_guarantee_bps_hz + 0.2                  # the turn is worth re-planning
    # the nominal path (straight legs at the slot times, the plan's power) against the live ship, every 0.5 s
    model = rp.model
    dt = sc.time.slot_s
    t = np.arange(0.0, model.slots * dt, 0.5)
    pos = np.column_stack([np.interp(t, np.arange(len(rp.waypoints_m)) * dt, rp.waypoints_m[:, j]) for j in range(3)])
    power = np.array([s["power_w"] for s in rp.doc["slots"]])
    c = comms_at(model, t, pos, np.arange(model.slots) * dt, power)
    assert c.rate_bps_hz.min() >= rp.guarantee_bps_hz - 1e-6
    assert c.interference_dbm.max() <= sc.channel.interference_limit_dbm + 1e-6
    assert float(np.sum(power) * dt) <= sc.uav.energy_budget_j - used_j + 1e-6      # the energy that was left
    assert rp.guarantee_bps_hz == pytest.approx(float(ergodic_rate(10 ** (rp.doc["min_snr_db"] / 10), model.rician_k)),
                                                abs=1e-4)


def test_the_joined_mission_keeps_the_flown_part_and_passes_the_mission_checks(case):
    sc, params, plan, _, _, _, rp, _, _ = case
    old = make_export(read_result(plan.doc), params=params)
    new = make_export(read_result(rp.doc), params=params, speed_policy="clamp")
    old_seq = int(old.waypoint_seqs[K])
    joined, schedule = join_remainder(old.mission, old.schedule, old_seq, new, K * sc.time.slot_s)
    n_head = old_seq - old.mission.seq_offset + 1
    assert joined.items[:n_head] == old.mission.items[:n_head]                 # nothing the vehicle started changes
    c0 = int(new.waypoint_seqs[0])
    assert joined.items[n_head:] == new.mission.items[c0 - new.mission.seq_offset + 1:]
    assert new.mission.items[c0 - 1].latitude_deg == pytest.approx(joined.items[n_head - 1].latitude_deg, abs=1e-7)
    assert len(schedule) == len(old.schedule)                                   # T + 1 rows, on the slot grid
    assert not [w for w in match_inputs(joined, sc, schedule) if "differ" in w]
    wire = joined.wire_items()
    assert all(wire[r.seq].command == MAV_CMD["NAV_WAYPOINT"] for r in schedule)
    assert [r.power_w for r in schedule[K:]] == [r.power_w for r in new.schedule]


def test_too_late_to_replan(case):
    sc, params, _, wp, _, live, _, env, _ = case
    with pytest.raises(InfeasibleError, match="slot"):
        replan_remainder(sc, live, params, wp, sc.time.slots - 1, 1.0, envelope=env)
    with pytest.raises(InfeasibleError, match="not on a service leg"):
        replan_remainder(sc, live, params, wp, 0, 1.0, envelope=env)


def test_protected_vessels_on_their_live_tracks(case):
    """Pattern "ais": each protected vessel's live reports replace its forecast track (the others stay)."""
    sc = load_scenario(Path(__file__).resolve().parents[3] / "examples" / "ais_voyage.toml")
    users = sc.satellite_users
    first = users.tracks[0]
    moved = [AisReport(mmsi=int(users.mmsi[0]), t_unix_s=r[0], lat_deg=r[1] + 0.01, lon_deg=r[2], sog_m_s=r[3],
                       cog_deg=r[4], where="") for r in first]
    live = live_scenario(sc, [], start_unix_s=sc.start_unix_s, protected={int(users.mmsi[0]): moved})
    before, after = link_model(sc).satellite_m, link_model(live).satellite_m
    north = after[:, 0, 1] - before[:, 0, 1]
    assert np.allclose(north, 1112.0, atol=15.0)              # 0.01 deg of latitude north
    assert np.allclose(after[:, 1], before[:, 1])


@pytest.mark.parametrize("from_slot", [1, 2, 5])
def test_a_reliefs_remainder_is_silent_through_its_handover_slots_and_no_further(case, from_slot):
    """A campaign's relief (``[fleet] relief_slots = 3``: on station, its radio silent while the vehicle it relieves
    serves) re-planned from slot 1, 2 or 5: the joined schedule is 0 W exactly on the slots before 3 of the service's
    own clock and the plan's power from there on — whatever slot the re-plan starts from."""
    sc, params, plan, wp, _, live, _, env, _ = case
    relief = sc.replace(**{"fleet.relief_slots": 3})
    live_relief = live.replace(**{"fleet.relief_slots": 3})
    rp = replan_remainder(relief, live_relief, params, wp, from_slot, sc.uav.energy_budget_j * 0.9, envelope=env,
                          old_model=plan.model)
    old = make_export(read_result(plan.doc), params=params)
    new = make_export(read_result(rp.doc), params=params, speed_policy="clamp")
    _, schedule = join_remainder(old.mission, old.schedule, int(old.waypoint_seqs[from_slot]), new,
                                 from_slot * sc.time.slot_s)
    slot_s = sc.time.slot_s
    planned_w = read_result(rp.doc).power_w                  # the re-plan's power, slot j at (from_slot + j) slots
    rows = [r for r in schedule if from_slot * slot_s - 1e-9 <= r.t_s < sc.time.slots * slot_s - 1e-9]
    assert len(rows) == sc.time.slots - from_slot
    for j, r in enumerate(rows):
        assert r.t_s == pytest.approx((from_slot + j) * slot_s)
        if from_slot + j < 3:
            assert r.power_w == 0.0, (from_slot, r)
        else:
            assert r.power_w > 0.0 and r.power_w == pytest.approx(planned_w[j]), (from_slot, j, r)
