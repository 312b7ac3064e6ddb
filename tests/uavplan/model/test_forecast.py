"""GRIB2 winds aloft, written with ecCodes itself and read back through cfgrib: the levels' altitudes
against the ISA table, bilinear sampling against the field's closed form, and the same plan as the
equivalent TOML layers."""

from __future__ import annotations

import numpy as np
import pytest

eccodes = pytest.importorskip("eccodes")
pytest.importorskip("cfgrib")

from uavplan.model.forecast import grib2_weather  # noqa: E402
from uavplan.model.scenario import PRESETS, load_scenario, scenario_to_toml  # noqa: E402
from uavplan.optimise.planner import plan_scenario  # noqa: E402

from .grib_writer import write_isobaric_grib2  # noqa: E402

# ISA: the altitude of standard pressure levels [m] (U.S. Standard Atmosphere 1976 tables)
ISA_LEVEL_ALT_M = {850: 1457.0, 700: 3012.0, 500: 5574.0}
TOL_ALT_M = 3.0
LAT0, LON0, STEP, N = 33.0, -78.0, 1.0, 6


def _u(lon):   # the test field: u grows by 2 m/s per degree of longitude eastwards, v by level only
    return 4.0 + 2.0 * (lon - LON0)


def write_grib2(path, levels, v_m_s, t_dev_k):
    lons = LON0 + STEP * np.arange(N)
    lats = LAT0 + STEP * np.arange(N)
    write_isobaric_grib2(path, lats, lons, {
        p: {"u": np.tile(_u(lons), (N, 1)), "v": np.full((N, N), v_m_s[k]),
            "t": np.full((N, N), 288.15 - 0.0065 * ISA_LEVEL_ALT_M[p] + t_dev_k)} for k, p in enumerate(levels)})


def test_levels_altitudes_sampling_and_temperature(tmp_path):
    path = tmp_path / "f.grib2"
    write_grib2(path, [850, 700, 500], [0.0, -2.0, -4.0], 10.0)
    lon = -75.3
    layers, deviation, note = grib2_weather(path, lat_deg=35.2, lon_deg=lon, t_unix_s=None,
                                            alt_band_m=(1000.0, 6000.0))
    assert [round(a) for a, _, _ in layers] == pytest.approx(sorted(ISA_LEVEL_ALT_M.values()), abs=TOL_ALT_M)
    for (_, e, n), v in zip(layers, [0.0, -2.0, -4.0]):
        assert e == pytest.approx(_u(lon), abs=1e-4)       # bilinear in a linear field is exact
        assert n == pytest.approx(v, abs=1e-5)
    assert deviation == pytest.approx(10.0, abs=0.05)     # ISA + 10 K at every level
    assert "3 isobaric levels (500-850 hPa)" in note


@pytest.mark.slow
def test_a_grib2_forecast_plans_as_its_toml_layers(tmp_path):
    path = tmp_path / "f.grib2"
    write_grib2(path, [850, 700, 500], [1.0, 3.0, 5.0], -5.0)
    base = PRESETS["paper"]
    (tmp_path / "g.toml").write_text(scenario_to_toml(base.replace(**{"weather.grib2": "f.grib2"})))
    from_grib = load_scenario(tmp_path / "g.toml")
    layers = from_grib.weather.layers
    assert len(layers) == 3 and from_grib.weather.isa_deviation_c == pytest.approx(-5.0, abs=0.05)
    toml = base.replace(**{"weather.layers": [{"alt_amsl_m": a, "wind_en_m_s": [e, n]} for a, e, n in layers],
                           "weather.isa_deviation_c": from_grib.weather.isa_deviation_c})
    a, b = plan_scenario(from_grib).doc, plan_scenario(toml).doc
    assert a["min_rate_bps_hz"] == b["min_rate_bps_hz"]
    assert [s["uav_m"] for s in a["slots"]] == [s["uav_m"] for s in b["slots"]]
    assert a["weather"]["wind_layers"] == b["weather"]["wind_layers"]
    assert a["weather"]["source"].startswith("f.grib2: 3 isobaric levels")


