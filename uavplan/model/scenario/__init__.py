"""Scenario: TOML -> frozen, validated :class:`Scenario` (units at the boundary).

The scenario is the only input of the planner.  Each TOML table maps to one frozen,
keyword-only dataclass; every key carries its unit in its name and is validated when the
dataclass is built (finite, in range, consistent with its neighbours).  Unknown keys are
errors that suggest the closest valid key.

Conventions (stated once, here):

* Positions are in the scenario's **local frame**: x east, y north, z up, metres, on the
  azimuthal-equidistant projection centred at ``[origin]``; z is height above the
  origin's datum, so ``altitude AMSL = origin.alt_amsl_m + z``.
* Powers are in dBm, gains in dBi, ratios in dB, energy in J, times in s — in the file.
  :mod:`uavplan.model.channel` converts them to linear SI once.

The default-constructed :class:`Scenario` *is* the paper preset (the seed paper's Table IV
and the operating point of its trajectory figure, Fig. 7): TBS at (0, 0, 100) m, ship from
(50, 0, 10) km to (68, 0, 10) km sampled at T = 10 points, dt = 60 s, P_max = 40 dBm,
I0 = -55 dBm, E0 = 4000 J, K = 31.3.  The local frame is anchored at Cape Hatteras
Lighthouse, North Carolina (35.2505 N, 75.5288 W, sea level): +x points east across the
open Atlantic, so the ship's 50-68 km route lies over water.

The package is split by concept, its names all importable from here as before:
:mod:`~uavplan.model.scenario.fields` (the validation framework), :mod:`~uavplan.model.scenario.sections`
(the schema: one dataclass per table), :mod:`~uavplan.model.scenario.core` (:class:`Scenario`, the
presets, the plain-data form) and :mod:`~uavplan.model.scenario.io` (TOML text and files).
"""

from uavplan.model.scenario.core import PRESETS, Scenario, scenario_from_dict, scenario_to_dict
from uavplan.model.scenario.fields import MAX_POSITION_M, MAX_WIND_M_S
from uavplan.model.scenario.io import load_scenario, parse_scenario, scenario_to_toml
from uavplan.model.scenario.sections import (
    _SECTIONS,  # noqa: F401 — the sections by table name
    Airspace,
    Backhaul,
    Battery,
    Channel,
    Fleet,
    FlightSettings,
    Launch,
    Origin,
    SatelliteUsers,
    Ship,
    Solver,
    Tbs,
    TimeGrid,
    Uav,
    Weather,
)

__all__ = [
    "MAX_POSITION_M",
    "MAX_WIND_M_S",
    "Origin",
    "Tbs",
    "Uav",
    "Ship",
    "SatelliteUsers",
    "Backhaul",
    "Channel",
    "TimeGrid",
    "Solver",
    "FlightSettings",
    "Launch",
    "Weather",
    "Battery",
    "Fleet",
    "Airspace",
    "Scenario",
    "PRESETS",
    "load_scenario",
    "parse_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "scenario_to_toml",
]
