"""ArduPilot's mission protocol, vehicle side, reply by reply (no sockets).

A transcription of ``libraries/GCS_MAVLink/MissionItemProtocol.cpp`` (and the item routing of
``GCS_Common.cpp``) for the mission (type 0), so that a test vehicle — and later a simulated
one — answers exactly as ArduPilot does:

* ``MISSION_COUNT``: DENIED if read-only, or if another system is uploading; the same system
  may restart its upload; NO_SPACE above ``max_items``; a count of 0 completes at once
  (ACCEPTED); otherwise the transfer opens and item 0 is requested with the deprecated
  ``MISSION_REQUEST``.
* ``MISSION_ITEM(_INT)``: MAV_MISSION_ERROR when no transfer is open (``!prot->receiving``);
  INVALID_SEQUENCE when it is not the item requested — *the transfer stays open*; DENIED from
  another system or component; otherwise stored (item 0 is the vehicle's own home), and the
  next item requested at once, or ACCEPTED after the last one.
* While a transfer is open: the request is sent again after 1 s without an item, and the
  transfer is cancelled (OPERATION_CANCELLED) after 8 s without one; ``MISSION_REQUEST_LIST``
  and item requests are DENIED.
* Download: ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT``; ``MISSION_REQUEST_INT`` ->
  ``MISSION_ITEM_INT``, ``MISSION_REQUEST`` -> ``MISSION_ITEM``; a seq beyond the mission ->
  INVALID_SEQUENCE.  Items come back as ArduPilot stores them: frames in their non-INT form
  (6 -> 3, 5 -> 0, 11 -> 10), DO commands with frame 0, altitudes in whole centimetres.

Times are seconds from a monotonic clock the caller passes in, scaled by ``time_scale`` (tests
run ArduPilot's 1 s / 8 s at a tenth).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from uavplan.arduplane.mission import is_positional

__all__ = ["ArduPilotMissionProtocol", "Reply", "REREQUEST_S", "UPLOAD_TIMEOUT_S"]

REREQUEST_S = 1.0         # wp_recv_timeout_ms (1000 + stream slowdown)
UPLOAD_TIMEOUT_S = 8.0    # upload_timeout_ms

ACCEPTED, ERROR, NO_SPACE, INVALID_SEQUENCE, DENIED, OPERATION_CANCELLED = 0, 1, 4, 13, 14, 15


@dataclass(frozen=True)
class Reply:
    """A message for the vehicle to send: kind and fields (pymavlink ``*_send`` argument order)."""

    kind: str          # "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM"
    target: tuple      # (system, component)
    fields: tuple


@dataclass
class ArduPilotMissionProtocol:
    """State of one vehicle's mission protocol; ``handle`` and ``update`` return the replies."""

    home: tuple = (0, 0, 0.0)         # (lat e7, lon e7, alt m): item 0 as the vehicle stores it
    max_items: int = 10_000
    read_only: bool = False
    time_scale: float = 1.0
    mission: list = field(default_factory=list)
    receiving: bool = False
    uploads: int = 0                  # completed (ACCEPTED) uploads: a vehicle in flight reads its new items
    mission_type: int = 0             # 0 the mission (item 0 its home), 1 the fence, 2 the rally points (no home)
    _request_i: int = 0
    _request_last: int = 0
    _dest: tuple = (0, 0)
    _last_receive: float = 0.0
    _last_request: float = 0.0

    def __post_init__(self) -> None:
        if not self.mission and self.mission_type == 0:
            self.mission = [self._home_row()]

    def _home_row(self) -> tuple:
        lat, lon, alt = self.home
        return (0, 16, 0, 0.0, 0.0, 0.0, 0.0, lat, lon, alt, 1)  # seq, cmd, frame, p1-p4, x, y, z, autocontinue

    def _ack(self, to: tuple, result: int) -> Reply:
        return Reply("MISSION_ACK", to, (result, self.mission_type))

    def _request(self, now: float) -> Reply:
        self._last_request = now
        return Reply("MISSION_REQUEST", self._dest, (self._request_i, self.mission_type))

    # -- messages from a ground station ---------------------------------------------
    def handle(self, kind: str, src: tuple, msg, now: float) -> list[Reply]:
        """Replies to a message ``kind`` from ``src`` = (system, component) at time ``now`` [s]."""
        if getattr(msg, "mission_type", 0) != self.mission_type:
            return []
        if kind == "MISSION_COUNT":
            return self._count(src, msg.count, now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if not self.receiving:
                return [self._ack(src, ERROR)]
            return self._item(src, msg, kind == "MISSION_ITEM_INT", now)
        if kind == "MISSION_REQUEST_LIST":
            if self.receiving:
                return [self._ack(src, DENIED)]
            return [Reply("MISSION_COUNT", src, (len(self.mission), self.mission_type))]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if self.receiving:
                return [self._ack(src, DENIED)]
            if not 0 <= msg.seq < len(self.mission):
                return [self._ack(src, INVALID_SEQUENCE)]
            r = self.mission[msg.seq]
            if kind == "MISSION_REQUEST_INT":
                return [Reply("MISSION_ITEM_INT", src, (r[0], r[2], r[1], 0, r[10], r[3], r[4], r[5], r[6],
                                                        r[7], r[8], r[9], self.mission_type))]
            positional = is_positional(r[1])
            x, y = (r[7] / 1e7, r[8] / 1e7) if positional else (float(r[7]), float(r[8]))
            return [Reply("MISSION_ITEM", src, (r[0], r[2], r[1], 0, r[10], r[3], r[4], r[5], r[6], x, y, r[9],
                                                self.mission_type))]
        return []

    def _count(self, src: tuple, count: int, now: float) -> list[Reply]:
        if self.read_only:
            return [self._ack(src, DENIED)]
        if self.receiving and src != self._dest:
            return [self._ack(src, DENIED)]  # someone else is uploading
        self.receiving = False               # the same system may restart
        if count > self.max_items:
            return [self._ack(src, NO_SPACE)]
        # truncate(): the stored mission is cut to the new count now and its items replaced as they
        # arrive, so an upload that fails half-way leaves a mix of new and old items (not atomic)
        self.mission = self.mission[:max(count, 1 if self.mission_type == 0 else 0)]
        if count == 0:
            return [self._ack(src, ACCEPTED)]
        self.receiving = True
        self._request_i, self._request_last = 0, count - 1
        self._dest = src
        self._last_receive = now
        return [self._request(now)]

    def _item(self, src: tuple, msg, integer: bool, now: float) -> list[Reply]:
        if msg.seq != self._request_i:
            return [self._ack(src, INVALID_SEQUENCE)]     # the transfer stays open
        if src != self._dest:
            return [self._ack(src, DENIED)]
        if msg.seq == 0 and self.mission_type == 0:
            row = self._home_row()                        # ArduPilot keeps its own home at seq 0
        else:
            frame = {6: 3, 5: 0, 11: 10}.get(msg.frame, msg.frame)
            if not is_positional(msg.command):
                frame = 0
            x, y = (msg.x, msg.y) if integer else (round(msg.x * 1e7), round(msg.y * 1e7))
            row = (msg.seq, msg.command, frame, msg.param1, msg.param2, msg.param3, msg.param4, x, y,
                   round(msg.z * 100) / 100.0, msg.autocontinue)  # altitude stored in cm
        if msg.seq < len(self.mission):
            self.mission[msg.seq] = row                   # replace_item
        elif msg.seq == len(self.mission):
            self.mission.append(row)                      # append_item
        else:
            self.receiving = False
            return [self._ack(src, ERROR)]
        self._last_receive = now
        self._request_i += 1
        if self._request_i > self._request_last:
            self.receiving = False
            self.uploads += 1
            return [self._ack(src, ACCEPTED)]
        return [self._request(now)]

    # -- the vehicle's own clock ----------------------------------------------------------
    def update(self, now: float) -> list[Reply]:
        """``MissionItemProtocol::update``: re-request, or cancel a transfer gone quiet."""
        if not self.receiving:
            return []
        if now - self._last_receive > UPLOAD_TIMEOUT_S * self.time_scale:
            self.receiving = False
            return [self._ack(self._dest, OPERATION_CANCELLED)]
        if now - self._last_request > REREQUEST_S * self.time_scale:
            return [self._request(now)]
        return []
