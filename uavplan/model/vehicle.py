"""Vehicle parameters with ArduPilot's names and defaults, and ArduPilot parameter files.

The profile starts from the scenario (AIRSPEED_MIN/MAX = the scenario's speed limits,
AIRSPEED_CRUISE = their middle) and ArduPlane's defaults; the scenario's own ``[flight]
params`` (or ``params_file``), a vehicle's parameter file (``NAME VALUE`` lines as in
ArduPilot ``.parm`` files, or Mission Planner's ``NAME,VALUE``) and ``--param NAME=VALUE``
override them, in that order, so a plan is made and checked for *the user's* aircraft.
Older ArduPilot names are understood (ARSPD_FBW_MIN/MAX, TRIM_ARSPD_CM, LIM_ROLL_CD,
LIM_PITCH_MAX/MIN, ALT_HOLD_RTL, GLIDE_SLOPE_MIN); other parameters in a file are ignored.

Two kinds of fields:

* ArduPilot parameters, named and scaled as ArduPlane 4.x names them (``TECS_CLMB_MAX`` in m/s);
* ``PERF_*`` — the airframe's full-throttle performance, which no ArduPilot parameter holds
  (how fast it accelerates and climbs in a NAV_TAKEOFF); the defaults are those of ArduPilot
  SITL's ``plane`` model, measured on its flights;

and the airspeed sensor (``PERF_ARSPD_*``, :func:`airspeed_sensor`): by default a real ArduPlane's
calibrated pitot, which reads the equivalent airspeed (``PERF_ARSPD_EAS2TAS = 0``,
``PERF_ARSPD_RATIO = ARSPD_RATIO``).  A parameter file or table that carries SITL's own ``SIM_*``
parameters is ArduPilot SITL, whose simulated pitot divides the EAS by the ISA EAS2TAS once more and
whose true ratio is SIM_ARSPD_RATIO (default 1.99): ``PERF_ARSPD_EAS2TAS = 1``,
``PERF_ARSPD_RATIO = SIM_ARSPD_RATIO`` — 16 % faster than commanded at 4 km.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

from uavplan.errors import InputError, read_text_file

if TYPE_CHECKING:       # the scenario imports this module (to validate its [flight] params)
    from uavplan.model.scenario import Scenario

__all__ = ["AutopilotParams", "PARAM_NAMES", "PARAM_RANGES", "load_param_file", "parse_param_overrides",
           "params_for", "canonical_param", "airspeed_sensor", "with_sitl_sensor", "SITL_ARSPD_RATIO"]


# (low, high, low open) of every parameter: ArduPilot's documented ranges, widened where real
# airframes go beyond them; values outside make the model meaningless, so they are refused
PARAM_RANGES = {
    "AIRSPEED_CRUISE": (0.0, 400.0, True), "AIRSPEED_MIN": (0.0, 400.0, True), "AIRSPEED_MAX": (0.0, 400.0, True),
    "ROLL_LIMIT_DEG": (0.0, 89.0, True), "RLL2SRV_TCONST": (0.01, 10.0, False), "RLL2SRV_RMAX": (0.0, 1000.0, False),
    "NAVL1_PERIOD": (1.0, 100.0, False), "NAVL1_DAMPING": (0.1, 2.0, False), "WP_RADIUS": (0.0, 32767.0, False),
    "WP_LOITER_RAD": (0.0, 32767.0, True), "TECS_CLMB_MAX": (0.0, 100.0, True),
    "TECS_SINK_MIN": (0.0, 100.0, True), "TECS_SINK_MAX": (0.0, 100.0, True), "TECS_TIME_CONST": (0.5, 60.0, False),
    "TECS_HDEM_TCONST": (0.1, 60.0, False), "PTCH_LIM_MAX_DEG": (0.0, 90.0, True),
    "PTCH_LIM_MIN_DEG": (-90.0, 0.0, False), "BARO_GND_TEMP": (-80.0, 80.0, False),
    "ALT_SLOPE_MIN": (0.0, 10000.0, False), "RTL_ALTITUDE": (0.0, 30000.0, False),
    "TKOFF_THR_DELAY": (0.0, 127.0, False), "PERF_TKOFF_ACCEL": (0.0, 100.0, True),
    "PERF_TKOFF_AIRSPEED": (0.0, 400.0, True), "PERF_TKOFF_CLIMB": (0.0, 100.0, True),
    "PERF_ROTATE_AIRSPEED": (0.0, 400.0, True), "PERF_TURN_LOAD": (0.0, 1.0, False),
    "ARSPD_RATIO": (0.0, 100.0, True), "PERF_ARSPD_RATIO": (0.0, 100.0, True),
    "PERF_ARSPD_EAS2TAS": (0.0, 1.0, False), "PERF_ROLL_RATE_TCONST": (0.0, 5.0, False),
    "PERF_SLIP_TCONST": (0.0, 5.0, False),
    "PERF_CLEAN_AIRSPEED": (0.0, 400.0, False), "PERF_PORPOISE_CLIMB_M_S": (0.0, 20.0, False),
    "PERF_ARSPD_BIAS_PA": (0.0, 1000.0, False),
    "BATT_CAPACITY": (0.0, 1e7, True), "BATT_LOW_MAH": (0.0, 1e7, False), "BATT_CRT_MAH": (0.0, 1e7, False),
    "BATT_FS_LOW_ACT": (0.0, 7.0, False), "BATT_FS_CRT_ACT": (0.0, 7.0, False),
    "PERF_BATT_VOLTAGE": (0.0, 1000.0, True), "PERF_MASS_KG": (0.0, 1e4, True), "PERF_CD0_AREA_M2": (0.0, 100.0, True),
    "PERF_INDUCED_N_PA": (0.0, 1e9, False), "PERF_CLIMB_FACTOR": (0.0, 2.0, False),
    "PERF_THRUST_MAX_N": (0.0, 1e6, True), "PERF_PROP_EFF": (0.0, 1.0, False), "PERF_AVIONICS_W": (0.0, 1e5, False),
    "PERF_RADIO_EFF": (0.0, 1.0, True), "PERF_RESERVE_PCT": (0.0, 100.0, False),
}


@dataclass(frozen=True, kw_only=True, init=False)
class AutopilotParams:
    """ArduPlane parameters the autopilot model uses (ArduPilot names; units as ArduPilot's).

    Built from any values and checked here, so the compiled build (mypyc checks a field's type before any code of
    the class runs) and the plain one refuse the same bad value with the same :class:`InputError`; an unknown
    name is a ``TypeError``, as a dataclass's."""

    AIRSPEED_CRUISE: float = 22.0     # m/s, target airspeed before any DO_CHANGE_SPEED
    AIRSPEED_MIN: float = 10.0        # m/s, DO_CHANGE_SPEED below is ignored; speed floor
    AIRSPEED_MAX: float = 30.0        # m/s, DO_CHANGE_SPEED above is ignored; speed ceiling
    ROLL_LIMIT_DEG: float = 45.0      # deg, bank limit
    RLL2SRV_TCONST: float = 0.5       # s, roll response time constant (first-order lag)
    RLL2SRV_RMAX: float = 0.0         # deg/s, roll rate limit (0 = none, ArduPlane's default)
    NAVL1_PERIOD: float = 17.0        # s, L1 period
    NAVL1_DAMPING: float = 0.75       # L1 damping
    WP_RADIUS: float = 90.0           # m, waypoint acceptance radius
    WP_LOITER_RAD: float = 60.0       # m, loiter radius; RTL ends when this close to home
    TECS_CLMB_MAX: float = 5.0        # m/s, max climb rate (also sets the acceleration limit)
    TECS_SINK_MIN: float = 2.0        # m/s, min sink rate (sets the deceleration limit)
    TECS_SINK_MAX: float = 5.0        # m/s, max sink rate
    TECS_TIME_CONST: float = 5.0      # s, energy-loop time constant
    TECS_HDEM_TCONST: float = 3.0     # s, height-demand filter time constant
    PTCH_LIM_MAX_DEG: float = 20.0    # deg, climb pitch limit
    PTCH_LIM_MIN_DEG: float = -25.0   # deg, dive pitch limit
    BARO_GND_TEMP: float = 0.0        # degC, ground temperature for EAS->TAS (0 = measured; the model uses 15, ISA)
    ALT_SLOPE_MIN: float = 15.0       # m, altitude changes smaller than this are not sloped along the leg
    RTL_ALTITUDE: float = 100.0       # m above home for RTL
    TKOFF_THR_DELAY: float = 2.0      # 1/10 s, delay from the start of the takeoff to full throttle
    PERF_TKOFF_ACCEL: float = 8.0     # m/s^2, full-throttle acceleration from standstill (airframe)
    PERF_TKOFF_AIRSPEED: float = 27.6  # m/s, airspeed of the full-throttle takeoff climb (airframe)
    PERF_TKOFF_CLIMB: float = 9.6     # m/s, climb rate of the full-throttle takeoff climb (airframe)
    PERF_ROTATE_AIRSPEED: float = 17.5  # m/s, airspeed at which the aircraft leaves the ground (airframe)
    PERF_TURN_LOAD: float = 0.0       # load factor pulled in a bank: 1 = coordinated 1/cos, 0 = lift = weight
    PERF_ROLL_RATE_TCONST: float = 0.19  # s, lag of the achieved roll rate behind the roll controller's demand
    PERF_SLIP_TCONST: float = 0.22    # s, lag of the air velocity's direction behind the heading in a turn (airframe)
    PERF_CLEAN_AIRSPEED: float = 0.0  # m/s EAS, below it the airframe porpoises in level flight (0: unknown; SITL 16)
    PERF_PORPOISE_CLIMB_M_S: float = 0.0  # m/s, rms climb rate of that porpoise (SITL: 1.86)
    ARSPD_RATIO: float = 2.0          # ArduPilot's pitot calibration: airspeed^2 = ARSPD_RATIO * differential pressure
    PERF_ARSPD_RATIO: float = 2.0     # the pitot's true ratio (= ARSPD_RATIO: calibrated; SITL: SIM_ARSPD_RATIO)
    PERF_ARSPD_EAS2TAS: float = 0.0   # 0: the sensor reads EAS (a real pitot); 1: EAS / EAS2TAS(altitude), as SITL's
    PERF_ARSPD_BIAS_PA: float = 0.0   # Pa, the pressure the sensor reads low after its zero calibration (SITL: RND / 2)
    # the battery (ArduPilot's battery monitor and failsafe) and the airframe's energy (uavplan/arduplane/energy.py);
    # the defaults are the default airframe's (an illustrative electric UAV sized for the paper preset's sortie),
    # a SITL vehicle (SIM_* parameters) gets ArduPilot SITL's plane (with_sitl_sensor)
    BATT_CAPACITY: float = 60000.0    # mAh, the battery's capacity (ArduPlane's default: 3300)
    BATT_LOW_MAH: float = 0.0         # mAh left at which the low-battery failsafe acts (0 = off)
    BATT_CRT_MAH: float = 0.0         # mAh left at which the critical-battery failsafe acts (0 = off)
    BATT_FS_LOW_ACT: float = 0.0      # the low failsafe's action (0 none, 1 RTL, 2 land, 3 terminate, ...)
    BATT_FS_CRT_ACT: float = 0.0      # the critical failsafe's action
    PERF_BATT_VOLTAGE: float = 44.4   # V, the battery's voltage (SITL: SIM_BATT_VOLTAGE, 12.6)
    PERF_MASS_KG: float = 12.0        # kg, take-off mass (SITL's plane: 2)
    PERF_CD0_AREA_M2: float = 0.03    # m^2, parasitic drag coefficient x wing area (SITL's plane: 0.04401)
    PERF_INDUCED_N_PA: float = 383.0  # N Pa, induced drag x dynamic pressure at n = 1, W^2 / (pi e AR S) (SITL: 75.19)
    PERF_CLIMB_FACTOR: float = 1.0    # share of the climb and acceleration power the throttle pays (SITL: 0.8522)
    PERF_THRUST_MAX_N: float = 70.0   # N, thrust at full throttle (SITL's plane: mass g / 0.7 = 28.02)
    PERF_PROP_EFF: float = 0.6        # shaft-to-thrust x motor x ESC efficiency; 0 = SITL's throttle-to-current law
    PERF_AVIONICS_W: float = 15.0     # W, autopilot, radios' idle, servos (SITL: 0, its battery feeds the motor only)
    PERF_RADIO_EFF: float = 0.3       # the relay radio's transmit power / the power it draws
    PERF_RESERVE_PCT: float = 20.0    # %, the reserve a plan keeps when neither BATT_LOW_MAH nor BATT_CRT_MAH is set

    def __init__(self, **values: object) -> None:
        known = fields(AutopilotParams)
        unknown = set(values) - {f.name for f in known}
        if unknown:
            raise TypeError(f"AutopilotParams: unexpected parameter {sorted(unknown)[0]!r}")
        for f in known:
            v = values.get(f.name, f.default)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"parameter {f.name} = {v!r}: must be a finite number")
            object.__setattr__(self, f.name, float(v))
        self._check_ranges()

    def _check_ranges(self) -> None:
        for name, (lo, hi, lo_open) in PARAM_RANGES.items():
            v = getattr(self, name)
            if v < lo or (lo_open and v == lo) or v > hi:
                raise InputError(f"parameter {name} = {v!r}: must be within {'(' if lo_open else '['}{lo:g}, {hi:g}]")
        if not self.AIRSPEED_MIN < self.AIRSPEED_MAX:
            raise InputError(f"parameter AIRSPEED_MIN = {self.AIRSPEED_MIN} must be below "
                             f"AIRSPEED_MAX = {self.AIRSPEED_MAX}")
        if not self.PERF_ROTATE_AIRSPEED < self.PERF_TKOFF_AIRSPEED:
            raise InputError(f"parameter PERF_ROTATE_AIRSPEED = {self.PERF_ROTATE_AIRSPEED} must be below "
                             f"PERF_TKOFF_AIRSPEED = {self.PERF_TKOFF_AIRSPEED}")

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def clamp_airspeed_m_s(self, eas_m_s: float) -> float:
        """An airspeed demand [m/s, EAS] held inside [AIRSPEED_MIN, AIRSPEED_MAX], as TECS holds it."""
        return min(max(eas_m_s, self.AIRSPEED_MIN), self.AIRSPEED_MAX)

