"""The MAVLink mission protocol (https://mavlink.io/en/services/mission.html), client side.

pymavlink has the messages but no state machine; this module is that state machine.

Upload: ``MISSION_COUNT`` -> the vehicle requests each item with ``MISSION_REQUEST_INT`` *or*
the deprecated ``MISSION_REQUEST`` (ArduPilot uses the latter) -> we answer with
``MISSION_ITEM_INT`` -> ``MISSION_ACK``.  Requests may repeat or come out of order (lost or
duplicated packets): every request for a valid seq is answered.  On silence for
``timeout_s`` the last message is sent again, at most ``retries`` times in a row.  Success on
``MAV_MISSION_ACCEPTED`` for mission_type 0 after the last item was sent, or — when that ACK
is lost — on a read-back that matches; the ACKs that only say a transfer is not (or no
longer) open are handled as ArduPilot and MAVSDK mean them (:func:`upload_mission`); every
other ``MAV_MISSION_RESULT`` becomes an :class:`~uavplan.errors.UploadError` with its meaning.

Download: ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT`` -> ``MISSION_REQUEST_INT`` per seq ->
``MISSION_ITEM_INT`` (``MISSION_ITEM`` accepted too) -> our ``MISSION_ACK``.

Read-back comparison (:func:`compare_missions`): frames are compared in their non-INT form
(ArduPilot returns 6 as 3 and 5 as 0) and a DO command's frame is ignored (it has no
position; ArduPilot returns 2 as 0); latitude/longitude within 1e-7 deg (one MAVLink unit),
altitude within 0.01 m (ArduPilot stores centimetres), params 1-4 within 1e-4 relative or
1e-3 absolute, with NaN ("unset") equal to 0 (most ArduPilot commands have no unset value).
ArduPilot's item 0 is its own home, so for ArduPilot the comparison starts at item 1.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

from mission_io.link import MavLink, Target
from uavplan.arduplane.mission import MissionItem, int_frame_of, is_positional, non_int_frame_of
from uavplan.errors import UploadError

__all__ = ["MISSION_RESULTS", "item_message", "TransferSettings", "UploadReport", "upload_mission", "download_mission",
           "compare_missions", "TOL"]

MISSION_TYPE_MISSION = 0
MISSION_RESULTS = {
    0: ("ACCEPTED", "mission accepted"),
    1: ("ERROR", "generic error / not accepting mission commands at all right now"),
    2: ("UNSUPPORTED_FRAME", "coordinate frame is not supported"),
    3: ("UNSUPPORTED", "a command is not supported"),
    4: ("NO_SPACE", "the mission does not fit in the vehicle's storage; thin it (export --reduce-tolerance-m)"),
    5: ("INVALID", "one of the parameters has an invalid value"),
    6: ("INVALID_PARAM1", "param1 has an invalid value"),
    7: ("INVALID_PARAM2", "param2 has an invalid value"),
    8: ("INVALID_PARAM3", "param3 has an invalid value"),
    9: ("INVALID_PARAM4", "param4 has an invalid value"),
    10: ("INVALID_PARAM5_X", "x / param5 (latitude) has an invalid value"),
    11: ("INVALID_PARAM6_Y", "y / param6 (longitude) has an invalid value"),
    12: ("INVALID_PARAM7", "param7 (altitude) has an invalid value"),
    13: ("INVALID_SEQUENCE", "an item arrived out of sequence"),
    14: ("DENIED", "the vehicle refuses missions now (e.g. armed in a mission mode)"),
    15: ("OPERATION_CANCELLED", "the transfer was cancelled"),
}
TOL = {"latlon_e7": 1, "alt_m": 0.01, "param_rel": 1e-4, "param_abs": 1e-3}


@dataclass(frozen=True)
class TransferSettings:
    """How patient a transfer is.

    timeout_s : silence before the last message is sent again [s]
    retries : resends in a row before giving up
    restarts : how often an upload that stalls *after progress* (the vehicle gave up, e.g.
        MAVSDK's server after its own few retries) is started again from MISSION_COUNT;
        a vehicle that never answered is not retried beyond ``retries``
    """

    timeout_s: float = 1.5
    retries: int = 5
    restarts: int = 3

    def __post_init__(self) -> None:
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise ValueError(f"timeout {self.timeout_s!r}: must be a positive number of seconds")
        if self.retries < 0 or self.restarts < 0:
            raise ValueError(f"retries {self.retries!r}, restarts {self.restarts!r}: must be >= 0")


@dataclass
class UploadReport:
    items: int
    duration_s: float
    resends: int = 0
    restarts: int = 0
    requests: int = 0
    duplicate_requests: int = 0
    request_kinds: set = field(default_factory=set)
    invalid_sequence_acks: int = 0     # ArduPilot: an item it did not ask for (not a verdict)
    transfer_ended_acks: int = 0       # ERROR / OPERATION_CANCELLED: the vehicle's transfer had ended
    readback_confirmations: int = 0    # read-backs made to settle a missing or ambiguous final ACK
    final_ack_lost: bool = False       # the vehicle's ACCEPTED never came; the read-back matched


def _result_error(result: int, link_url: str) -> UploadError:
    name, meaning = MISSION_RESULTS.get(result, (f"UNKNOWN({result})", "unknown result code"))
    return UploadError(f"{link_url}: the vehicle rejected the mission: MAV_MISSION_{name} — {meaning}. "
                       "ArduPilot uploads are not atomic: the vehicle may now hold a mix of old and new items; "
                       "upload again or clear the mission before flying")


def _from_us(link: MavLink, msg, target: Target, mission_type: int = MISSION_TYPE_MISSION) -> bool:
    if msg.get_srcSystem() != target.system or msg.get_srcComponent() != target.component:
        return False
    ts = getattr(msg, "target_system", None)
    if ts not in (None, 0, link.mav.srcSystem):
        return False
    return getattr(msg, "mission_type", MISSION_TYPE_MISSION) == mission_type


def item_message(mav, target: Target, seq: int, item: MissionItem, mission_type: int = MISSION_TYPE_MISSION):
    """MISSION_ITEM_INT of ``item`` at ``seq`` for ``target``, as the upload sends it (``mav``: pymavlink's
    encoder, e.g. a link's ``.mav``): positional items' coordinates as ``round(deg * 1e7)`` in the frame's
    ``_INT`` variant, NaN for an unset parameter."""
    def f(v):
        return float("nan") if v is None else float(v)

    if item.positional:
        frame = int_frame_of(item.frame)
        x = round((item.latitude_deg or 0.0) * 1e7)
        y = round((item.longitude_deg or 0.0) * 1e7)
    else:
        frame = item.frame
        x = round(item.latitude_deg or 0.0)
        y = round(item.longitude_deg or 0.0)
    return mav.mission_item_int_encode(
        target.system, target.component, seq, frame, item.command, 1 if seq == 0 and item.current else 0,
        1 if item.autocontinue else 0, f(item.param1), f(item.param2), f(item.param3), f(item.param4),
        x, y, f(item.altitude_m), mission_type)


INVALID_SEQUENCE, ERROR, OPERATION_CANCELLED = 13, 1, 15


def upload_mission(link: MavLink, target: Target, items: list[MissionItem], *,
                   settings: TransferSettings = TransferSettings(),
                   progress: Callable[[int], None] | None = None,
                   confirm: Callable[[], bool] | None = None, mission_type: int = MISSION_TYPE_MISSION) -> UploadReport:
    """Upload ``items`` (wire order, seq = index); returns when the vehicle ACCEPTED them.  ``mission_type``: 0 the
    mission, 1 the fence, 2 the rally points (the same protocol; only the mission has its home at seq 0).

    What the vehicle's answers mean (ArduPilot's ``MissionItemProtocol.cpp``, MAVSDK's server):

    * ``INVALID_SEQUENCE`` — an item reached it that it had not asked for (a resend or a
      duplicate); ArduPilot keeps the transfer open and asks again: not a verdict, ignored;
    * ``ERROR`` / ``OPERATION_CANCELLED`` — no transfer is open (any more): the vehicle gave up on
      a transfer gone quiet (ArduPilot after 8 s), or it completed and its ACCEPTED was lost;
      after every item was sent, the mission is ``confirm``-ed (read back); otherwise, or if the
      read-back does not match, the upload starts again from ``MISSION_COUNT``;
    * silence after every item was sent — the final ACK may be lost: ``confirm`` decides;
    * silence after progress — the vehicle abandoned the transfer (MAVSDK's server after its own
      retries): start again;
    * every other result is the vehicle's refusal (:class:`~uavplan.errors.UploadError`).

    ``settings.restarts`` bounds the restarts.  ``confirm`` returns whether the vehicle holds
    the mission (a read-back that matches); without it a lost final ACK is a failure.
    """
    return _Upload(link, target, items, settings, progress, confirm, mission_type).run()


class _Upload:
    """One upload's state: what was answered, the last message (to resend), the silence counter."""

    def __init__(self, link: MavLink, target: Target, items: list[MissionItem], settings: TransferSettings,
                 progress: Callable[[int], None] | None, confirm: Callable[[], bool] | None,
                 mission_type: int = MISSION_TYPE_MISSION) -> None:
        self.link, self.target, self.items, self.settings = link, target, items, settings
        self.mission_type = mission_type
        self.progress, self.confirm = progress, confirm
        self.count = len(items)
        self.t0 = time.monotonic()
        self.report = UploadReport(items=self.count, duration_s=0.0)
        self.count_msg = link.mav.mission_count_encode(target.system, target.component, self.count, mission_type)
        self.last = self.count_msg
        self.silent = 0
        self.answered: set[int] = set()

    def run(self) -> UploadReport:
        self.link.send(self.count_msg)
        while True:
            msg = self.link.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], self.settings.timeout_s)
            if msg is None:
                finished = self._on_silence()
            elif not _from_us(self.link, msg, self.target, self.mission_type):
                continue
            elif msg.get_type() == "MISSION_ACK":
                self.silent = 0
                finished = self._on_ack(msg)
            else:
                self.silent = 0
                finished = self._on_request(msg)
            if finished:
                self.report.duration_s = time.monotonic() - self.t0
                return self.report

    def _all_sent(self) -> bool:
        return self.count > 0 and (self.count - 1) in self.answered

    def _confirmed(self) -> bool:
        if self.confirm is None:
            return False
        self.report.readback_confirmations += 1
        return self.confirm()

    def _restart(self, reason: str) -> None:
        s, report = self.settings, self.report
        if report.restarts >= s.restarts:
            raise UploadError(
                f"{self.link.url}: {reason}; gave up after {report.restarts} restarts "
                f"({s.retries} resends of {s.timeout_s:g} s each per attempt). "
                "ArduPilot uploads are not atomic: the vehicle may hold a partial mission")
        report.restarts += 1
        self.answered.clear()
        self.silent = 0
        self.last = self.count_msg
        self.link.send(self.count_msg)

    def _on_silence(self) -> bool:
        """A timeout: resend, confirm a complete upload whose final ACK was lost, or restart."""
        self.silent += 1
        if self.silent <= self.settings.retries:
            self.report.resends += 1
            self.link.send(self.last)
            return False
        if self._all_sent() and self._confirmed():
            self.report.final_ack_lost = True
            return True
        if self.answered:
            self._restart(f"no answer from the vehicle after {len(self.answered)} of {self.count} items")
            return False
        raise UploadError(
            f"{self.link.url}: no answer from the vehicle before the first item request ({self.settings.retries} "
            f"resends, {self.settings.timeout_s:g} s each). Nothing was changed on the vehicle")

    def _on_ack(self, msg) -> bool:
        """A MISSION_ACK: success, not a verdict (INVALID_SEQUENCE), the transfer ended (confirm or
        restart), or the vehicle's refusal."""
        if msg.type == 0:
            return self.count == 0 or self._all_sent()  # an early ACCEPTED (a stale ACK) is not success
        if msg.type == INVALID_SEQUENCE:
            self.report.invalid_sequence_acks += 1
            return False
        if msg.type in (ERROR, OPERATION_CANCELLED):
            self.report.transfer_ended_acks += 1
            if self._all_sent() and self._confirmed():
                self.report.final_ack_lost = True
                return True
            name = MISSION_RESULTS[msg.type][0]
            self._restart(f"the vehicle ended the transfer (MAV_MISSION_{name}) after {len(self.answered)} of "
                          f"{self.count} items")
            return False
        raise _result_error(msg.type, self.link.url)

    def _on_request(self, msg) -> bool:
        """A MISSION_REQUEST(_INT): send the item asked for (duplicates and out-of-order requests included)."""
        seq = msg.seq
        self.report.requests += 1
        self.report.request_kinds.add(msg.get_type())
        if not 0 <= seq < self.count:
            return False  # a request for an item we do not have: let the vehicle time out and ask again
        if seq in self.answered:
            self.report.duplicate_requests += 1
        elif self.progress is not None:
            self.progress(1)
        self.answered.add(seq)
        self.last = item_message(self.link.mav, self.target, seq, self.items[seq], self.mission_type)
        self.link.send(self.last)
        return False


