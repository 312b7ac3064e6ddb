"""Plans in a wind: the speed floor makes headway into the strongest wind of the band, and the weave that keeps up
with a slow ship is flown in the air mass — its motion through the air is what the autopilot's limits bound."""

from pathlib import Path

import numpy as np
import pytest

from uavplan.arduplane.envelope import HEADWAY_FACTOR, flight_envelope
from uavplan.model.channel import link_model
from uavplan.model.scenario import PRESETS, load_scenario
from uavplan.model.vehicle import params_for
from uavplan.optimise.planner import plan_scenario
from uavplan.optimise.waypoints import _weave

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "small_uav.toml"
TOL_DB = 1.0


@pytest.mark.slow
def test_the_speed_floor_makes_headway_into_the_wind():
    """A 20 m/s westerly at the service altitude: the default's floor (18.9 m/s true airspeed in still air at
    5 km) rises to 1.25 x 20 m/s and its headroom; a wind no airspeed of the vehicle can beat that way is refused,
    naming it."""
    sc = PRESETS["paper"].replace(**{"weather.wind_speed_m_s": 20.0, "weather.wind_from_deg": 270.0})
    env = flight_envelope(sc, params_for(sc))
    # (plus the corner cut's and fly --on-time's headroom above the floor, a fraction of a m/s)
    assert HEADWAY_FACTOR * 20.0 <= env.speed_min_m_s < HEADWAY_FACTOR * 20.0 + 1.0
    calm = flight_envelope(PRESETS["paper"], params_for(PRESETS["paper"]))
    assert calm.speed_min_m_s < HEADWAY_FACTOR * 20.0
    too_strong = sc.replace(**{"weather.wind_speed_m_s": 50.0})
    with pytest.raises(ValueError, match="make headway into 50.0 m/s"):
        flight_envelope(too_strong, params_for(too_strong))


def test_the_weave_keeps_up_with_the_ship_through_the_air():
    """The small-UAV example's ship (8.9 m/s towards 63 deg) into a 5 m/s wind from 70 deg moves 13.9 m/s through
    the air, just under the floor: the weave's air displacements (ground legs minus the wind) are at the weave's
    constant airspeed, and its mean over the service keeps level with the ship over the ground."""
    sc = load_scenario(EXAMPLE).replace(**{"weather.wind_speed_m_s": 5.0, "weather.wind_from_deg": 70.0})
    env = flight_envelope(sc, params_for(sc))
    model = link_model(sc)
    z = model.altitude_min_m + env.altitude_margin_m
    pos = _weave(model, env, z)
    assert pos is not None
    air = np.diff(pos, axis=0) - env.leg_winds_m(pos, model.slot_s)
    speeds = np.linalg.norm(air[:, :2], axis=1) / model.slot_s
    assert np.ptp(speeds) < 1e-6 and speeds[0] >= env.speed_min_m_s - 1e-9
    ship_mid = model.ship_m.mean(axis=0)[:2]
    assert np.linalg.norm(pos[:-1, :2].mean(axis=0) - ship_mid) < 0.1 * speeds[0] * model.slot_s * len(air)


@pytest.mark.slow
def test_a_headwind_costs_the_small_uav_little():
    """Against the ship's course a 5 m/s wind makes the ship faster through the air: the weave at the floor follows
    it with shallower turns than in still air.  Planned over the ground the weave fell behind and the best plan
    was an orbit 9.7 dB below the still-air plan; in the air mass it is within 1 dB of it (or better)."""
    base = load_scenario(EXAMPLE)
    calm = plan_scenario(base).doc
    windy = plan_scenario(base.replace(**{"weather.wind_speed_m_s": 5.0, "weather.wind_from_deg": 70.0})).doc
    assert windy["start"].startswith("weave")
    assert windy["min_snr_db"] >= calm["min_snr_db"] - TOL_DB


@pytest.mark.slow
def test_a_sheared_wind_costs_what_its_wind_costs():
    """The wind at the small UAV's altitudes rising from 3.6 to 4.3 m/s (a westerly sheared with altitude): the
    SCA step bounds each leg's air displacement with the wind at the reference's altitudes *and its vertical
    gradient* there, so a step that climbs meets the wind it planned for.  Without the gradient every step that
    changed altitude failed the exact check by a hair and the runs stalled at their starts, 3.8 dB below the plan
    for a constant 4 m/s westerly; now within 0.2 dB of it."""
    base = load_scenario(EXAMPLE)
    layered = base.replace(**{"weather.layers": [
        {"alt_amsl_m": 111.0, "wind_speed_m_s": 3.6, "wind_from_deg": 270.0},
        {"alt_amsl_m": 400.0, "wind_speed_m_s": 4.3, "wind_from_deg": 270.0}]})
    constant = base.replace(**{"weather.wind_speed_m_s": 4.0, "weather.wind_from_deg": 270.0})
    a, b = plan_scenario(layered).doc, plan_scenario(constant).doc
    assert a["min_snr_db"] >= b["min_snr_db"] - 0.2, (a["min_snr_db"], b["min_snr_db"])