# Older ArduPilot names: name -> (new name, scale to the new unit)
PARAM_ALIASES = {
    "ARSPD_FBW_MIN": ("AIRSPEED_MIN", 1.0), "ARSPD_FBW_MAX": ("AIRSPEED_MAX", 1.0),
    "TRIM_ARSPD_CM": ("AIRSPEED_CRUISE", 0.01), "LIM_ROLL_CD": ("ROLL_LIMIT_DEG", 0.01),
    "LIM_PITCH_MAX": ("PTCH_LIM_MAX_DEG", 0.01), "LIM_PITCH_MIN": ("PTCH_LIM_MIN_DEG", 0.01),
    "ALT_HOLD_RTL": ("RTL_ALTITUDE", 0.01), "GLIDE_SLOPE_MIN": ("ALT_SLOPE_MIN", 1.0),
}
SITL_ALIASES = {"SIM_ARSPD_RATIO": "PERF_ARSPD_RATIO", "SIM_BATT_VOLTAGE": "PERF_BATT_VOLTAGE"}
"""A SITL vehicle's simulation parameters that are the airframe's performance (its true pitot ratio, its
battery's voltage)."""
SITL_AIRFRAME = {"PERF_MASS_KG": 2.0, "PERF_CD0_AREA_M2": 0.04401, "PERF_INDUCED_N_PA": 75.19,
                 "PERF_CLIMB_FACTOR": 0.8522, "PERF_THRUST_MAX_N": 2.0 * 9.80665 / 0.7, "PERF_PROP_EFF": 0.0,
                 "PERF_AVIONICS_W": 0.0, "PERF_BATT_VOLTAGE": 12.6, "BATT_CAPACITY": 3300.0}
