"""QGroundControl ``.plan`` files (JSON), as ``PlanMasterController``/``MissionController`` write them.

Writer: ``fileType "Plan"``, ``version 1``, ``groundStation``, ``mission`` (version 2:
``cruiseSpeed``, ``firmwareType`` 3 = ArduPilot / 12 = PX4, ``globalPlanAltitudeMode``,
``hoverSpeed``, ``items``, ``plannedHomePosition`` [lat, lon, AMSL], ``vehicleType``),
``geoFence`` and ``rallyPoints`` (version 2, empty) — QGC rejects a file without all three.
Each item is a ``SimpleItem`` with ``autoContinue``, ``command``, ``doJumpId`` (1-based),
``frame``, ``params`` (7 values, ``null`` for unset) and, for items with a position,
``Altitude``, ``AltitudeMode`` (1 relative, 2 AMSL) and ``AMSLAltAboveTerrain``.  Keys are
sorted as QGC sorts them.  Home is not an item: it is ``plannedHomePosition``.

Reader: the current form and the legacy one (``coordinate`` [lat, lon, alt] + 4 params),
geoFence/rallyPoints versions 1 and 2 (kept as read, so a file is written back unchanged).
``ComplexItem`` (surveys, corridor scans) is refused with the item named.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal, overload

from uavplan.arduplane.mission import Mission, MissionItem, home_item, is_positional
from uavplan.errors import MissionFormatError, read_text_file

__all__ = ["qgc_plan_document", "write_qgc_plan", "read_qgc_plan", "parse_qgc_plan", "FIRMWARE_TYPES"]

FIRMWARE_TYPES = {"ardupilot": 3, "px4": 12}
_AUTOPILOT_OF = {3: "ardupilot", 12: "px4"}
_ALT_MODE = {3: 1, 6: 1, 0: 2, 5: 2, 10: 4, 11: 4}  # frame -> QGC AltitudeMode


def _item_json(item: MissionItem, jump_id: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    extras = dict(item.extras)
    has_alt_keys = "AltitudeMode" in extras or (item.positional and is_positional(item.command))
    if has_alt_keys:
        out["AMSLAltAboveTerrain"] = extras.get("AMSLAltAboveTerrain")
        out["Altitude"] = extras.get("Altitude", item.altitude_m)
        out["AltitudeMode"] = extras.get("AltitudeMode", _ALT_MODE.get(item.frame, 1))
    out["autoContinue"] = bool(item.autocontinue)
    out["command"] = item.command
    out["doJumpId"] = extras.get("doJumpId", jump_id)
    out["frame"] = item.frame
    out["params"] = item.params
    out["type"] = "SimpleItem"
    return out


def qgc_plan_document(mission: Mission, *, ground_station: str = "uavplan") -> dict[str, Any]:
    """The ``.plan`` JSON document of a mission."""
    home = mission.home
    planned_home = [home.latitude_deg, home.longitude_deg, home.altitude_m] if home else [0.0, 0.0, 0.0]
    relative = any(it.frame in (3, 6) for it in mission.items if it.positional)
    return {
        "fileType": "Plan",
        "geoFence": dict(mission.geofence) if mission.geofence is not None else
        {"circles": [], "polygons": [], "version": 2},
        "groundStation": ground_station,
        "mission": {
            "cruiseSpeed": mission.cruise_speed_m_s,
            "firmwareType": FIRMWARE_TYPES[mission.flavour],
            "globalPlanAltitudeMode": 1 if relative else 2,
            "hoverSpeed": mission.hover_speed_m_s,
            "items": [_item_json(it, i + 1) for i, it in enumerate(mission.items)],
            "plannedHomePosition": planned_home,
            "vehicleType": mission.vehicle_type,
            "version": 2,
        },
        "rallyPoints": dict(mission.rally_points) if mission.rally_points is not None else
        {"points": [], "version": 2},
        "version": 1,
    }


def write_qgc_plan(mission: Mission, path: str | Path | None = None) -> str:
    """Serialise to ``.plan`` text (and write it to ``path`` if given).  Returns the text."""
    text = json.dumps(qgc_plan_document(mission), indent=4, allow_nan=False) + "\n"
    if path is not None:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
    return text


def _fail(source: str, where: str, message: str) -> MissionFormatError:
    return MissionFormatError(f"{source}: {where}: {message}")


@overload
def _number(source: str, where: str, value: Any, *, allow_null: Literal[False]) -> float: ...
@overload
def _number(source: str, where: str, value: Any, *, allow_null: bool = True) -> float | None: ...
def _number(source: str, where: str, value: Any, *, allow_null: bool = True) -> float | None:
    if value is None and allow_null:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(source, where, f"expected a number, got {json.dumps(value)}")
    return float(value)


def _parse_item(source: str, index: int, raw: Any) -> MissionItem:
    where = f"mission.items[{index}]"
    if not isinstance(raw, dict):
        raise _fail(source, where, "expected an object")
    kind = raw.get("type")
    if kind == "ComplexItem":
        raise _fail(source, where, f"ComplexItem ({raw.get('complexItemType', '?')}) is not supported; "
                    "in QGroundControl convert it to simple waypoints first")
    if kind != "SimpleItem":
        raise _fail(source, f"{where}.type", f"expected \"SimpleItem\", got {json.dumps(kind)}")
    for key in ("command", "frame", "params"):
        if key not in raw:
            raise _fail(source, where, f"missing key \"{key}\"")
    for key in ("command", "frame"):
        if isinstance(raw[key], bool) or not isinstance(raw[key], int):
            raise _fail(source, f"{where}.{key}", f"expected an integer, got {json.dumps(raw[key])}")
    params = raw["params"]
    if not isinstance(params, list):
        raise _fail(source, f"{where}.params", "expected an array")
    extras: dict[str, Any] = {"doJumpId": raw.get("doJumpId")}
    if "coordinate" in raw:  # legacy form: 4 params + coordinate
        coord = raw["coordinate"]
        if not isinstance(coord, list) or len(coord) != 3:
            raise _fail(source, f"{where}.coordinate", "expected [latitude, longitude, altitude]")
        if len(params) != 4:
            raise _fail(source, f"{where}.params", f"legacy item: expected 4 params, got {len(params)}")
        values = [_number(source, f"{where}.params[{k}]", v) for k, v in enumerate(params)]
        values += [_number(source, f"{where}.coordinate[{k}]", v) for k, v in enumerate(coord)]
        extras["legacy"] = True
    else:
        if len(params) != 7:
            raise _fail(source, f"{where}.params", f"expected 7 params, got {len(params)}")
        values = [_number(source, f"{where}.params[{k}]", v) for k, v in enumerate(params)]
    for key in ("Altitude", "AltitudeMode", "AMSLAltAboveTerrain"):
        if key in raw:
            extras[key] = raw[key]
    auto = raw.get("autoContinue", True)
    if not isinstance(auto, bool):
        raise _fail(source, f"{where}.autoContinue", f"expected true or false, got {json.dumps(auto)}")
    try:
        return MissionItem.from_params(raw["command"], raw["frame"], values, autocontinue=auto, extras=extras)
    except ValueError as exc:
        raise _fail(source, where, str(exc)) from None


def parse_qgc_plan(text: str, *, source: str = "plan") -> Mission:
    """Parse ``.plan`` text into a :class:`Mission`."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFormatError(f"{source}:{exc.lineno}:{exc.colno}: not valid JSON: {exc.msg}") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise _fail(source, "fileType", "not a QGroundControl plan (expected \"fileType\": \"Plan\")")
    for key in ("mission", "geoFence", "rallyPoints"):
        if key not in doc:
            raise _fail(source, key, "missing section (QGroundControl requires mission, geoFence and rallyPoints)")
    mission = doc["mission"]
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise _fail(source, "mission.items", "expected an array of items")
    if mission.get("version") not in (2,):
        raise _fail(source, "mission.version", f"unsupported version {json.dumps(mission.get('version'))} (expected 2)")
    firmware = mission.get("firmwareType", 12)
    flavour = _AUTOPILOT_OF.get(firmware, "px4")
    items = tuple(_parse_item(source, i, raw) for i, raw in enumerate(mission["items"]))
    home = None
    php = mission.get("plannedHomePosition")
    if php is not None:
        if not isinstance(php, list) or len(php) != 3:
            raise _fail(source, "mission.plannedHomePosition", "expected [latitude, longitude, altitude AMSL]")
        lat, lon, alt = (_number(source, f"mission.plannedHomePosition[{k}]", v, allow_null=False)
                         for k, v in enumerate(php))
        try:
            home = home_item(lat, lon, alt)
        except ValueError as exc:
            raise _fail(source, "mission.plannedHomePosition", str(exc)) from None
    return Mission(items=items, home=home, flavour=flavour, vehicle_type=int(mission.get("vehicleType", 1)),
                   cruise_speed_m_s=float(mission.get("cruiseSpeed", 15.0)),
                   hover_speed_m_s=float(mission.get("hoverSpeed", 5.0)),
                   geofence=doc["geoFence"], rally_points=doc["rallyPoints"], source=source)


def read_qgc_plan(path: str | Path) -> Mission:
    """Read a ``.plan`` file; errors name the file and the offending key."""
    return parse_qgc_plan(read_text_file(path, MissionFormatError), source=str(path))
