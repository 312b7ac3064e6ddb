"""Typed mission items and missions, independent of any file format.

A :class:`MissionItem` is one MAVLink ``MISSION_ITEM_INT`` with readable field names:
``param1..param4``, then ``latitude_deg``/``longitude_deg``/``altitude_m`` for params 5-7
(for a command without a position they hold params 5-7 as given).  ``None`` means "unset"
(``null`` in a QGC ``.plan``, NaN on the wire) — never NaN in Python.

A :class:`Mission` is the list of items as QGroundControl shows it (no home), plus the home
position and the autopilot flavour.  :meth:`Mission.wire_items` gives the sequence that is
uploaded: ArduPilot keeps its home at seq 0, PX4 has none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

__all__ = [
    "MissionItem", "Mission", "MAV_CMD", "MAV_FRAME", "FLAVOURS", "home_item",
    "is_positional", "is_nav_command", "int_frame_of", "non_int_frame_of",
]

MAV_CMD = {
    "NAV_WAYPOINT": 16, "NAV_LOITER_UNLIM": 17, "NAV_LOITER_TURNS": 18, "NAV_LOITER_TIME": 19,
    "NAV_RETURN_TO_LAUNCH": 20, "NAV_LAND": 21, "NAV_TAKEOFF": 22, "NAV_LOITER_TO_ALT": 31,
    "DO_JUMP": 177, "DO_CHANGE_SPEED": 178, "DO_LAND_START": 189,
    # fence (mission_type 1) and rally (mission_type 2) items
    "NAV_FENCE_RETURN_POINT": 5000, "NAV_FENCE_POLYGON_VERTEX_INCLUSION": 5001,
    "NAV_FENCE_POLYGON_VERTEX_EXCLUSION": 5002, "NAV_FENCE_CIRCLE_INCLUSION": 5003, "NAV_FENCE_CIRCLE_EXCLUSION": 5004,
    "NAV_RALLY_POINT": 5100,
    # commands (COMMAND_LONG), not mission items
    "DO_SET_MODE": 176, "DO_REPOSITION": 192, "DO_SET_MISSION_CURRENT": 224, "MISSION_START": 300,
    "COMPONENT_ARM_DISARM": 400, "GET_HOME_POSITION": 410, "SET_MESSAGE_INTERVAL": 511, "REQUEST_MESSAGE": 512,
    "REQUEST_AUTOPILOT_CAPABILITIES": 520,
}
MAV_FRAME = {
    "GLOBAL": 0, "LOCAL_NED": 1, "MISSION": 2, "GLOBAL_RELATIVE_ALT": 3, "LOCAL_ENU": 4,
    "GLOBAL_INT": 5, "GLOBAL_RELATIVE_ALT_INT": 6, "GLOBAL_TERRAIN_ALT": 10, "GLOBAL_TERRAIN_ALT_INT": 11,
}
FLAVOURS = ("ardupilot", "px4")

_INT_OF = {0: 5, 3: 6, 10: 11}
_NON_INT_OF = {v: k for k, v in _INT_OF.items()}
_GLOBAL_FRAMES = {0, 3, 5, 6, 10, 11}
# DO_ commands that carry a position (MAVLink common.xml): LAND_START, REPOSITION, SET_ROI_LOCATION, SET_ROI
_POSITIONAL_DO = {189, 192, 195, 201}
# the fence's and the rally points' items (mission types 1 and 2) carry positions too
_POSITIONAL_FENCE_RALLY = {5000, 5001, 5002, 5003, 5004, 5100}


def is_nav_command(command: int) -> bool:
    """Whether ``command`` is a NAV command (MAV_CMD_NAV_*, ids below 100): the items ArduPilot's mission
    flies one at a time (``AP_Mission::is_nav_cmd``); DO and CONDITION commands run beside them."""
    return command < 100


def is_positional(command: int) -> bool:
    """Whether params 5-7 of ``command`` are a position (NAV commands and a few DO commands)."""
    return is_nav_command(command) or command in _POSITIONAL_DO or command in _POSITIONAL_FENCE_RALLY


def int_frame_of(frame: int) -> int:
    """The ``*_INT`` form of a global frame (0 -> 5, 3 -> 6, 10 -> 11); others unchanged."""
    return _INT_OF.get(frame, frame)


def non_int_frame_of(frame: int) -> int:
    """The non-INT form of a global frame (5 -> 0, 6 -> 3, 11 -> 10); others unchanged."""
    return _NON_INT_OF.get(frame, frame)


def _check_number(name: str, value: Any, *, allow_none: bool = True) -> float | None:
    if value is None:
        if allow_none:
            return None
        raise ValueError(f"{name} must be set")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} = {value!r}: expected a number")
    value = float(value)
    if math.isnan(value):
        return None  # NaN is MAVLink's "unset": normalise it to None
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value!r}: must be finite")
    return value


@dataclass(frozen=True, kw_only=True)
class MissionItem:
    """One mission item (MAVLink MISSION_ITEM_INT), MAVSDK-style names, None = unset.

    command : int — MAV_CMD
    frame : int — MAV_FRAME as stored (files use 0/3/10; the wire may use 5/6/11)
    param1..param4 : float or None
    latitude_deg, longitude_deg : float or None — params 5/6 (degrees for a global frame)
    altitude_m : float or None — param 7; AMSL for frames 0/5, relative to home for 3/6,
        above terrain for 10/11
    autocontinue, current : bool
    extras : mapping — format-specific fields kept only to write a read file back unchanged
    """

    command: int
    frame: int
    param1: float | None = 0.0
    param2: float | None = 0.0
    param3: float | None = 0.0
    param4: float | None = 0.0
    latitude_deg: float | None = 0.0
    longitude_deg: float | None = 0.0
    altitude_m: float | None = 0.0
    autocontinue: bool = True
    current: bool = False
    extras: Mapping[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for name in ("command", "frame"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 65535:
                raise ValueError(f"{name} = {v!r}: expected an integer 0..65535")
        for name in ("param1", "param2", "param3", "param4", "latitude_deg", "longitude_deg", "altitude_m"):
            object.__setattr__(self, name, _check_number(name, getattr(self, name)))
        if self.frame in _GLOBAL_FRAMES and is_positional(self.command):
            lat, lon = self.latitude_deg, self.longitude_deg
            if lat is not None and not -90.0 <= lat <= 90.0:
                raise ValueError(f"latitude_deg = {lat!r}: must be within [-90, 90]")
            if lon is not None and not -180.0 <= lon <= 180.0:
                raise ValueError(f"longitude_deg = {lon!r}: must be within [-180, 180]")

    @property
    def params(self) -> list[float | None]:
        """The seven params in MAVLink order."""
        return [self.param1, self.param2, self.param3, self.param4, self.latitude_deg, self.longitude_deg,
                self.altitude_m]

    @classmethod
    def from_params(cls, command: int, frame: int, params, **kw) -> "MissionItem":
        p = list(params) + [0.0] * (7 - len(params))
        return cls(command=command, frame=frame, param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                   latitude_deg=p[4], longitude_deg=p[5], altitude_m=p[6], **kw)

    @property
    def positional(self) -> bool:
        return self.frame in _GLOBAL_FRAMES and is_positional(self.command)

    def same_as(self, other: "MissionItem", *, tol_deg: float = 1e-7, tol_m: float = 1e-3,
                tol_param: float = 1e-6) -> str | None:
        """None if equivalent within tolerances, else a one-line description of the difference."""
        if self.command != other.command:
            return f"command {self.command} != {other.command}"
        if non_int_frame_of(self.frame) != non_int_frame_of(other.frame):
            return f"frame {self.frame} != {other.frame}"
        if bool(self.autocontinue) != bool(other.autocontinue):
            return f"autocontinue {self.autocontinue} != {other.autocontinue}"
        names = ("param1", "param2", "param3", "param4", "latitude_deg", "longitude_deg", "altitude_m")
        for name in names:
            a, b = getattr(self, name), getattr(other, name)
            if (a is None) != (b is None):
                # An unset param and a zero are not the same instruction, except in params 5-7
                # of a command without a position, which the vehicle ignores.
                if name in names[4:] and not self.positional and (a or 0.0) == 0.0 and (b or 0.0) == 0.0:
                    continue
                return f"{name} {a!r} != {b!r}"
            if a is None:
                continue
            tol = tol_deg if name in ("latitude_deg", "longitude_deg") and self.positional else (
                tol_m if name == "altitude_m" else tol_param * max(1.0, abs(a)))
            if abs(a - b) > tol:
                return f"{name} {a!r} != {b!r}"
        return None


def home_item(latitude_deg: float, longitude_deg: float, alt_amsl_m: float, *, current: bool = False) -> MissionItem:
    """The home position as ArduPilot stores it at seq 0 (NAV_WAYPOINT, frame GLOBAL, AMSL)."""
    return MissionItem(command=MAV_CMD["NAV_WAYPOINT"], frame=MAV_FRAME["GLOBAL"], param4=0.0,
                       latitude_deg=latitude_deg, longitude_deg=longitude_deg, altitude_m=alt_amsl_m,
                       current=current)


@dataclass(frozen=True, kw_only=True)
class Mission:
    """A mission: items as QGroundControl lists them (no home), home, and flavour.

    items : tuple of MissionItem
    home : MissionItem or None — the home position (NAV_WAYPOINT, frame 0, AMSL)
    autopilot : "ardupilot" (home uploaded at seq 0) or "px4" (no home item)
    vehicle_type : int — MAV_TYPE (1 = fixed wing)
    cruise_speed_m_s, hover_speed_m_s : float — QGC plan defaults
    planned_time_s : mapping wire seq -> planned arrival time [s] relative to service start
    geofence, rally_points : raw QGC sections, kept to write a read file back unchanged
    """

    items: tuple[MissionItem, ...]
    home: MissionItem | None = None
    flavour: str = "ardupilot"
    vehicle_type: int = 1
    cruise_speed_m_s: float = 15.0
    hover_speed_m_s: float = 5.0
    planned_time_s: Mapping[int, float] = field(default_factory=dict)
    geofence: Mapping[str, Any] | None = None
    rally_points: Mapping[str, Any] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        if self.flavour not in FLAVOURS:
            raise ValueError(f"flavour = {self.flavour!r}: use one of {', '.join(FLAVOURS)}")
        object.__setattr__(self, "items", tuple(self.items))

    @property
    def seq_offset(self) -> int:
        """Wire seq of ``items[0]``: 1 for ArduPilot (home at 0), else 0."""
        return 1 if self.flavour == "ardupilot" else 0

    def wire_items(self) -> list[MissionItem]:
        """Items in upload order (seq = index): ArduPilot's home first, then the items."""
        if self.flavour == "ardupilot":
            home = self.home or home_item(0.0, 0.0, 0.0)
            return [replace(home, current=False)] + list(self.items)
        return list(self.items)