"""ArduPilot SITL's ``plane`` (``libraries/SITL/SIM_Plane.cpp``): its drag polar fitted to eight ArduPlane 4.7
SITL flights (:mod:`uavplan.arduplane.energy`), its throttle-to-current law, SIM_BATT_VOLTAGE's default and
ArduPlane's default BATT_CAPACITY."""
SITL_ARSPD_RATIO = 1.99
"""SIM_ARSPD_RATIO's default in ArduPilot SITL (``libraries/SITL/SITL.cpp``)."""
SITL_ARSPD_RND_PA = 2.0
"""SIM_ARSPD_RND's default [Pa]: the uniform noise SITL adds to its pitot's differential pressure."""
SITL_PORPOISE_CLIMB_M_S = 1.86
"""The rms climb rate of SITL's plane porpoising below its clean airspeed (straight and level at 15 m/s EAS, 125 m,
300 s: tests/fixtures/sitl/straight_15): the path's vertical share costs ``sigma^2 / (2 V^2)`` of the ground
speed, 0.77 % there — the simulator's drift against that flight before the porpoise was modelled."""
SITL_CLEAN_AIRSPEED_M_S = 16.0
"""Below this equivalent airspeed ArduPilot SITL's plane porpoises under ArduPlane's default tuning: flown level
at 125 m for 300 s (benchmarks/sitl_record.py --flights straight), at 13, 14.2 and 15 m/s its climb rate swings
+-1.5-1.9 m/s rms (pitch +-15 deg, 0.7 % of its ground speed lost to the vertical), at 16-22 m/s 0.05-0.09 m/s."""
SITL_PREFIX = "SIM_"
"""Parameters only ArduPilot SITL has: a file or table with any of them describes a SITL vehicle."""
PARAM_NAMES = frozenset(f.name for f in fields(AutopilotParams))
"""Every parameter the model uses, by its current name."""


