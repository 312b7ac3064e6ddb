"""Vehicle-side peers and a lossy link for the upload tests — all on loopback UDP.

* :class:`MavsdkVehicle` — MAVSDK's ``MissionRawServer`` (a real implementation of the
  vehicle side of the mission protocol), listening on a free port.
* :class:`ArduPilotDouble` — a small vehicle that follows what DESIGN.md §5 recorded from a
  real ArduPlane 4.7 SITL: it is the UDP *client*, asks for items with the deprecated
  ``MISSION_REQUEST``, stores item 0 as its own home (all zeros before a position fix),
  returns frames in their non-INT form (6 -> 3, 5 -> 0) and DO items with frame 0; it can
  refuse with NO_SPACE / DENIED and require MAVLink 2 signing.
* :class:`LossyRelay` — a seeded UDP relay that drops, duplicates and reorders datagrams in
  each direction.
"""

from __future__ import annotations

import random
import select
import socket
import threading
import time

import mission_io.link  # noqa: F401,E402  (selects MAVLink 2 consistently, process-wide)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class MavsdkVehicle:
    """MAVSDK autopilot with MissionRawServer on ``udpin://127.0.0.1:port``."""

    def __init__(self, *, timeout_s: float | None = 0.3):
        import ctypes

        import mavsdk
        from mavsdk.plugins.mission_raw_server import MissionRawServer

        self.port = free_udp_port()
        self._mavsdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.AUTOPILOT))
        if timeout_s is not None:
            # MAVSDK's message timeout (its mission transfer re-requests after it); the Python
            # binding does not wrap Mavsdk::set_timeout_s, the C API does.
            fn = self._mavsdk._lib.mavsdk_set_timeout_s
            fn.argtypes = [ctypes.c_void_p, ctypes.c_double]
            fn(self._mavsdk._handle, timeout_s)
        self._mavsdk.add_any_connection(f"udpin://127.0.0.1:{self.port}")
        self.server = MissionRawServer(self._mavsdk.server_component())
        self.received = []
        self._event = threading.Event()
        self._handle = self.server.subscribe_incoming_mission(self._on_mission)

    def _on_mission(self, result, plan, *_):
        # MAVSDK also reports transfers it abandoned (result != SUCCESS, empty plan).
        self.received.append((result, list(plan.mission_items) if plan is not None else []))
        if getattr(result, "name", "") == "SUCCESS":
            self._event.set()

    def wait_mission(self, timeout_s: float = 5.0):
        """The last mission received successfully."""
        if not self._event.wait(timeout_s):
            raise AssertionError(f"MissionRawServer received no complete mission (events: {self.received!r})")
        return next(r for r in reversed(self.received) if getattr(r[0], "name", "") == "SUCCESS")

    def close(self):
        self.server.unsubscribe_incoming_mission(self._handle)
        self.server.destroy()
        self._mavsdk.destroy()


