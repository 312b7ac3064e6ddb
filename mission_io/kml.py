"""KML 2.2 for Google Earth: UAV track (absolute altitude), ship track, timed waypoints.

``altitudeMode absolute`` means metres above mean sea level, which is what the mission's
AMSL altitudes are.  Coordinates are ``lon,lat,alt`` with 8 decimals.
"""

from __future__ import annotations

from xml.sax.saxutils import escape

from mission_io.build import ExportedMission
from uavplan.optimise.result import PlanResult
from uavplan.units import w_to_dbm

__all__ = ["write_kml"]


def _c(lat: float, lon: float, alt: float) -> str:
    return f"{lon:.8f},{lat:.8f},{alt:.3f}"


def write_kml(exp: ExportedMission, plan: PlanResult) -> str:
    sc = plan.scenario
    frame = sc.frame
    home = exp.home_geo
    track = " ".join([_c(*home)] + [_c(*g) for g in exp.waypoints_geo])
    ship = " ".join(_c(*g) for g in frame.pos_local_to_geodetic(plan.ship_m))
    marks = []
    for k, (g, slot, seq) in enumerate(zip(exp.waypoints_geo, exp.waypoint_slots, exp.waypoint_seqs)):
        speed = f"{exp.leg_speeds_m_s[k - 1]:.2f} m/s" if k > 0 else "transit"
        power = (f"power {float(w_to_dbm(plan.power_w[slot])):.2f} dBm" if slot < len(plan.power_w)
                 else "service ends")
        desc = f"seq {int(seq)}, t = {slot * plan.scenario.time.slot_s:.1f} s, speed {speed}, {power}"
        marks.append(f"""  <Placemark><name>slot {int(slot)}</name><description>{escape(desc)}</description>
   <styleUrl>#wp</styleUrl><Point><altitudeMode>absolute</altitudeMode><coordinates>{_c(*g)}</coordinates></Point>
  </Placemark>""")
    summary = f"min rate {plan.min_rate_bps_hz:.3f} bit/s/Hz; launch {exp.launch_lead_s:.0f} s before service"
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2">
 <Document>
  <name>uavplan mission</name>
  <description>{escape(summary)}</description>
  <Style id="uav"><LineStyle><color>ff00aa00</color><width>3</width></LineStyle></Style>
  <Style id="ship"><LineStyle><color>ffff0000</color><width>2</width></LineStyle></Style>
  <Style id="wp"><IconStyle><scale>0.6</scale></IconStyle></Style>
  <Placemark><name>home</name><Point><altitudeMode>absolute</altitudeMode><coordinates>{_c(*home)}</coordinates></Point></Placemark>
  <Placemark><name>uav track</name><styleUrl>#uav</styleUrl>
   <LineString><altitudeMode>absolute</altitudeMode><coordinates>{track}</coordinates></LineString></Placemark>
  <Placemark><name>ship track</name><styleUrl>#ship</styleUrl>
   <LineString><altitudeMode>absolute</altitudeMode><coordinates>{ship}</coordinates></LineString></Placemark>
{chr(10).join(marks)}
 </Document>
</kml>
"""
