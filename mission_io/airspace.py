"""The ``[airspace]`` fence and rally points as the ground stations and the autopilot keep them.

* QGroundControl's ``.plan``: ``geoFence`` version 2 — ``polygons`` [{``inclusion``, ``polygon`` [[lat, lon], ...],
  ``version`` 1}], ``circles`` [{``circle`` {``center`` [lat, lon], ``radius``}, ``inclusion``, ``version`` 1}] — and
  ``rallyPoints`` version 2 — ``points`` [[lat, lon, alt], ...] (QGCFencePolygon / QGCFenceCircle /
  RallyPointController ``saveToJson``).
* MAVLink: the fence is mission type 1 — one ``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION`` (5001) or ``_EXCLUSION``
  (5002) per vertex with the polygon's vertex count in param1, ``MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION`` (5003) or
  ``_EXCLUSION`` (5004) with the radius in param1, frame GLOBAL, z 0 (ArduPilot's MissionItemProtocol_Fence reads
  them back so); the rally points mission type 2 — ``MAV_CMD_NAV_RALLY_POINT`` (5100), frame GLOBAL_RELATIVE_ALT,
  z the height above home.  ArduPilot stores a circle's radius and a rally point's height in whole metres: both are
  written rounded, and every item with autocontinue 0 (what ArduPilot sends back), so the read-back is equal.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from uavplan.arduplane.mission import MAV_CMD, MAV_FRAME, MissionItem
from uavplan.errors import MissionFormatError
from uavplan.frames import LocalFrame
from uavplan.model import airspace as air

__all__ = ["qgc_geofence", "qgc_rally_points", "fence_items", "rally_items", "fence_breaches", "MISSION_TYPE_FENCE",
           "MISSION_TYPE_RALLY"]

MISSION_TYPE_FENCE, MISSION_TYPE_RALLY = 1, 2


def qgc_geofence(scenario) -> dict[str, Any]:
    """``geoFence`` of a ``.plan`` for the scenario's ``[airspace]`` (the stand-off moves with its vessels: it is
    not a fence an autopilot can hold, and is not written)."""
    a = scenario.airspace
    polygons = []
    if a.inclusion_geo:
        polygons.append({"inclusion": True, "polygon": [[lat, lon] for lat, lon in a.inclusion_geo], "version": 1})
    for poly in a.exclusions_geo:
        polygons.append({"inclusion": False, "polygon": [[lat, lon] for lat, lon in poly], "version": 1})
    circles = [{"circle": {"center": [lat, lon], "radius": float(round(radius))}, "inclusion": bool(inclusion),
                "version": 1} for lat, lon, radius, inclusion in a.circles_geo]
    return {"circles": circles, "polygons": polygons, "version": 2}


def qgc_rally_points(scenario) -> dict[str, Any]:
    return {"points": [[lat, lon, float(round(alt))] for lat, lon, alt in scenario.airspace.rally_geo], "version": 2}


def _where(source: str, what: str) -> str:
    return f"{source}: {what}"


def fence_items(geofence: Mapping[str, Any] | None, *, source: str = "plan") -> list[MissionItem]:
    """The fence's MAVLink items (mission type 1) of a ``.plan``'s ``geoFence`` section."""
    if not geofence:
        return []
    items = []
    for k, poly in enumerate(geofence.get("polygons") or []):
        try:
            vertices = [(float(p[0]), float(p[1])) for p in poly["polygon"]]
            inclusion = bool(poly["inclusion"])
        except (KeyError, TypeError, ValueError, IndexError):
            raise MissionFormatError(_where(source, f"geoFence polygons[{k}]: expected inclusion and polygon "
                                                    "[[lat, lon], ...]")) from None
        if len(vertices) < 3:
            raise MissionFormatError(_where(source, f"geoFence polygons[{k}]: a polygon needs at least 3 vertices"))
        cmd = MAV_CMD["NAV_FENCE_POLYGON_VERTEX_INCLUSION" if inclusion else "NAV_FENCE_POLYGON_VERTEX_EXCLUSION"]
        items += [MissionItem(command=cmd, frame=MAV_FRAME["GLOBAL"], param1=float(len(vertices)), latitude_deg=lat,
                              autocontinue=False,
                              longitude_deg=lon, altitude_m=0.0) for lat, lon in vertices]
    for k, circ in enumerate(geofence.get("circles") or []):
        try:
            lat, lon = (float(v) for v in circ["circle"]["center"][:2])
            radius = float(circ["circle"]["radius"])
            inclusion = bool(circ["inclusion"])
        except (KeyError, TypeError, ValueError, IndexError):
            raise MissionFormatError(_where(source, f"geoFence circles[{k}]: expected circle {{center, radius}} and "
                                                    "inclusion")) from None
        cmd = MAV_CMD["NAV_FENCE_CIRCLE_INCLUSION" if inclusion else "NAV_FENCE_CIRCLE_EXCLUSION"]
        items.append(MissionItem(command=cmd, frame=MAV_FRAME["GLOBAL"], param1=float(round(radius)), latitude_deg=lat,
                                 autocontinue=False,
                                 longitude_deg=lon, altitude_m=0.0))
    return items


def rally_items(rally: Mapping[str, Any] | None, *, source: str = "plan") -> list[MissionItem]:
    """The rally points' MAVLink items (mission type 2) of a ``.plan``'s ``rallyPoints`` section."""
    out = []
    for k, p in enumerate((rally or {}).get("points") or []):
        try:
            lat, lon, alt = float(p[0]), float(p[1]), float(p[2])
        except (TypeError, ValueError, IndexError):
            raise MissionFormatError(_where(source, f"rallyPoints points[{k}]: expected [lat, lon, alt]")) from None
        out.append(MissionItem(command=MAV_CMD["NAV_RALLY_POINT"], frame=MAV_FRAME["GLOBAL_RELATIVE_ALT"],
                               autocontinue=False, latitude_deg=lat, longitude_deg=lon, altitude_m=float(round(alt))))
    return out


def fence_breaches(mission, *, step_m: float = 5.0) -> list[str]:
    """Where the mission's own legs — home, takeoff, every positional NAV item in order, home again — cross its
    ``geoFence`` (leave an inclusion zone, enter an exclusion zone), as the straight lines between them: what an
    autopilot enforcing that fence would breach.  Empty without a fence or without a breach."""
    geofence = mission.geofence or {}
    if not (geofence.get("polygons") or geofence.get("circles")) or mission.home is None:
        return []
    home = mission.home
    frame = LocalFrame(home.latitude_deg, home.longitude_deg, 0.0)

    def local(lat, lon):
        x, y, _ = frame.geodetic_to_local(lat, lon, 0.0)
        return float(x), float(y)

    polygons = [("the operating area" if p.get("inclusion") else f"keep-out polygon {k}",
                 [q[:2] for q in p["polygon"]], bool(p.get("inclusion")))
                for k, p in enumerate(geofence.get("polygons") or [], start=1)]
    circles = [("the operating circle" if c.get("inclusion") else f"keep-out circle {k}", *c["circle"]["center"][:2],
                float(c["circle"]["radius"]), bool(c.get("inclusion")))
               for k, c in enumerate(geofence.get("circles") or [], start=1)]
    zones = air.zones_of(frame, polygons, circles)
    points = [("home", local(home.latitude_deg, home.longitude_deg))]
    for seq, it in enumerate(mission.items, start=mission.seq_offset):
        if it.positional and (it.latitude_deg or it.longitude_deg) and it.command < 100:
            points.append((f"item {seq}", local(it.latitude_deg, it.longitude_deg)))
    points.append(("home", points[0][1]))
    out = []
    for (_, a), (name, b) in zip(points, points[1:]):
        pts = air.segment_points(a, b, step_m)
        for z in zones:
            c = air.clearance_m(z, pts)
            if float(np.min(c)) < 0.0:
                how = "leaves" if z.inclusion else "enters"
                out.append(f"the leg into {name} {how} {z.name} by {-float(np.min(c)):.0f} m")
    return out
