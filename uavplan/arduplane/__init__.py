"""uavplan.arduplane — the one model of what ArduPlane flies.

The planner takes its limits from here (:mod:`.envelope`), the exporter times legs and the
launch with it (:mod:`.timing`), and the simulator integrates its laws in time
(:mod:`.aircraft`, :mod:`.flight`): mission items as ArduPilot stores them (:mod:`.mission`),
TECS speed and height control (:mod:`.tecs`), L1 lateral guidance and waypoint switching
(:mod:`.l1`), NAV_TAKEOFF (:mod:`.takeoff`), on the vehicle's parameters
(:mod:`uavplan.model.vehicle`).  Each law cites the ArduPilot source it follows.

Layer: above :mod:`uavplan.model`; below :mod:`uavplan.optimise`, :mod:`mission_io` and
:mod:`sim`, which all fly with it — one copy of the flight model, so they cannot drift.
"""