def canonical_param(name: str, value: float) -> tuple[str, float] | None:
    """(current name, value in the current unit) of a parameter, or None if the model does not use it."""
    name = name.upper()
    if name in PARAM_NAMES:
        return name, value
    if name in PARAM_ALIASES:
        new, scale = PARAM_ALIASES[name]
        return new, value * scale
    if name in SITL_ALIASES:
        return SITL_ALIASES[name], value
    return None


def load_param_file(path: str | Path) -> dict[str, float]:
    """Parameters from an ArduPilot ``.parm`` (``NAME VALUE``) or Mission Planner (``NAME,VALUE``) file.

    Returns only the parameters the model uses (by their current names); errors name
    the file and line.
    """
    p = Path(path)
    text = read_text_file(p, InputError, "parameter file")
    out: dict[str, float] = {}
    sitl, noise = False, SITL_ARSPD_RND_PA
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
        sitl = sitl or name.startswith(SITL_PREFIX)
        if name == "SIM_ARSPD_RND":
            noise = value
        canon = canonical_param(name, value)
        if canon is not None:
            out[canon[0]] = canon[1]
    return with_sitl_sensor(out, noise) if sitl else out


def with_sitl_sensor(params: dict[str, float], noise_pa: float = SITL_ARSPD_RND_PA) -> dict[str, float]:
    """``params`` of an ArduPilot SITL vehicle (it has ``SIM_*`` parameters): its simulated pitot
    (PERF_ARSPD_EAS2TAS = 1, PERF_ARSPD_RATIO = SIM_ARSPD_RATIO or its default, PERF_ARSPD_BIAS_PA = half its
    noise SIM_ARSPD_RND, :func:`uavplan.arduplane.tecs.pitot_bias_factor`), its plane's porpoising floor and the
    porpoise's amplitude (PERF_CLEAN_AIRSPEED, :data:`SITL_CLEAN_AIRSPEED_M_S`; PERF_PORPOISE_CLIMB_M_S,
    :data:`SITL_PORPOISE_CLIMB_M_S`) and its airframe and battery (:data:`SITL_AIRFRAME`),
    unless given."""
    return {"PERF_ARSPD_EAS2TAS": 1.0, "PERF_ARSPD_RATIO": SITL_ARSPD_RATIO, "PERF_ARSPD_BIAS_PA": 0.5 * noise_pa,
            "PERF_CLEAN_AIRSPEED": SITL_CLEAN_AIRSPEED_M_S, "PERF_PORPOISE_CLIMB_M_S": SITL_PORPOISE_CLIMB_M_S,
            **SITL_AIRFRAME, **params}


