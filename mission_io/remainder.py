"""A re-planned remainder joined to the mission a vehicle is flying (pure: missions in, a mission out).

The vehicle flies the old mission up to and including the timed waypoint it is committed to (``c_k``, wire seq
``old_seq``); the re-plan's mission (planned from ``c_k`` pinned: its ``c_0`` is ``c_k``) supplies everything
after its own ``c_0`` — the leg speed commands and timed waypoints ``c_1 ..``, the lead-out and the recovery.
The joined mission keeps every wire seq up to ``old_seq``, so uploaded while the vehicle flies towards ``c_k`` it
changes nothing the vehicle has started: ArduPlane runs the navigation command in progress from memory and reads
the new items at its next advance (``AP_Mission::replace_cmd``), in AUTO, with no MISSION_SET_CURRENT and no mode
change.  The power schedule is joined the same way, the new rows at the service's mission time.
"""

from __future__ import annotations

from dataclasses import replace

from mission_io.build import ExportedMission, ScheduleRow
from uavplan.arduplane.mission import Mission
from uavplan.errors import InputError

__all__ = ["join_remainder"]


def join_remainder(old: Mission, old_schedule: list[ScheduleRow], old_seq: int, new: ExportedMission,
                   offset_s: float) -> tuple[Mission, list[ScheduleRow]]:
    """(the joined mission, its power schedule): ``old`` through wire seq ``old_seq`` (the waypoint the re-plan
    starts from), then ``new``'s items after its first timed waypoint; ``new``'s schedule ``offset_s`` later."""
    off_old, m = old.seq_offset, new.mission
    if not 0 <= old_seq - off_old < len(old.items):
        raise InputError(f"re-plan: wire seq {old_seq} is not an item of the mission")
    c0 = int(new.waypoint_seqs[0])
    head = old.items[:old_seq - off_old + 1]
    tail = m.items[c0 - m.seq_offset + 1:]
    shift = old_seq - c0
    planned = {s: t for s, t in old.planned_time_s.items() if s <= old_seq}
    planned.update({s + shift: t + offset_s for s, t in m.planned_time_s.items() if s > c0})
    joined = replace(old, items=tuple(head) + tuple(tail), planned_time_s=planned)
    schedule = [r for r in old_schedule if r.t_s < offset_s - 1e-6]
    schedule += [ScheduleRow(t_s=r.t_s + offset_s, seq=r.seq + shift, power_w=r.power_w) for r in new.schedule]
    return joined, schedule
