"""uavplan — communication-aware trajectory and power planning for fixed-wing relay UAVs.

Pipeline: scenario (TOML) -> plan (trajectory + power) -> mission files -> upload / check.

Layers, lowest first (README, *Architecture*): the foundation (:mod:`.errors`, :mod:`.units`,
:mod:`.frames`, :mod:`.output`) <- :mod:`.voyage` <- :mod:`.model` <- :mod:`.arduplane` <-
:mod:`.optimise` <- :mod:`mission_io` <- :mod:`sim` <- :mod:`.app`; a module imports only from its
own layer or below, so only the application imports :mod:`mission_io` or :mod:`sim`.

Conventions, stated once: positions are in the scenario's local frame (x east, y north,
z up, metres; azimuthal-equidistant about the scenario origin; z is height above the
origin's datum).  Every physical quantity carries its unit in its name (``power_w``,
``power_dbm``, ``speed_m_s``); :mod:`uavplan.units` is the only place that converts.
"""

__version__ = "0.1.0"
