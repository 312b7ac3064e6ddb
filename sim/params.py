"""Vehicle parameters with ArduPilot's names, defaults, and ArduPilot parameter files.

The profile starts from the scenario (AIRSPEED_MIN/MAX = the scenario's speed limits,
AIRSPEED_CRUISE = their middle) and ArduPlane's defaults for guidance; a vehicle's own
parameter file (``NAME VALUE`` lines as in ArduPilot ``.parm`` files, or Mission Planner's
``NAME,VALUE``) and ``--param NAME=VALUE`` override them, so a plan is checked against *the
user's* aircraft.  Older ArduPilot names are understood (ARSPD_FBW_MIN/MAX, TRIM_ARSPD_CM,
LIM_ROLL_CD, LIM_PITCH_MAX/MIN, ALT_HOLD_RTL); other parameters in a file are ignored.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, fields, replace
from pathlib import Path

from uavplan.errors import InputError, read_text_file
from uavplan.scenario import Scenario

__all__ = ["GuidanceParams", "load_param_file", "parse_param_overrides", "params_for"]


@dataclass(frozen=True, kw_only=True)
class GuidanceParams:
    """ArduPlane parameters the simulator uses (ArduPilot names; units as ArduPilot's)."""

    AIRSPEED_CRUISE: float = 22.0     # m/s, target airspeed before any DO_CHANGE_SPEED
    AIRSPEED_MIN: float = 10.0        # m/s, DO_CHANGE_SPEED below is ignored; speed floor
    AIRSPEED_MAX: float = 30.0        # m/s, DO_CHANGE_SPEED above is ignored; speed ceiling
    ROLL_LIMIT_DEG: float = 45.0      # deg, bank limit
    RLL2SRV_TCONST: float = 0.5       # s, roll response time constant (first-order lag)
    RLL_RATE_MAX: float = 0.0         # deg/s, roll rate limit (0 = none, as ArduPlane's default)
    NAVL1_PERIOD: float = 17.0        # s, L1 period
    NAVL1_DAMPING: float = 0.75       # L1 damping
    WP_RADIUS: float = 90.0           # m, waypoint acceptance radius
    WP_LOITER_RAD: float = 60.0       # m, RTL ends when this close to home
    TECS_CLMB_MAX: float = 5.0        # m/s, max climb rate
    TECS_SINK_MIN: float = 2.0        # m/s, min sink rate (sets the deceleration limit)
    TECS_SINK_MAX: float = 5.0        # m/s, max sink rate
    TECS_TIME_CONST: float = 5.0      # s, height and speed loop time constant
    PTCH_LIM_MAX_DEG: float = 20.0    # deg, climb pitch limit
    PTCH_LIM_MIN_DEG: float = -25.0   # deg, dive pitch limit
    RTL_ALTITUDE: float = 100.0       # m above home for RTL
    ACCEL_MAX_M_S2: float = 10.0      # m/s^2, the scenario's a_max (not an ArduPilot parameter)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"parameter {f.name} = {v!r}: must be a finite number")
            object.__setattr__(self, f.name, float(v))
        positive = ("AIRSPEED_CRUISE", "AIRSPEED_MIN", "AIRSPEED_MAX", "ROLL_LIMIT_DEG", "RLL2SRV_TCONST",
                    "NAVL1_PERIOD", "NAVL1_DAMPING", "TECS_CLMB_MAX", "TECS_SINK_MIN", "TECS_SINK_MAX",
                    "TECS_TIME_CONST", "ACCEL_MAX_M_S2")
        for name in positive:
            if getattr(self, name) <= 0:
                raise InputError(f"parameter {name} = {getattr(self, name)!r}: must be > 0")
        if self.WP_RADIUS < 0 or self.RLL_RATE_MAX < 0:
            raise InputError("parameters WP_RADIUS and RLL_RATE_MAX must be >= 0")
        if not self.AIRSPEED_MIN < self.AIRSPEED_MAX:
            raise InputError(f"parameter AIRSPEED_MIN = {self.AIRSPEED_MIN} must be below "
                             f"AIRSPEED_MAX = {self.AIRSPEED_MAX}")
        if not 0 < self.ROLL_LIMIT_DEG < 90:
            raise InputError(f"parameter ROLL_LIMIT_DEG = {self.ROLL_LIMIT_DEG}: must be within (0, 90)")

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


# Older ArduPilot names: name -> (new name, scale to the new unit)
_ALIASES = {
    "ARSPD_FBW_MIN": ("AIRSPEED_MIN", 1.0), "ARSPD_FBW_MAX": ("AIRSPEED_MAX", 1.0),
    "TRIM_ARSPD_CM": ("AIRSPEED_CRUISE", 0.01), "LIM_ROLL_CD": ("ROLL_LIMIT_DEG", 0.01),
    "LIM_PITCH_MAX": ("PTCH_LIM_MAX_DEG", 0.01), "LIM_PITCH_MIN": ("PTCH_LIM_MIN_DEG", 0.01),
    "ALT_HOLD_RTL": ("RTL_ALTITUDE", 0.01),
}
_NAMES = {f.name for f in fields(GuidanceParams)}


def _canonical(name: str, value: float) -> tuple[str, float] | None:
    if name in _NAMES:
        return name, value
    if name in _ALIASES:
        new, scale = _ALIASES[name]
        return new, value * scale
    return None


def load_param_file(path: str | Path) -> dict[str, float]:
    """Parameters from an ArduPilot ``.parm`` (``NAME VALUE``) or Mission Planner (``NAME,VALUE``) file.

    Returns only the parameters the simulator uses (by their current names); errors name
    the file and line.
    """
    p = Path(path)
    text = read_text_file(p, InputError, "parameter file")
    out: dict[str, float] = {}
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = [t for t in re.split(r"[,\s]+", line) if t]
        if len(parts) < 2:
            raise InputError(f"{p}:{line_no}: expected 'NAME VALUE' or 'NAME,VALUE', got {raw.strip()!r}")
        name = parts[0].upper()
        try:
            value = float(parts[1])
        except ValueError:
            raise InputError(f"{p}:{line_no}: {name} = {parts[1]!r} is not a number") from None
        canon = _canonical(name, value)
        if canon is not None:
            out[canon[0]] = canon[1]
    return out


def parse_param_overrides(items: list[str]) -> dict[str, float]:
    """``["NAME=VALUE", ...]`` from ``--param``; unknown names suggest the closest known one."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip().upper()
        if not sep or not name:
            raise InputError(f"--param {item!r}: expected NAME=VALUE, e.g. --param ROLL_LIMIT_DEG=35")
        try:
            number = float(value)
        except ValueError:
            raise InputError(f"--param {item!r}: {value!r} is not a number") from None
        canon = _canonical(name, number)
        if canon is None:
            hint = difflib.get_close_matches(name, sorted(_NAMES | set(_ALIASES)), n=1)
            extra = f" (did you mean {hint[0]}?)" if hint else f"; known: {', '.join(sorted(_NAMES))}"
            raise InputError(f"--param {name}: not a parameter the simulator uses{extra}")
        out[canon[0]] = canon[1]
    return out


def params_for(scenario: Scenario, *, file_params: dict[str, float] | None = None,
               overrides: dict[str, float] | None = None) -> GuidanceParams:
    """Scenario limits, then ArduPlane defaults, then the vehicle's file, then ``--param``."""
    uav = scenario.uav
    base = GuidanceParams(AIRSPEED_MIN=uav.speed_min_m_s, AIRSPEED_MAX=uav.speed_max_m_s,
                          AIRSPEED_CRUISE=0.5 * (uav.speed_min_m_s + uav.speed_max_m_s),
                          ACCEL_MAX_M_S2=uav.accel_max_m_s2)
    merged = dict(file_params or {})
    merged.update(overrides or {})
    return replace(base, **merged) if merged else base
