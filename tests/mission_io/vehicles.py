"""Vehicle-side peers and a lossy link for the upload tests — all on loopback UDP.

* :class:`MavsdkVehicle` — MAVSDK's ``MissionRawServer`` (a real implementation of the
  vehicle side of the mission protocol), listening on a free port.
* :class:`ArduPilotDouble` — ArduPilot's own mission protocol, reply by reply
  (:mod:`mission_io.ardupilot_protocol`, transcribed from ``MissionItemProtocol.cpp``), behind a
  UDP client socket like ArduPlane SITL's; it can refuse with NO_SPACE / DENIED and require
  MAVLink 2 signing.
* :class:`LossyRelay` — a seeded UDP relay that drops, duplicates and reorders datagrams in
  each direction.
"""

from __future__ import annotations

import random
import select
import socket
import threading
import time

from mission_io.link import mavutil  # pymavlink with the MAVLink 2 dialect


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
    """A vehicle that answers the mission protocol as ArduPilot's source does, reply by reply, over a
    real UDP socket: the package's own vehicle end (:class:`mission_io.vehicle_side.VehicleEndpoint`,
    which ``uavplan sim-vehicle`` serves too) without the flight.

    Like ArduPlane SITL it is the UDP client, sends a fixed-wing ArduPilot heartbeat at 2 Hz and
    can require MAVLink 2 signing.  ``time_scale`` scales ArduPilot's 1 s re-request and 8 s
    give-up (tests run at 0.05: 0.05 s re-requests, a 0.4 s give-up).
    """

    def __init__(self, gcs_port: int, *, capacity: int = 10_000, deny: bool = False, signing_key: bytes | None = None,
                 home=(0, 0, 0.0), gcs_heartbeat_first: bool = False, system_id: int = 1, time_scale: float = 0.05):
        super().__init__(daemon=True)
        from mission_io.ardupilot_protocol import ArduPilotMissionProtocol
        from mission_io.vehicle_side import VehicleEndpoint

        self.m = mavutil.mavlink
        protocol = ArduPilotMissionProtocol(home=home, max_items=capacity, read_only=deny, time_scale=time_scale)
        self.endpoint = VehicleEndpoint(f"udpout:127.0.0.1:{gcs_port}", protocol, system_id=system_id,
                                        signing_key=signing_key)
        self.conn = self.endpoint.conn
        self.system_id = system_id
        self.gcs_heartbeat_first = gcs_heartbeat_first
        self.protocol = protocol
        self._halt = threading.Event()

    @property
    def mission(self):
        return self.protocol.mission

    @property
    def requests_sent(self):
        return {"MISSION_REQUEST": self.endpoint.requests_sent}

    @property
    def acks_sent(self):
        return self.endpoint.acks_sent

    def stop(self):
        self._halt.set()
        self.join(2.0)
        self.endpoint.close()

    def run(self):
        last_hb = 0.0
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
            self.endpoint.poll(time.monotonic, 0.02)


class LossyRelay(threading.Thread):
    """Seeded UDP relay between an initiator (who sends first) and a fixed destination.

    Per direction: each datagram is dropped with ``drop``, else sent twice with
    ``duplicate``, and held back until the next datagram (swapping their order) with
    ``reorder``.  ``set_loss(1.0)`` cuts the link entirely.
    """

    def __init__(self, destination_port: int, *, drop: float = 0.0, duplicate: float = 0.0, reorder: float = 0.0,
                 seed: int = 0, drop_if=None):
        super().__init__(daemon=True)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.dest = ("127.0.0.1", destination_port)
        self.initiator = None
        self.drop, self.duplicate, self.reorder = drop, duplicate, reorder
        self.drop_if = drop_if  # (direction, datagram) -> bool: drop this one on purpose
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
        if self.drop_if is not None and self.drop_if(direction, data):
            self.counts["dropped"] += 1
            return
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


def mavlink2_id(data: bytes) -> int | None:
    """The message id of a MAVLink 2 datagram (None for anything else)."""
    if len(data) < 10 or data[0] != 0xFD:
        return None
    return data[7] | data[8] << 8 | data[9] << 16


def first_accepted_ack_dropper(vehicle_direction: str):
    """A ``drop_if`` that drops the vehicle's first MISSION_ACK(ACCEPTED) — the lost final ACK.
    ``vehicle_direction``: the relay direction the vehicle sends in ("up" when it initiated)."""
    state = {"dropped": False}

    def drop_if(direction: str, data: bytes) -> bool:
        # MISSION_ACK (47): payload target_system, target_component, type, ... (trailing zeros truncated)
        if state["dropped"] or direction != vehicle_direction or mavlink2_id(data) != 47:
            return False
        payload = data[10:10 + data[1]]
        if (payload[2] if len(payload) > 2 else 0) == 0:
            state["dropped"] = True
            return True
        return False

    drop_if.state = state
    return drop_if


class SerialBridge(threading.Thread):
    """A pseudo-terminal whose other end is a UDP socket on ``gcs_port``: a serial link to a
    UDP vehicle (e.g. :class:`ArduPilotDouble`).  Open :attr:`device` as a serial port."""

    def __init__(self, gcs_port: int):
        import os
        import tty

        super().__init__(daemon=True)
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.device = os.ttyname(slave)
        self._slave = slave
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", gcs_port))
        self.vehicle = None
        self._halt = threading.Event()

    def run(self):
        import os

        while not self._halt.is_set():
            ready, _, _ = select.select([self.master, self.sock], [], [], 0.05)
            for src in ready:
                if src is self.sock:
                    data, self.vehicle = self.sock.recvfrom(65535)
                    os.write(self.master, data)
                else:
                    try:
                        data = os.read(self.master, 65535)
                    except OSError:
                        continue
                    if self.vehicle is not None:
                        self.sock.sendto(data, self.vehicle)

    def stop(self):
        import os

        self._halt.set()
        self.join(2.0)
        self.sock.close()
        os.close(self.master)
        os.close(self._slave)
