"""A campaign flown on the live ship: one AIS source heard for the whole campaign, its lines relayed to every sortie.

``uavplan fly campaign.json --ais SOURCE [--mmsi N] [--replan]`` flies every sortie as ``uavplan fly --ais`` flies one
(the ship against the plan's forecast logged, the departures said, with ``--replan`` the rest of the service
re-planned and uploaded in flight).  A network or serial source can be opened once only — a UDP port has one
listener, a serial port one reader — while two vehicles are in the air at every handover; so the campaign opens it
(:class:`AisRelay`) and forwards every line, as it arrives, to a local UDP port of each sortie in flight (``fly
--ais udp://127.0.0.1:PORT``).  An NMEA file is replayed by each sortie on its own flight's clock, as it is.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

from uavplan.voyage.live import AisSource, FileReplay, open_ais_source

__all__ = ["AisRelay", "ais_for_sorties"]

POLL_S = 0.02
"""How often the relay reads its source (wall seconds)."""


class AisRelay:
    """The campaign's one AIS source, every line forwarded to each subscribed sortie's UDP port."""

    def __init__(self, source: AisSource) -> None:
        self.source = source
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ports: list[int] = []
        self.lines = 0
        self.notes: list[str] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="uavplan-ais-relay", daemon=True)
        self.thread.start()

    def subscribe(self) -> str:
        """A new local UDP port for one sortie's ``fly --ais`` (free when chosen; lines go to it from now on)."""
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            port = int(probe.getsockname()[1])
        with self._lock:
            self.ports.append(port)
        return f"udp://127.0.0.1:{port}"

    def unsubscribe(self, url: str) -> None:
        port = int(url.rsplit(":", 1)[1])
        with self._lock:
            if port in self.ports:
                self.ports.remove(port)

    def _run(self) -> None:
        while not self._stop.is_set():
            lines = self.source.poll(time.time())
            self.notes += self.source.drain_notes()
            with self._lock:
                ports = list(self.ports)
            for line, _ in lines:
                data = (line + "\r\n").encode("ascii", "replace")
                for port in ports:
                    try:
                        self.sock.sendto(data, ("127.0.0.1", port))
                    except OSError:              # a sortie that ended: its port is gone
                        pass
                self.lines += 1
            self._stop.wait(POLL_S)

    def close(self) -> None:
        self._stop.set()
        self.thread.join(2.0)
        self.source.close()
        self.sock.close()


def ais_for_sorties(spec: str | None) -> tuple[AisRelay | None, str | None]:
    """(the relay, or None) and the ``--ais`` every sortie gets when none is needed (an NMEA file: each sortie
    replays it itself; no ``--ais``: none)."""
    if not spec:
        return None, None
    source = open_ais_source(spec)
    if isinstance(source, FileReplay):
        source.close()
        return None, str(Path(spec).resolve())
    return AisRelay(source), None
