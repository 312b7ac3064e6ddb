"""In flight, a plan made from the ship's route follows it: the live reports re-time the route (a ship that fell
further behind its schedule after the plan was made is forecast through its turn and slow-down, late), where dead
reckoning would carry it straight on; a ship that leaves its route is dead-reckoned as before."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from pyproj import Proj

from tests.route_scene import MMSI, ORIGIN, START, Voyage, write_scene
from uavplan.model.scenario import load_scenario
from uavplan.optimise.replan import live_scenario
from uavplan.voyage.ais import AisReport

PARAMS = str(Path(__file__).resolve().parents[3] / "examples" / "arduplane_sitl_plane.parm")


def _reports(v: Voyage, until_s: float, *, offset_m: float = 0.0) -> list[AisReport]:
    """The true ship's reports every 10 s from the service's start to ``until_s`` after it (``offset_m`` east)."""
    p = Proj(proj="aeqd", lat_0=ORIGIN[0], lon_0=ORIGIN[1], ellps="WGS84")
    t = START + np.arange(0.0, until_s + 1e-6, 10.0)
    xy = v.true_xy(t)
    out = []
    for k, tk in enumerate(t):
        a, b = xy[max(k - 1, 0)], xy[min(k + 1, len(t) - 1)]
        dt = t[min(k + 1, len(t) - 1)] - t[max(k - 1, 0)]
        lon, lat = p(xy[k, 0] + offset_m, xy[k, 1], inverse=True)
        out.append(AisReport(mmsi=MMSI, t_unix_s=float(tk), lat_deg=float(lat), lon_deg=float(lon),
                             sog_m_s=float(np.hypot(*(b - a)) / dt),
                             cog_deg=float(math.degrees(math.atan2(b[0] - a[0], b[1] - a[1])) % 360), where=""))
    return out


def _truth_m(sc, v: Voyage) -> np.ndarray:
    p = Proj(proj="aeqd", lat_0=ORIGIN[0], lon_0=ORIGIN[1], ellps="WGS84")
    lon, lat = p(*v.true_xy(sc.slot_times_unix_s()).T, inverse=True)
    x, y, _ = sc.frame.geodetic_to_local(lat, lon, np.zeros(lat.size))
    return np.column_stack([x, y])


@pytest.mark.parametrize("late_now_s", [200.0, -30.0, 400.0])
def test_live_reports_retime_the_route(tmp_path, late_now_s):
    planned = Voyage(late_s=90.0)
    paths = write_scene(tmp_path, planned, params_file=PARAMS)
    sc = load_scenario(paths["route"])
    assert sc.ship.track_from_route
    # the same route, the ship's lateness changed since the plan was made (its turn comes that much later)
    now = dataclasses.replace(planned, late_s=late_now_s,
                              turn_after_start_s=planned.turn_after_start_s + late_now_s - planned.late_s)
    assert np.allclose(np.hstack([np.ravel(a) for a in now.legs()]), np.hstack([np.ravel(a) for a in planned.legs()]))
    until = min(120.0, now.turn_after_start_s - 20.0)
    heard = _reports(now, until)                             # before its turn
    live = live_scenario(sc, heard, start_unix_s=START).ship_positions_m()[:, :2]
    truth = _truth_m(sc, now)
    after = sc.slot_times_unix_s() > START + until + 10.0
    assert np.max(np.hypot(*(live[after] - truth[after]).T)) < 6.0
    reckoned = live_scenario(sc.replace(**{"ship.track_from_route": False}), heard,
                             start_unix_s=START).ship_positions_m()[:, :2]
    assert np.max(np.hypot(*(reckoned[after] - truth[after]).T)) > 30.0          # dead reckoning: straight on


def test_a_ship_off_its_route_is_dead_reckoned(tmp_path):
    planned = Voyage(late_s=90.0)
    paths = write_scene(tmp_path, planned, params_file=PARAMS)
    sc = load_scenario(paths["route"])
    heard = _reports(planned, 120.0, offset_m=600.0)         # 600 m east of its route: it has left it
    live = live_scenario(sc, heard, start_unix_s=START).ship_positions_m()[:, :2]
    reckoned = live_scenario(sc.replace(**{"ship.track_from_route": False}), heard,
                             start_unix_s=START).ship_positions_m()[:, :2]
    assert np.max(np.hypot(*(live - reckoned).T)) < 1e-6
