"""sim — the check and the simulated vehicle: the missions flown with :mod:`uavplan.arduplane`.

:mod:`.check` flies a mission (or takes a recorded flight) and judges it, rule by rule
(feasibility, timing, the ship's rate and the interference along the flown path);
:mod:`.comms` evaluates the links along a track; :mod:`.vehicle` serves the simulator as an
ArduPlane-like MAVLink vehicle (``uavplan sim-vehicle``); :mod:`.monitor` follows a real flight
on the plan's clock (``uavplan fly``).

Layer: above :mod:`mission_io`; only :mod:`uavplan.app` imports it.
"""
