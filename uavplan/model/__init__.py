"""uavplan.model — the problem: the scenario, the channel, the exact ergodic rate, the vehicle.

:mod:`.scenario` (TOML -> a validated, frozen :class:`~.scenario.Scenario` that knows its local
frame and where the ship and the protected users are at every slot), :mod:`.channel` (the link
budget as linear SI arrays), :mod:`.rate` (the exact ergodic rate of a Rician channel),
:mod:`.kinematics` (the paper's discretised double integrator) and :mod:`.vehicle` (the
vehicle's ArduPilot parameters and parameter files).

Layer: above :mod:`uavplan.voyage` and the foundation; below everything that plans or flies.
"""
