"""A ship's voyage plan in the route exchange format of IEC 61174 (RTZ 1.0, 1.1, 1.2; RTZP, its zip container).

:func:`read_rtz` reads a file into a :class:`Route`: its waypoints (position, turn radius, the geometry and the
speeds of the leg that ends at each), and its schedules (``manual`` and ``calculated``: ETD, ETA, stay and speed
per waypoint).  A file is accepted only when it is RTZ:

* the root is ``route`` in one of the three published namespaces (``http://www.cirm.org/RTZ/1/0`` ... ``/1/2``)
  with the matching ``version``;
* it validates against that version's XML schema (the CIRM working group's XSDs, shipped in
  ``uavplan/voyage/rtz_schemas``; validated with ``xmlschema``): every type, range and enumeration the
  schema states (a leg's ``geometryType`` of "GreatCircle", a latitude of 91, February 30 ...);
* and it passes the checks the schema cannot state: unique waypoint ids, schedule elements that name
  waypoints of the route, in the route's order, times that never go backwards along it, a validity period
  that ends after it starts, and ``routeInfo/@routeName`` equal to the file's name (the standard names the
  file after the route; an RTZP holds ``<its name>.rtz``).

Anything else is refused with one line that names the element and the fix; nothing is guessed.  Units as the
standard states them (nautical miles, knots, degrees, UTC) are converted here, once, to metres, m/s and UNIX
seconds.  The leg element of a waypoint describes the leg *ending* at it (the first waypoint's is meaningless
and ignored); ``defaultWaypoint`` supplies the radius and leg attributes a waypoint leaves out.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from uavplan.errors import ScenarioError
from uavplan.units import knots_to_m_s

__all__ = ["Route", "RouteWaypoint", "Schedule", "ScheduleElement", "read_rtz", "VERSIONS", "M_PER_NM"]

M_PER_NM = 1852.0
"""One international nautical mile [m] (RTZ's unit of length, turn radii included)."""

VERSIONS = {"1.0": "http://www.cirm.org/RTZ/1/0", "1.1": "http://www.cirm.org/RTZ/1/1",
            "1.2": "http://www.cirm.org/RTZ/1/2"}
"""RTZ version -> its XML namespace."""

_SCHEMAS = Path(__file__).with_name("rtz_schemas")
_GEOMETRIES = ("Loxodrome", "Orthodrome")


@dataclass(frozen=True)
class RouteWaypoint:
    """One waypoint; the leg fields describe the leg that ends here (unused on the first waypoint)."""

    id: int
    name: str
    lat_deg: float
    lon_deg: float
    turn_radius_m: float                  # 0: no radius given (the route turns at the waypoint)
    geometry: str                         # "Loxodrome" (rhumb line) or "Orthodrome" (great circle)
    speed_min_m_s: float | None = None
    speed_max_m_s: float | None = None


@dataclass(frozen=True)
class ScheduleElement:
    waypoint_id: int
    eta_unix_s: float | None = None
    etd_unix_s: float | None = None
    stay_s: float | None = None
    speed_m_s: float | None = None        # the planned speed of the leg ending at this waypoint


@dataclass(frozen=True)
class Schedule:
    id: int
    name: str
    kind: str                             # "calculated" or "manual"
    elements: tuple[ScheduleElement, ...]


@dataclass(frozen=True)
class Route:
    name: str
    version: str
    source: str
    waypoints: tuple[RouteWaypoint, ...]
    schedules: tuple[Schedule, ...] = ()
    vessel_mmsi: int | None = None
    vessel_name: str = ""
    warnings: tuple[str, ...] = field(default=())

    def waypoint(self, waypoint_id: int) -> RouteWaypoint:
        return next(w for w in self.waypoints if w.id == waypoint_id)


def _fail(source: str, text: str) -> ScenarioError:
    return ScenarioError(f"{source}: {text}")


def _load_bytes(path: Path) -> tuple[bytes, str]:
    """The RTZ document's bytes and the name it must carry (an RTZP's ``<stem>.rtz`` entry)."""
    if path.suffix.lower() == ".rtzp":
        try:
            with zipfile.ZipFile(path) as zf:
                want = f"{path.stem}.rtz"
                names = {n.lower(): n for n in zf.namelist() if "/" not in n.rstrip("/")}
                if want.lower() not in names:
                    found = ", ".join(sorted(n for n in zf.namelist() if n.lower().endswith(".rtz"))) or "none"
                    raise _fail(str(path), f"an RTZP holds its route as {want} at its top level; this one has "
                                           f"{found}: rename the container after its route")
                return zf.read(names[want.lower()]), path.stem
        except zipfile.BadZipFile:
            raise _fail(str(path), "not an RTZP (zip) container; give the .rtz file or the .rtzp export") from None
    if path.suffix.lower() != ".rtz":
        raise _fail(str(path), "a route must be an RTZ file (.rtz, IEC 61174) or its RTZP container (.rtzp)")
    return path.read_bytes(), path.stem


def _parse_xml(data: bytes, source: str) -> ET.Element:
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise _fail(source, f"not well-formed XML ({exc}); an RTZ route is an XML document") from None
    ns, _, tag = root.tag[1:].partition("}") if root.tag.startswith("{") else ("", "", root.tag)
    if tag != "route" or ns not in VERSIONS.values():
        raise _fail(source, f"not an RTZ route: the root element is {root.tag!r}; RTZ's is 'route' in one of "
                            f"the namespaces {', '.join(VERSIONS.values())}")
    version = root.get("version")
    if VERSIONS.get(version or "") != ns:
        raise _fail(source, f"route version={version!r} in namespace {ns}: RTZ {', '.join(VERSIONS)} each have their "
                            "own namespace; make the version match it")
    return root


def _validate(root: ET.Element, version: str, source: str) -> None:
    import xmlschema

    schema = xmlschema.XMLSchema(_SCHEMAS / f"rtz_{version.replace('.', '_')}.xsd")
    err = next(iter(schema.iter_errors(root)), None)
    if err is None:
        return
    where = re.sub(r"\{[^}]*\}", "", err.path or "") or "the route"
    reason = " ".join(str(err.reason or err.message).split())
    raise _fail(source, f"not valid RTZ {version}: {where}: {reason} (the RTZ {version} schema, IEC 61174); "
                        "correct it in the route tool or ECDIS and export again")


def _time(text: str | None, where: str, source: str) -> float | None:
    if text is None:
        return None
    try:
        t = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise _fail(source, f"{where} = {text!r}: not an ISO 8601 UTC time") from None
    if t.tzinfo is None:
        raise _fail(source, f"{where} = {text!r}: RTZ times are UTC; add the 'Z'")
    return t.timestamp()


_DURATION = re.compile(r"^P(?:(\d+(?:\.\d+)?)D)?(?:T(?:(\d+(?:\.\d+)?)H)?(?:(\d+(?:\.\d+)?)M)?(?:(\d+(?:\.\d+)?)S)?)?$")


def _duration_s(text: str | None, where: str, source: str) -> float | None:
    if text is None:
        return None
    m = _DURATION.match(text.strip())
    if not m or text.strip() in ("P", "PT"):
        raise _fail(source, f"{where} = {text!r}: expected an ISO 8601 duration such as PT2H30M")
    d, h, mi, s = (float(g) if g else 0.0 for g in m.groups())
    return ((d * 24 + h) * 60 + mi) * 60 + s


def _num(el: ET.Element | None, name: str) -> float | None:
    value = None if el is None else el.get(name)
    return None if value is None else float(value)


def _waypoints(root: ET.Element, q, source: str) -> tuple[RouteWaypoint, ...]:
    wps_el = root.find(q("waypoints"))
    assert wps_el is not None                      # the schema requires it
    default = wps_el.find(q("defaultWaypoint"))
    default_leg = default.find(q("leg")) if default is not None else None
    out: list[RouteWaypoint] = []
    seen: dict[int, int] = {}
    for k, wp in enumerate(wps_el.findall(q("waypoint"))):
        wid = int(wp.get("id", "-1"))
        if wid in seen:
            raise _fail(source, f"waypoints: waypoint id {wid} appears twice (waypoints {seen[wid] + 1} and {k + 1}); "
                                "every waypoint needs its own id")
        seen[wid] = k
        pos = wp.find(q("position"))
        assert pos is not None
        leg = wp.find(q("leg"))

        def leg_value(name: str, leg=leg):
            own = None if leg is None else leg.get(name)
            return own if own is not None else (None if default_leg is None else default_leg.get(name))

        radius = wp.get("radius", None if default is None else default.get("radius"))
        vmin, vmax = leg_value("speedMin"), leg_value("speedMax")
        out.append(RouteWaypoint(
            id=wid, name=wp.get("name", ""), lat_deg=float(pos.get("lat", "nan")), lon_deg=float(pos.get("lon", "nan")),
            turn_radius_m=float(radius) * M_PER_NM if radius is not None else 0.0,
            geometry=leg_value("geometryType") or "Loxodrome",
            speed_min_m_s=knots_to_m_s(float(vmin)) if vmin is not None else None,
            speed_max_m_s=knots_to_m_s(float(vmax)) if vmax is not None else None))
    return tuple(out)


def _schedules(root: ET.Element, q, waypoints: tuple[RouteWaypoint, ...], source: str) -> tuple[Schedule, ...]:
    order = {w.id: k for k, w in enumerate(waypoints)}
    out = []
    sch_el = root.find(q("schedules"))
    for sch in ([] if sch_el is None else sch_el.findall(q("schedule"))):
        sid, sname = int(sch.get("id", "0")), sch.get("name", "")
        for kind in ("calculated", "manual"):
            part = sch.find(q(kind))
            if part is None:
                continue
            where = f"schedule {sid}{f' ({sname})' if sname else ''} {kind}"
            elements, last_k, last_t = [], -1, None
            for el in part.findall(q("scheduleElement")):
                wid = int(el.get("waypointId", "-1"))
                if wid not in order:
                    raise _fail(source, f"{where}: scheduleElement waypointId={wid} is not a waypoint of the route "
                                        f"(ids {', '.join(map(str, order))}); a schedule names the route's waypoints")
                if order[wid] <= last_k:
                    raise _fail(source, f"{where}: the element of waypoint {wid} comes after that of waypoint "
                                        f"{waypoints[last_k].id}, against the route's order; list them as the "
                                        "waypoints are")
                last_k = order[wid]
                e = ScheduleElement(
                    waypoint_id=wid, eta_unix_s=_time(el.get("eta"), f"{where} waypoint {wid} eta", source),
                    etd_unix_s=_time(el.get("etd"), f"{where} waypoint {wid} etd", source),
                    stay_s=_duration_s(el.get("stay"), f"{where} waypoint {wid} stay", source),
                    speed_m_s=knots_to_m_s(float(el.get("speed", "0"))) if el.get("speed") is not None else None)
                for label, t in (("eta", e.eta_unix_s), ("etd", e.etd_unix_s)):
                    if t is None:
                        continue
                    if last_t is not None and t < last_t[0] - 1e-6:
                        raise _fail(source, f"{where}: waypoint {wid} {label} {el.get(label)} is before the "
                                            f"{last_t[1]}; the times must not go backwards along the route")
                    last_t = (t, f"{label} {el.get(label)} of waypoint {wid}")
                elements.append(e)
            out.append(Schedule(id=sid, name=sname, kind=kind, elements=tuple(elements)))
    return tuple(out)


def _route_info(root: ET.Element, q, source: str, expected_name: str) -> tuple[str, int | None, str]:
    info = root.find(q("routeInfo"))
    assert info is not None
    name = info.get("routeName", "")
    start = _time(info.get("validityPeriodStart"), "routeInfo validityPeriodStart", source)
    stop = _time(info.get("validityPeriodStop"), "routeInfo validityPeriodStop", source)
    if start is not None and stop is not None and stop <= start:
        raise _fail(source, f"routeInfo: validityPeriodStop {info.get('validityPeriodStop')} is not after "
                            f"validityPeriodStart {info.get('validityPeriodStart')}; correct the validity period")
    if name.casefold() != expected_name.casefold():
        raise _fail(source, f"routeInfo routeName={name!r} but the file is named {expected_name!r}: IEC 61174 names "
                            f"an RTZ file after its route; rename the file to {name!r} with its extension")
    mmsi = info.get("vesselMMSI")
    return name, int(mmsi) if mmsi is not None else None, info.get("vesselName", "")


def read_rtz(path: str | Path) -> Route:
    """The route in an RTZ (or RTZP) file, validated; :class:`ScenarioError` naming the element and the fix."""
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise _fail(source, "no such route file; give the path of the ship's RTZ export (relative to the scenario)")
    data, expected_name = _load_bytes(path)
    root = _parse_xml(data, source)
    version = str(root.get("version"))
    _validate(root, version, source)
    ns = VERSIONS[version]

    def q(tag: str) -> str:
        return f"{{{ns}}}{tag}"

    name, mmsi, vessel = _route_info(root, q, source, expected_name)
    waypoints = _waypoints(root, q, source)
    schedules = _schedules(root, q, waypoints, source)
    warnings = []
    first = root.find(f"{q('waypoints')}/{q('waypoint')}")
    if first is not None and first.find(q("leg")) is not None:
        warnings.append(f"{path.name}: the first waypoint's leg element is ignored (a leg ends at its waypoint)")
    return Route(name=name, version=version, source=source, waypoints=waypoints, schedules=schedules,
                 vessel_mmsi=mmsi, vessel_name=vessel, warnings=tuple(warnings))