def airspeed_sensor(p: "AutopilotParams") -> dict[str, object]:
    """The airspeed sensor the model flies ``p`` with: ``model`` is ``"calibrated"`` (a real pitot,
    ARSPD_RATIO its true ratio), ``"sitl"`` (ArduPilot SITL's simulated pitot) or ``"miscalibrated"``
    (a real pitot whose true ratio differs from ARSPD_RATIO), with a line that says it."""
    if p.PERF_ARSPD_EAS2TAS:
        model = "sitl"
        text = (f"ArduPilot SITL's simulated pitot (SIM_ARSPD_RATIO {p.PERF_ARSPD_RATIO:g}, ARSPD_RATIO "
                f"{p.ARSPD_RATIO:g}, zero bias {p.PERF_ARSPD_BIAS_PA:g} Pa; reads EAS / EAS2TAS, so the aircraft "
                "flies EAS2TAS faster than commanded)")
    elif math.isclose(p.PERF_ARSPD_RATIO, p.ARSPD_RATIO, rel_tol=1e-9) and p.PERF_ARSPD_BIAS_PA == 0.0:
        model, text = "calibrated", f"a calibrated pitot (ARSPD_RATIO {p.ARSPD_RATIO:g}; reads EAS)"
    else:
        model = "miscalibrated"
        text = (f"a pitot of true ratio {p.PERF_ARSPD_RATIO:g} read with ARSPD_RATIO {p.ARSPD_RATIO:g} "
                f"(the aircraft flies {100 * (math.sqrt(p.PERF_ARSPD_RATIO / p.ARSPD_RATIO) - 1):+.2f} % "
                "of the command)")
    return {"model": model, "description": text, "PERF_ARSPD_EAS2TAS": p.PERF_ARSPD_EAS2TAS,
            "PERF_ARSPD_RATIO": p.PERF_ARSPD_RATIO, "PERF_ARSPD_BIAS_PA": p.PERF_ARSPD_BIAS_PA,
            "ARSPD_RATIO": p.ARSPD_RATIO}