def test_a_forecast_that_misses_the_service_is_named(tmp_path):
    from uavplan.errors import ScenarioError

    path = tmp_path / "f.grib2"
    write_grib2(path, [850, 700, 500], [0.0, 0.0, 0.0], 0.0)
    with pytest.raises(ScenarioError, match="outside the forecast's area"):
        grib2_weather(path, lat_deg=50.0, lon_deg=-75.0, t_unix_s=None, alt_band_m=(0.0, 5000.0))


@pytest.mark.slow
def test_a_sheared_grib2_forecast_plan_flies_as_planned(tmp_path):
    """The founders' held-out forecast shape: a westerly growing from 3.6 m/s near the sea to 17.5 m/s at 5.6 km
    on five isobaric levels, 5 K warmer than ISA, written with ecCodes.  The default scenario planned for it
    PASSes its own check open loop (every timed waypoint within tau), the flown minimum at or above the
    guaranteed one; its guarantee within 0.1 dB of still air (the wind's vertical gradient is in the SCA step)."""
    from uavplan.app.pipeline import run_pipeline

    levels = [1000, 925, 850, 700, 500]
    alts = {1000: 111.0, 925: 762.0, 850: 1457.0, 700: 3012.0, 500: 5574.0}
    speeds = np.interp([alts[p] for p in levels], [111.0, 5574.0], [3.6, 17.5])
    path = tmp_path / "sheared.grib2"
    grid = np.ones((N, N))
    write_isobaric_grib2(path, LAT0 + STEP * np.arange(N), LON0 + STEP * np.arange(N), {
        p: {"u": u * grid, "v": 0.0 * grid, "t": (288.15 - 0.0065 * alts[p] + 5.0) * grid}
        for p, u in zip(levels, speeds)})
    (tmp_path / "s.toml").write_text(scenario_to_toml(PRESETS["paper"].replace(**{"weather.grib2": path.name})))
    sc = load_scenario(tmp_path / "s.toml")
    assert len(sc.weather.layers) == 5 and sc.weather.isa_deviation_c == pytest.approx(5.0, abs=0.1)
    run = run_pipeline(sc, keep_going=True)
    check = run.check.doc
    assert check["verdict"] == "PASS", check["reasons"]
    assert check["min_rate_flown_bps_hz"] >= check["min_rate_planned_bps_hz"] - 0.05
    calm = plan_scenario(PRESETS["paper"]).doc
    assert run.outcome.doc["min_snr_db"] >= calm["min_snr_db"] - 0.1


def test_a_campaign_samples_the_forecast_where_each_sortie_serves(tmp_path):
    """``load_scenario(read_grib2=False)`` keeps the forecast unread; each sortie's scenario samples it at its own
    ship (``with_grib2_weather``): u grows 2 m/s a degree eastwards, and the ship sails 1.6 degrees east."""
    from uavplan.fleet.schedule import SortieWindow
    from uavplan.fleet.sortie import sortie_scenario
    from uavplan.model.scenario.io import with_grib2_weather

    path = tmp_path / "f.grib2"
    write_grib2(path, [850, 700, 500], [0.0, 0.0, 0.0], 0.0)
    base = PRESETS["paper"].replace(**{"ship.start_m": [0.0, 0.0, 10.0], "ship.end_m": [150_000.0, 0.0, 10.0],
                                       "time.slots": 40, "weather.grib2": "f.grib2"})
    (tmp_path / "g.toml").write_text(scenario_to_toml(base))
    whole = load_scenario(tmp_path / "g.toml", read_grib2=False)
    assert whole.weather.grib2 == str(path.resolve()) and whole.weather.layers == ()
    for w in (SortieWindow(0, 9, 0), SortieWindow(28, 39, 30)):
        part = with_grib2_weather(sortie_scenario(whole, w))
        mid = part.ship_positions_m()[part.time.slots // 2]
        lon = float(part.frame.local_to_geodetic(float(mid[0]), float(mid[1]), 0.0)[1])
        assert part.weather.layers[0][1] == pytest.approx(_u(lon), abs=1e-3)
    assert whole.ship_positions_m()[39][0] - whole.ship_positions_m()[0][0] == pytest.approx(150_000.0)
