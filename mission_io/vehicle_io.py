"""Put a mission file on a vehicle and prove it arrived; fetch a vehicle's mission into a file.

:func:`upload_and_verify` reads a ``.plan`` or ``.waypoints``, discovers the autopilot,
adapts the mission to its flavour (ArduPilot: home at seq 0; PX4: none), uploads it, then
downloads it again and compares item by item (tolerances in :mod:`mission_io.transfer`).
It returns only when the vehicle ACKed *and* the read-back matched (or, when the vehicle's
final ACK was lost, when the read-back matched); anything else raises
:class:`~uavplan.errors.UploadError` (exit code 4).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Callable

from mission_io.airspace import MISSION_TYPE_FENCE, MISSION_TYPE_RALLY, fence_items, rally_items
from mission_io.link import MavLink
from mission_io.qgc_plan import read_qgc_plan
from mission_io.transfer import TOL, TransferSettings, compare_missions, download_mission, upload_mission
from mission_io.wpl import read_wpl
from uavplan.arduplane.mission import Mission, MissionItem, non_int_frame_of
from uavplan.errors import InputError, MissionValidationError, UploadError, read_text_file

__all__ = ["read_mission_file", "check_uploadable", "upload_and_verify", "download_to_mission"]

# NAV commands whose target is their latitude/longitude: without one the vehicle flies to 0 deg, 0 deg
# (NAV_TAKEOFF and NAV_LAND take 0, 0 as "here", so they are not listed)
NEEDS_POSITION = {16: "NAV_WAYPOINT", 17: "NAV_LOITER_UNLIM", 18: "NAV_LOITER_TURNS", 19: "NAV_LOITER_TIME",
                  31: "NAV_LOITER_TO_ALT", 82: "NAV_SPLINE_WAYPOINT"}


def read_mission_file(path: Path) -> Mission:
    """A ``.plan`` (JSON) or ``QGC WPL 110`` file, recognised by its content."""
    head = read_text_file(path, InputError, "mission file")[:64].lstrip()
    if head.startswith("{"):
        return read_qgc_plan(path)
    if head.startswith("QGC WPL"):
        return read_wpl(path)
    raise InputError(f"{path}: neither a QGroundControl .plan (JSON) nor a 'QGC WPL 110' file")


def check_uploadable(mission: Mission, source: str = "mission") -> None:
    """Refuse, before any link is opened, a mission the vehicle would misfly: a waypoint-like NAV
    item without latitude/longitude (null/NaN in the file) or altitude."""
    import math

    for k, item in enumerate(mission.items):
        name = NEEDS_POSITION.get(item.command)
        if name is None:
            continue
        seq = k + mission.seq_offset
        for field, value in (("latitude", item.latitude_deg), ("longitude", item.longitude_deg),
                             ("altitude", item.altitude_m)):
            if value is None or not math.isfinite(value):
                raise MissionValidationError(
                    f"{source}: item {seq} ({name}) has no {field} (null or NaN): the vehicle would fly to "
                    "0 deg, 0 deg or hold an undefined altitude; give its position")


def upload_and_verify(mission: Mission, link: MavLink, *, settings: TransferSettings, wait_s: float,
                      target_system: int | None = None, target_component: int | None = None,
                      progress: Callable[[int], None] | None = None, on_total: Callable[[int], None] | None = None,
                      verify: bool = True) -> dict:
    """Upload and read back; returns a report dict (see ``uavplan upload --json``)."""
    check_uploadable(mission)
    target = link.wait_autopilot(timeout_s=wait_s, target_system=target_system, target_component=target_component)
    flavour = target.flavour or mission.flavour
    if flavour != mission.flavour:
        mission = replace(mission, flavour=flavour)
    items = mission.wire_items()
    if on_total is not None:
        on_total(len(items))
    skip_first = flavour == "ardupilot"
    readback: dict = {}

    def confirm() -> bool:
        """Read the mission back (a lost or ambiguous final ACK): does the vehicle hold it?"""
        try:
            back = download_mission(link, target, settings=settings)
        except UploadError:
            return False
        readback["diffs"] = compare_missions(items, back, skip_first=skip_first)
        return not readback["diffs"]

    t0 = time.monotonic()
    report = upload_mission(link, target, items, settings=settings, progress=progress,
                            confirm=confirm if verify else None)
    out = {
        "status": "ok", "connect": link.url,
        "target": {"system": target.system, "component": target.component, "autopilot": target.autopilot,
                   "flavour": flavour, "vehicle_type": target.vehicle_type},
        "items": len(items), "upload_s": round(report.duration_s, 4),
        "items_per_s": round(len(items) / report.duration_s, 1) if report.duration_s > 0 else None,
        "resends": report.resends, "requests": report.requests, "duplicate_requests": report.duplicate_requests,
        "request_messages": sorted(report.request_kinds), "acknowledged": not report.final_ack_lost,
        "restarts": report.restarts, "invalid_sequence_acks": report.invalid_sequence_acks,
        "final_ack_lost": report.final_ack_lost, "verified": False,
    }
    if not verify:
        return out
    if report.final_ack_lost:
        diffs = readback["diffs"]  # the read-back that settled the missing ACK
    else:
        try:
            back = download_mission(link, target, settings=settings)
        except UploadError as exc:
            raise UploadError(f"the vehicle acknowledged the upload, but its read-back failed: {exc}") from None
        diffs = compare_missions(items, back, skip_first=skip_first)
    out["readback_s"] = round(time.monotonic() - t0 - report.duration_s, 4)
    out["tolerances"] = dict(TOL)
    out["compared_from_seq"] = 1 if skip_first else 0
    if diffs:
        shown = "; ".join(diffs[:5]) + (f"; ... {len(diffs) - 5} more" if len(diffs) > 5 else "")
        raise UploadError(f"{link.url}: the vehicle acknowledged the mission but the read-back differs: {shown}")
    out["verified"] = True
    for key, mission_type, items in (("fence", MISSION_TYPE_FENCE,
                                      fence_items(mission.geofence, source=mission.source)),
                                     ("rally", MISSION_TYPE_RALLY,
                                      rally_items(mission.rally_points, source=mission.source))):
        if items:        # the plan's fence and rally points; a plan without them leaves the vehicle's alone
            out[key] = _upload_typed(link, target, items, mission_type, key, settings)
    return out


def _upload_typed(link: MavLink, target, items: list[MissionItem], mission_type: int, what: str,
                  settings: TransferSettings) -> dict:
    """Upload the fence (mission type 1) or the rally points (2) and read them back (no home: seq 0 is compared)."""
    name = {1: "fence", 2: "rally points"}[mission_type]
    t0 = time.monotonic()
    try:
        upload_mission(link, target, items, settings=settings, mission_type=mission_type)
        back = download_mission(link, target, settings=settings, mission_type=mission_type)
    except UploadError as exc:
        raise UploadError(f"the mission was uploaded and verified, but its {name}: {exc}") from None
    diffs = compare_missions(items, back, skip_first=False)
    if diffs:
        raise UploadError(f"{link.url}: the vehicle acknowledged the {name} but the read-back differs: "
                          + "; ".join(diffs[:5]))
    return {"items": len(items), "verified": True, "upload_s": round(time.monotonic() - t0, 4)}


def download_to_mission(link: MavLink, *, settings: TransferSettings, wait_s: float,
                        target_system: int | None = None, target_component: int | None = None,
                        progress: Callable[[int], None] | None = None) -> tuple[Mission, dict]:
    """Download the vehicle's mission as a :class:`Mission` (frames in their file form)."""
    target = link.wait_autopilot(timeout_s=wait_s, target_system=target_system, target_component=target_component)
    wire = download_mission(link, target, settings=settings, progress=progress)
    flavour = target.flavour or "px4"
    files = [replace(it, frame=non_int_frame_of(it.frame), extras={}) for it in wire]
    if flavour == "ardupilot" and files:
        home: MissionItem | None = files[0]
        items = files[1:]
    else:
        home, items = None, files
    mission = Mission(items=tuple(items), home=home, flavour=flavour)
    info = {"status": "ok", "connect": link.url, "items": len(wire),
            "target": {"system": target.system, "component": target.component, "autopilot": target.autopilot,
                       "flavour": flavour}}
    return mission, info
