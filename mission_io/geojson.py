"""GeoJSON (RFC 7946) of an exported mission: the flown track and the timed waypoints.

One ``FeatureCollection``: a ``LineString`` "uav track" through home, the takeoff point and
every slot waypoint; a ``LineString`` "ship track"; a ``Point`` per slot waypoint with
``seq``, ``slot``, ``t_s``, ``speed_m_s`` (commanded on the leg into it), ``power_w``,
``power_dbm``, ``snr_db`` and ``rate_bps_hz``.  Coordinates are [longitude, latitude,
altitude] with 8 decimals; altitudes are metres above mean sea level
(``"altitude_reference": "AMSL"`` in each feature), not above the ellipsoid.
"""

from __future__ import annotations

import json
from typing import Any

from mission_io.build import ExportedMission
from uavplan.optimise.result import PlanResult
from uavplan.units import w_to_dbm

__all__ = ["geojson_document", "write_geojson"]


def _coord(lat: float, lon: float, alt: float) -> list[float]:
    return [round(float(lon), 8), round(float(lat), 8), round(float(alt), 3)]


def geojson_document(exp: ExportedMission, plan: PlanResult, doc: dict[str, Any] | None = None) -> dict[str, Any]:
    sc = plan.scenario
    frame = sc.frame
    track = [_coord(*exp.home_geo), _coord(*exp.takeoff_geo)] + [_coord(*g) for g in exp.waypoints_geo]
    ship = frame.pos_local_to_geodetic(plan.ship_m)
    slots = (doc or {}).get("slots", [])
    features = [
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": track},
         "properties": {"name": "uav track", "altitude_reference": "AMSL", "launch_lead_s": round(exp.launch_lead_s, 3),
                        "transit_distance_m": round(exp.transit_distance_m, 3), "autopilot": exp.mission.flavour,
                        "min_rate_bps_hz": plan.min_rate_bps_hz, "min_snr_db": plan.min_snr_db,
                        "flat_earth": exp.flat_earth}},
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [_coord(*g) for g in ship]},
         "properties": {"name": "ship track", "altitude_reference": "AMSL"}},
    ]
    for k, (g, slot, seq) in enumerate(zip(exp.waypoints_geo, exp.waypoint_slots, exp.waypoint_seqs)):
        end = slot >= len(plan.power_w)  # an autopilot-model plan's last waypoint ends the service
        props = {"name": "service end" if end else f"slot {int(slot)}", "seq": int(seq), "slot": int(slot),
                 "t_s": float(slot * sc.time.slot_s),
                 "power_w": None if end else float(plan.power_w[slot]),
                 "power_dbm": None if end else round(float(w_to_dbm(plan.power_w[slot])), 6),
                 "speed_m_s": round(float(exp.leg_speeds_m_s[k - 1]), 6) if k > 0 else None,
                 "altitude_reference": "AMSL"}
        if slot < len(slots):
            props["snr_db"] = slots[slot]["snr_db"]
            props["rate_bps_hz"] = slots[slot]["rate_bps_hz"]
        features.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": _coord(*g)},
                         "properties": props})
    return {"type": "FeatureCollection", "features": features}


def write_geojson(exp: ExportedMission, plan: PlanResult, doc: dict[str, Any] | None = None) -> str:
    return json.dumps(geojson_document(exp, plan, doc), indent=1, allow_nan=False) + "\n"