def _to_item(msg) -> MissionItem:
    def p(v):
        return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)

    integer = msg.get_type() == "MISSION_ITEM_INT"
    positional = is_positional(msg.command) and non_int_frame_of(msg.frame) in (0, 3, 10)
    if positional and integer:
        lat, lon = msg.x / 1e7, msg.y / 1e7
    else:
        lat, lon = float(msg.x), float(msg.y)
    return MissionItem(command=msg.command, frame=msg.frame, param1=p(msg.param1), param2=p(msg.param2),
                       param3=p(msg.param3), param4=p(msg.param4), latitude_deg=lat, longitude_deg=lon,
                       altitude_m=p(msg.z), autocontinue=bool(msg.autocontinue), current=bool(msg.current),
                       extras={"x_e7": msg.x if integer else round(msg.x * 1e7),
                               "y_e7": msg.y if integer else round(msg.y * 1e7)})


def _request_count(link: MavLink, target: Target, settings: TransferSettings,
                   mission_type: int = MISSION_TYPE_MISSION) -> int:
    req_list = link.mav.mission_request_list_encode(target.system, target.component, mission_type)
    link.send(req_list)
    silent = 0
    while True:
        msg = link.recv(["MISSION_COUNT"], settings.timeout_s)
        if msg is None:
            silent += 1
            if silent > settings.retries:
                raise UploadError(f"{link.url}: the vehicle did not answer MISSION_REQUEST_LIST "
                                  f"({settings.retries} resends, {settings.timeout_s:g} s each)")
            link.send(req_list)
        elif _from_us(link, msg, target, mission_type):
            return msg.count


