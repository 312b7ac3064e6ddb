"""mission_io — everything MAVLink- and file-shaped: the mission builder, file formats, transfer.

Layer: above :mod:`uavplan.optimise` (it exports plans) and :mod:`uavplan.arduplane` (whose
mission items it writes and whose timing it commands); never imports :mod:`sim`; only
:mod:`uavplan.app` imports it.

Conventions (stated once, here): the *local frame* is the scenario's (x east, y north,
z up, metres, azimuthal-equidistant about ``[origin]`` on WGS84); geodetic coordinates are
WGS84 latitude/longitude in degrees; altitudes are metres above mean sea level (AMSL) or
relative to home, as each name says (``alt_amsl_m``, ``alt_rel_m``).  MAVLink integer
coordinates are ``round(deg * 1e7)``.
"""
