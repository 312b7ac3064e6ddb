"""uavplan.arduplane — the one model of what ArduPlane flies.

The planner takes its limits from here (:mod:`.envelope`), the exporter times legs and the
launch with it, and the simulator (:mod:`sim`) integrates its laws in time: parameters with
ArduPilot's names (:mod:`.params`), TECS speed and height control (:mod:`.tecs`), L1 lateral
guidance and waypoint switching (:mod:`.l1`), and NAV_TAKEOFF (:mod:`.takeoff`).  Each law
cites the ArduPilot source it follows.
"""