def _unknown(name: str, where: str) -> InputError:
    hint = difflib.get_close_matches(name, sorted(PARAM_NAMES | set(PARAM_ALIASES)), n=1)
    extra = f" (did you mean {hint[0]}?)" if hint else f"; known: {', '.join(sorted(PARAM_NAMES))}"
    return InputError(f"{where} {name}: not a parameter the autopilot model uses{extra}")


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
        canon = canonical_param(name, number)
        if canon is None:
            raise _unknown(name, "--param")
        out[canon[0]] = canon[1]
    return out


def check_param_table(table: Mapping[str, object], where: str) -> dict[str, float]:
    """Validate a ``{NAME: value}`` table (the scenario's ``[flight] params``); current names out."""
    out: dict[str, float] = {}
    for name, value in table.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{where} {name} = {value!r}: expected a finite number")
        canon = canonical_param(str(name), float(value))
        if canon is None:
            raise _unknown(str(name), where)
        out[canon[0]] = canon[1]
    return with_sitl_sensor(out) if any(str(n).upper().startswith(SITL_PREFIX) for n in table) else out


def params_for(scenario: Scenario, *, file_params: dict[str, float] | None = None,
               overrides: dict[str, float] | None = None) -> AutopilotParams:
    """Scenario limits, ArduPlane defaults, the scenario's ``[flight] params``, the vehicle's file, ``--param``.

    The airspeed sensor is the vehicle file's when one is given (SITL's when it has ``SIM_*`` lines, else a
    calibrated pitot), and PERF_ARSPD_RATIO follows ARSPD_RATIO unless it is given.

    ``scenario`` is a :class:`uavplan.model.scenario.Scenario` (not imported here: the scenario
    imports this module to validate its ``[flight] params``)."""
    uav = scenario.uav
    base = AutopilotParams(AIRSPEED_MIN=uav.speed_min_m_s, AIRSPEED_MAX=uav.speed_max_m_s,
                           AIRSPEED_CRUISE=0.5 * (uav.speed_min_m_s + uav.speed_max_m_s))
    merged = dict(scenario.flight.params)
    if file_params and "PERF_ARSPD_EAS2TAS" not in file_params:   # the vehicle's file says which pitot it has
        merged = {k: v for k, v in merged.items() if not k.startswith("PERF_ARSPD_")
                  and k not in ("PERF_CLEAN_AIRSPEED", "PERF_PORPOISE_CLIMB_M_S")}
    merged.update(file_params or {})
    battery = getattr(scenario, "battery", None)
    if battery is not None and battery.capacity_mah != "auto":
        merged["BATT_CAPACITY"] = float(battery.capacity_mah)
    merged.update(overrides or {})
    if "ARSPD_RATIO" in merged and "PERF_ARSPD_RATIO" not in merged:   # a calibrated pitot: its own ratio
        merged["PERF_ARSPD_RATIO"] = merged["ARSPD_RATIO"]
    if merged.get("PERF_ARSPD_EAS2TAS") == 1.0:     # SITL's simulated pitot: the vehicle is SITL's plane
        merged = {**SITL_AIRFRAME, **merged}
    return replace(base, **merged) if merged else base
