"""sim — the fixed-wing check: fly a mission with the autopilot model of :mod:`uavplan.arduplane`
and judge it (feasibility, timing, and the ship's rate along the flown path)."""