class ArduPilotDouble(threading.Thread):
    """A vehicle that behaves like ArduPlane's mission protocol (see module docstring)."""

    def __init__(self, gcs_port: int, *, capacity: int = 10_000, deny: bool = False, signing_key: bytes | None = None,
                 home=(0, 0, 0.0), gcs_heartbeat_first: bool = False, system_id: int = 1):
        super().__init__(daemon=True)
        from pymavlink import mavutil

        self.m = mavutil.mavlink
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}", source_system=system_id,
                                               source_component=1, dialect="ardupilotmega")
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=lambda *a: False)
        self.system_id = system_id
        self.capacity = capacity
        self.deny = deny
        self.home = home
        self.gcs_heartbeat_first = gcs_heartbeat_first
        self.mission: list[tuple] = [self._home_row()]
        self.requests_sent = {"MISSION_REQUEST": 0}
        self._halt = threading.Event()
        self._incoming: dict | None = None

    def _home_row(self):
        lat, lon, alt = self.home
        return (0, 16, 0, 0.0, 0.0, 0.0, 0.0, lat, lon, alt, 1)  # seq, cmd, frame, p1-p4, x, y, z, autocontinue

    def stop(self):
        self._halt.set()
        self.join(2.0)
        self.conn.close()

    def _request(self, seq: int):
        self.conn.mav.mission_request_send(self._gcs[0], self._gcs[1], seq, 0)  # deprecated msg 40, as ArduPilot
        self.requests_sent["MISSION_REQUEST"] += 1

    def run(self):
        last_hb = 0.0
        self._gcs = (255, 190)
        while not self._halt.is_set():
            now = time.monotonic()
            if now - last_hb > 0.5:
                last_hb = now
                if self.gcs_heartbeat_first:
                    # another ground station on the same link (sysid 250): must be ignored
                    self.conn.mav.srcSystem = 250
                    self.conn.mav.heartbeat_send(self.m.MAV_TYPE_GCS, self.m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    self.conn.mav.srcSystem = self.system_id
                self.conn.mav.heartbeat_send(self.m.MAV_TYPE_FIXED_WING, self.m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3)
            if self._incoming is not None and now - self._incoming["t"] > 0.1:
                self._incoming["t"] = now
                self._request(self._incoming["next"])  # ArduPilot re-requests on silence
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if getattr(msg, "target_system", self.system_id) not in (0, self.system_id):
                continue
            self._gcs = (msg.get_srcSystem(), msg.get_srcComponent())
            self._handle(msg)

    def _handle(self, msg):
        kind = msg.get_type()
        if kind == "MISSION_COUNT" and msg.mission_type == 0:
            if self.deny:
                self.conn.mav.mission_ack_send(*self._gcs, self.m.MAV_MISSION_DENIED, 0)
            elif msg.count > self.capacity:
                self.conn.mav.mission_ack_send(*self._gcs, self.m.MAV_MISSION_NO_SPACE, 0)
            elif msg.count <= 1:
                self.mission = [self._home_row()]
                self.conn.mav.mission_ack_send(*self._gcs, self.m.MAV_MISSION_ACCEPTED, 0)
            else:
                self._incoming = {"count": msg.count, "next": 0, "rows": [], "t": time.monotonic()}
                self._request(0)
        elif kind == "MISSION_ITEM_INT" and self._incoming is not None and msg.mission_type == 0:
            inc = self._incoming
            if msg.seq != inc["next"]:
                return  # duplicates and out-of-order items are ignored; the re-request recovers
            if msg.seq == 0:
                row = self._home_row()  # ArduPilot keeps its own home at seq 0
            else:
                frame = {6: 3, 5: 0, 11: 10}.get(msg.frame, msg.frame)
                if msg.command >= 100 and msg.command not in (189, 192, 195, 201):
                    frame = 0  # DO items come back with frame 0
                row = (msg.seq, msg.command, frame, msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y,
                       round(msg.z * 100) / 100.0, msg.autocontinue)  # altitude stored in cm
            inc["rows"].append(row)
            inc["next"] += 1
            inc["t"] = time.monotonic()
            if inc["next"] == inc["count"]:
                self.mission = inc["rows"]
                self._incoming = None
                self.conn.mav.mission_ack_send(*self._gcs, self.m.MAV_MISSION_ACCEPTED, 0)
            else:
                self._request(inc["next"])
        elif kind == "MISSION_REQUEST_LIST" and msg.mission_type == 0:
            self.conn.mav.mission_count_send(*self._gcs, len(self.mission), 0)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.mission_type == 0 and self._incoming is None:
            if 0 <= msg.seq < len(self.mission):
                r = self.mission[msg.seq]
                self.conn.mav.mission_item_int_send(*self._gcs, r[0], r[2], r[1], 0, r[10], r[3], r[4], r[5], r[6],
                                                    r[7], r[8], r[9], 0)


class LossyRelay(threading.Thread):
    """Seeded UDP relay between an initiator (who sends first) and a fixed destination.

    Per direction: each datagram is dropped with ``drop``, else sent twice with
    ``duplicate``, and held back until the next datagram (swapping their order) with
    ``reorder``.  ``set_loss(1.0)`` cuts the link entirely.
    """

    def __init__(self, destination_port: int, *, drop: float = 0.0, duplicate: float = 0.0, reorder: float = 0.0,
                 seed: int = 0):
        super().__init__(daemon=True)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.dest = ("127.0.0.1", destination_port)
        self.initiator = None
        self.drop, self.duplicate, self.reorder = drop, duplicate, reorder
        self._rng = {"up": random.Random(seed), "down": random.Random(seed + 1)}
        self._held = {"up": None, "down": None}
        self.counts = {"up": 0, "down": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
        self._halt = threading.Event()

    def set_loss(self, drop: float):
        self.drop = drop

    def _emit(self, direction: str, data: bytes):
        sock, addr = (self.back, self.dest) if direction == "up" else (self.front, self.initiator)
        if addr is None:
            return
        rng = self._rng[direction]
        if rng.random() < self.drop:
            self.counts["dropped"] += 1
            return
        copies = 2 if rng.random() < self.duplicate else 1
        self.counts["duplicated"] += copies - 1
        if self._held[direction] is None and rng.random() < self.reorder:
            self._held[direction] = data
            self.counts["reordered"] += 1
            return
        for _ in range(copies):
            sock.sendto(data, addr)
        held, self._held[direction] = self._held[direction], None
        if held is not None:
            sock.sendto(held, addr)
        self.counts[direction] += 1

    def run(self):
        while not self._halt.is_set():
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            if not ready:
                for direction, held in list(self._held.items()):  # release a packet held too long
                    if held is not None:
                        self._held[direction] = None
                        sock, addr = (self.back, self.dest) if direction == "up" else (self.front, self.initiator)
                        if addr is not None:
                            sock.sendto(held, addr)
                continue
            for sock in ready:
                data, addr = sock.recvfrom(65535)
                if sock is self.front:
                    self.initiator = addr
                    self._emit("up", data)
                else:
                    self._emit("down", data)

    def stop(self):
        self._halt.set()
        self.join(2.0)
        self.front.close()
        self.back.close()