def download_mission(link: MavLink, target: Target, *, settings: TransferSettings = TransferSettings(),
                     progress: Callable[[int], None] | None = None,
                     mission_type: int = MISSION_TYPE_MISSION) -> list[MissionItem]:
    """Download the vehicle's mission (``mission_type`` 0; 1 its fence, 2 its rally points) in wire order.

    If the vehicle stops answering mid-download (it abandoned the transfer), the download is
    opened again with MISSION_REQUEST_LIST and starts over from item 0 (vehicles such as
    MAVSDK's server expect the requests of a transfer in order), up to ``settings.restarts`` times.
    A MISSION_ACK of ERROR, INVALID_SEQUENCE or OPERATION_CANCELLED is no verdict: ArduPilot sends ERROR for
    an item that arrives when no transfer is open — a late duplicate of the upload just read back.

    A lost request or answer is resent after a few round trips, not after the upload's timeout:
    vehicles answer a request in milliseconds (ArduPilot, MAVSDK's server), so the resend interval
    four times the round trip (a decaying maximum of the answers' delays), within [0.1 s,
    ``settings.timeout_s``], and the
    silence tolerated before a restart stays ``(retries + 1) * timeout_s`` — as quick as the upload
    through loss, and as patient.
    """
    count = _request_count(link, target, settings, mission_type)
    items: list[MissionItem] = []
    stray_acks: list[str] = []
    restarts = 0
    rtt_s = settings.timeout_s / 4.0          # until an answer is seen: the upload's own timeout
    while len(items) < count:
        seq = len(items)
        req = link.mav.mission_request_int_encode(target.system, target.component, seq, mission_type)
        link.send(req)
        sent_at = first_sent = time.monotonic()
        while True:
            # the deadlines on the clock, whatever arrives: a stream of messages that are not the item asked for
            # (another system's, stray ACKs) postpones neither the resend nor the restart
            resend_s = min(max(4.0 * rtt_s, 0.1), settings.timeout_s)
            now = time.monotonic()
            if now - sent_at >= resend_s:
                if now - first_sent > (settings.retries + 1) * settings.timeout_s:
                    if restarts < settings.restarts:
                        restarts += 1
                        if _request_count(link, target, settings, mission_type) != count:
                            raise UploadError(f"{link.url}: the vehicle's mission changed during the download")
                        items.clear()
                        break
                    else:
                        said = f"; the vehicle said MAV_MISSION_{stray_acks[-1]}" if stray_acks else ""
                        raise UploadError(f"{link.url}: no answer for item {seq} of {count} "
                                          f"({settings.retries} resends, {settings.timeout_s:g} s each, "
                                          f"{restarts} restarts{said})")
                link.send(req)
                sent_at = time.monotonic()
                continue
            msg = link.recv(["MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"], sent_at + resend_s - now)
            if msg is None or not _from_us(link, msg, target, mission_type):
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type in (ERROR, INVALID_SEQUENCE, OPERATION_CANCELLED):
                    # ArduPilot's answer to a late duplicate of an item of an upload that has ended (an
                    # item when no transfer is open: ERROR), not about this download: no verdict
                    stray_acks.append(MISSION_RESULTS[msg.type][0])
                elif msg.type != 0:
                    raise _result_error(msg.type, link.url)
                continue
            if msg.seq == seq:
                sample = time.monotonic() - sent_at
                rtt_s = sample if not items else max(0.8 * rtt_s, sample)
                items.append(_to_item(msg))
                if progress is not None:
                    progress(1)
                break
    link.send(link.mav.mission_ack_encode(target.system, target.component, 0, mission_type))
    return items


