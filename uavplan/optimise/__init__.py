"""uavplan.optimise — the solvers: a scenario in, a plan (trajectory and power) out.

The paper's method and the fast reformulation (:mod:`.power`, :mod:`.trajectory`, :mod:`.starts`,
:mod:`.solve`), the ``autopilot`` flight model's flown representation and its solver
(:mod:`.flown`, :mod:`.waypoints`, :mod:`.legstep`, :mod:`.flyable`), the ``result.json`` document
(:mod:`.result`) and the entry point :func:`.planner.plan_scenario`.

Layer: above :mod:`uavplan.arduplane` (whose envelope bounds the flyable plans); never imports
:mod:`mission_io` or :mod:`sim`.
"""
