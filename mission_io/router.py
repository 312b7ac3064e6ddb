"""One MAVLink link for a whole fleet: the vehicles on one UDP port, told apart by system id, each routed to the
ground-station process that flies it.

What QGroundControl, MAVProxy and mavlink-router users run: one radio, or one UDP port (14550), that every vehicle
sends to.  A campaign flies each sortie by its own ``uavplan fly`` process, and a UDP port has one listener; so
:class:`FleetRouter` listens on the shared port, learns each vehicle's address from its packets (the system id in
every MAVLink 1/2 frame, pymavlink's parser), and gives each flying sortie an endpoint of its own: the sortie's
``fly --connect udpin:127.0.0.1:PORT`` hears exactly its vehicle's packets, and what it sends goes back to that
vehicle alone — as mavlink-router's UDP endpoints with a system-id filter.  Packets of a vehicle no sortie is
flying are counted and dropped (a landed vehicle's heartbeat between sorties).
"""

from __future__ import annotations

import selectors
import socket
import threading

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mission_io.link import parse_url
from uavplan.errors import InputError

__all__ = ["FleetRouter"]


def _free_local_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class _Endpoint:
    """One sortie's side: a socket the router sends its vehicle's packets from, to the sortie's listening port."""

    def __init__(self, system_id: int) -> None:
        self.system_id = system_id
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.fly_port = _free_local_port()
        self.to_vehicle = 0
        self.from_vehicle = 0

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.fly_port}"


class FleetRouter:
    """The fleet's shared link (``udpin:HOST:PORT``: the vehicles send to it) routed by system id."""

    def __init__(self, url: str) -> None:
        link = parse_url(url)
        kind, _, rest = link.pymavlink.partition(":")
        host, _, port = rest.rpartition(":")
        if kind != "udpin" or not port.isdigit():
            raise InputError(f"--connect {url} --shared-link: the fleet's one link is a UDP port the vehicles send to "
                             "(udpin:HOST:PORT, e.g. udpin:0.0.0.0:14550)")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host or "0.0.0.0", int(port)))
        except OSError as exc:
            self.sock.close()
            raise InputError(f"--connect {url}: cannot listen on UDP port {port} ({exc.strerror}); is another "
                             "ground station on it?") from None
        self.sock.setblocking(False)
        self.vehicles: dict[int, tuple[str, int]] = {}       # system id -> its address
        self.endpoints: dict[int, _Endpoint] = {}
        self.dropped = 0
        self._parsers: dict[tuple[str, int], mavlink2.MAVLink] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.sel = selectors.DefaultSelector()
        self.sel.register(self.sock, selectors.EVENT_READ, None)
        self.thread = threading.Thread(target=self._run, name="uavplan-fleet-router", daemon=True)
        self.thread.start()

    def endpoint(self, system_id: int) -> str:
        """The ``--connect`` URL of the sortie that flies vehicle ``system_id`` (replacing the one before it)."""
        with self._lock:
            old = self.endpoints.pop(system_id, None)
            if old is not None:
                self.sel.unregister(old.sock)
                old.sock.close()
            ep = _Endpoint(system_id)
            self.endpoints[system_id] = ep
            self.sel.register(ep.sock, selectors.EVENT_READ, ep)
        return ep.url

    def release(self, system_id: int) -> None:
        with self._lock:
            ep = self.endpoints.pop(system_id, None)
            if ep is not None:
                self.sel.unregister(ep.sock)
                ep.sock.close()

    def _systems(self, addr: tuple[str, int], data: bytes) -> set[int]:
        mav = self._parsers.get(addr)
        if mav is None:
            mav = self._parsers[addr] = mavlink2.MAVLink(None)
            mav.robust_parsing = True
        try:
            msgs = mav.parse_buffer(data) or []
        except mavlink2.MAVError:
            return set()
        return {int(m.get_srcSystem()) for m in msgs if m.get_type() != "BAD_DATA"}

    def _from_vehicles(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except OSError:
                return
            systems = self._systems(addr, data)
            with self._lock:
                for sid in systems:
                    self.vehicles[sid] = addr
                targets = [self.endpoints[sid] for sid in systems if sid in self.endpoints]
            if not targets:
                self.dropped += 1
            for ep in targets:
                try:
                    ep.sock.sendto(data, ("127.0.0.1", ep.fly_port))
                    ep.from_vehicle += 1
                except OSError:          # the sortie's fly is not listening yet, or has ended
                    pass

    def _from_sortie(self, ep: _Endpoint) -> None:
        while True:
            try:
                data = ep.sock.recv(65536)
            except OSError:
                return
            with self._lock:
                addr = self.vehicles.get(ep.system_id)
            if addr is not None:
                self.sock.sendto(data, addr)
                ep.to_vehicle += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            for key, _ in self.sel.select(timeout=0.05):
                if key.data is None:
                    self._from_vehicles()
                else:
                    self._from_sortie(key.data)

    def close(self) -> None:
        self._stop.set()
        self.thread.join(2.0)
        with self._lock:
            for ep in self.endpoints.values():
                ep.sock.close()
            self.endpoints.clear()
        self.sock.close()
        self.sel.close()
