"""The vehicle end of a MAVLink link: ArduPilot's mission protocol behind a real socket.

Used by ``uavplan sim-vehicle`` (:mod:`sim.vehicle`) and by the upload tests' ArduPilot double:
one copy of the socket handling, the heartbeat and the routing of mission messages to
:class:`mission_io.ardupilot_protocol.ArduPilotMissionProtocol`, so the vehicle a user flies and
the vehicle the tests upload to answer alike.

URLs are the ground station's forms seen from the vehicle: ``udpout:HOST:PORT`` sends to a
ground station listening there (ArduPilot SITL's default, ``udpclient:127.0.0.1:14550``),
``udpin:HOST:PORT`` listens for one, ``tcp:HOST:PORT`` *listens* for TCP connections like
SITL's ``tcp:5760`` (``tcpin`` is accepted as a synonym).
"""

from __future__ import annotations

import contextlib
import io

from mission_io.ardupilot_protocol import ArduPilotMissionProtocol, Reply
from mission_io.link import mavutil, parse_url
from uavplan.errors import InputError

__all__ = ["VehicleEndpoint", "MISSION_MESSAGES", "HANDLED"]

MISSION_MESSAGES = frozenset({"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST",
                              "MISSION_REQUEST", "MISSION_REQUEST_INT"})


HANDLED = object()
"""What :meth:`VehicleEndpoint.poll` returns for a message it answered itself."""


class VehicleEndpoint:
    """A MAVLink socket with a vehicle's identity and ArduPilot's mission protocol.

    ``poll(clock, timeout_s)`` runs the protocol's timers, receives one message, answers it if it
    belongs to the mission protocol and returns it otherwise (None on silence, :data:`HANDLED`
    for a mission message or one addressed to another system).  ``clock()`` is the protocol's time [s]; the
    simulated vehicle passes the host's monotonic clock, so ArduPilot's 1 s re-request and 8 s
    give-up stay wall-clock seconds at any ``--speedup``.
    """

    def __init__(self, url: str, protocol: ArduPilotMissionProtocol, *, system_id: int = 1, component_id: int = 1,
                 signing_key: bytes | None = None, others: dict[int, ArduPilotMissionProtocol] | None = None):

        link = parse_url(url)
        if link.kind == "serial":
            raise InputError(f"--connect {url!r}: a simulated vehicle serves UDP or TCP (udpout:, udpin:, tcp:)")
        pym = f"tcpin:{link.host}:{link.port}" if link.kind in ("tcp", "tcpin") else link.pymavlink
        self.url = pym
        self.mavlink = mavutil.mavlink
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                self.conn = mavutil.mavlink_connection(pym, source_system=system_id, source_component=component_id)
        except OSError as exc:
            raise InputError(f"--connect {url!r}: cannot open it: {exc.strerror or exc}") from None
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=lambda *a: False)
        self.mav = self.conn.mav
        self.system_id = system_id
        self.protocol = protocol
        # the fence (mission_type 1) and the rally points (2): the same protocol, stores of their own
        self.protocols = {0: protocol, **(others or {})}
        self.requests_sent = 0
        self.acks_sent: list[int] = []
        self.mission_changes = 0      # completed uploads (an ACCEPTED ack after a count)
        self.mute = False             # a radio gone quiet: nothing sent, everything received dropped

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()

    def send_reply(self, reply: Reply) -> None:
        send = getattr(self.mav, reply.kind.lower() + "_send")
        self.send(send, *reply.target, *reply.fields)
        if reply.kind == "MISSION_REQUEST":
            self.requests_sent += 1
        elif reply.kind == "MISSION_ACK":
            self.acks_sent.append(reply.fields[0])

    def send(self, fn, *args, **kw) -> bool:
        """Call a pymavlink ``*_send``; False while no peer is known (udpin/tcp before a packet)."""
        if self.mute:
            return False
        try:
            fn(*args, **kw)
            return True
        except (OSError, AttributeError):
            return False

    def poll(self, clock, timeout_s: float):
        for each in self.protocols.values():
            for reply in each.update(clock()):
                self.send_reply(reply)
        try:
            # pymavlink's recv_match checks its timeout before reading: 0 means "what is there now"
            msg = self.conn.recv_match(blocking=True, timeout=timeout_s) if timeout_s > 0 else \
                self.conn.recv_match(blocking=False)
        except (OSError, ConnectionError):
            return None
        if msg is None:
            return None
        if (self.mute or msg.get_type() == "BAD_DATA"
                or getattr(msg, "target_system", self.system_id) not in (0, self.system_id)):
            return HANDLED
        kind = msg.get_type()
        if kind in MISSION_MESSAGES:
            prot = self.protocols.get(getattr(msg, "mission_type", 0))
            if prot is None:       # a mission type the vehicle does not keep: ArduPilot answers UNSUPPORTED
                self.send_reply(Reply("MISSION_ACK", (msg.get_srcSystem(), msg.get_srcComponent()),
                                      (3, getattr(msg, "mission_type", 0))))
                return HANDLED
            was_receiving = prot.receiving
            for reply in prot.handle(kind, (msg.get_srcSystem(), msg.get_srcComponent()), msg, clock()):
                self.send_reply(reply)
                if reply.kind == "MISSION_ACK" and reply.fields[0] == 0 and (was_receiving or kind == "MISSION_COUNT") \
                        and prot is self.protocol:
                    self.mission_changes += 1
            return HANDLED
        return msg