def _param_equal(a: float | None, b: float | None) -> bool:
    a = 0.0 if a is None else a
    b = 0.0 if b is None else b
    return abs(a - b) <= max(TOL["param_abs"], TOL["param_rel"] * max(abs(a), abs(b)))


def compare_missions(sent: list[MissionItem], received: list[MissionItem], *, skip_first: bool) -> list[str]:
    """Differences between an uploaded and a downloaded mission (empty list = match)."""
    diffs = []
    if len(sent) != len(received):
        diffs.append(f"item count: sent {len(sent)}, read back {len(received)}")
    start = 1 if skip_first else 0
    for seq in range(start, min(len(sent), len(received))):
        a, b = sent[seq], received[seq]
        where = f"item {seq}"
        if a.command != b.command:
            diffs.append(f"{where}: command {a.command} read back as {b.command}")
            continue
        if a.positional and non_int_frame_of(a.frame) != non_int_frame_of(b.frame):
            diffs.append(f"{where}: frame {a.frame} read back as {b.frame}")
        if bool(a.autocontinue) != bool(b.autocontinue):
            diffs.append(f"{where}: autocontinue {a.autocontinue} read back as {b.autocontinue}")
        for k in range(4):
            if not _param_equal(a.params[k], b.params[k]):
                diffs.append(f"{where}: param{k + 1} {a.params[k]!r} read back as {b.params[k]!r}")
        if a.positional:
            for name, key in (("latitude", "x_e7"), ("longitude", "y_e7")):
                # a positional item's latitude or longitude left unset (None) fails here (TypeError), as it always has
                sent_e7 = round((a.latitude_deg if name == "latitude" else a.longitude_deg) * 1e7)  # type: ignore[operator]
                got_e7 = b.extras.get(key, round((b.latitude_deg if name == "latitude"  # type: ignore[operator]
                                                  else b.longitude_deg) * 1e7))
                if abs(sent_e7 - got_e7) > TOL["latlon_e7"]:
                    diffs.append(f"{where}: {name} {sent_e7 / 1e7:.7f} read back as {got_e7 / 1e7:.7f}")
            if (a.altitude_m is None) != (b.altitude_m is None) or (
                    a.altitude_m is not None and b.altitude_m is not None
                    and abs(a.altitude_m - b.altitude_m) > TOL["alt_m"]):
                diffs.append(f"{where}: altitude {a.altitude_m!r} read back as {b.altitude_m!r}")
    return diffs
