"""A live AIS feed: NMEA ``!AIVDM`` from UDP, TCP, a serial port, or a file replayed on the flight's clock.

:func:`open_ais_source` opens one of

- ``udp://HOST:PORT`` (``udp://:PORT``: every interface) — listen for datagrams, as OpenCPN, AIS-catcher, dAISy
  and most receivers send them (one or several sentences per datagram);
- ``tcp://HOST:PORT`` — connect to an AIS server (a receiver's or OpenCPN's TCP output) and read its lines; a
  dropped connection is re-made every 2 s;
- a serial device (``/dev/ttyUSB0``, ``COM3``, or ``serial:///dev/ttyUSB0?baud=38400``; 38400 baud, AIS's rate,
  by default) — a receiver's or a transponder's pilot plug;
- an NMEA file (tag-block ``c:`` or leading ISO times) — replayed on the flight's clock: each line becomes
  available when the flight's UTC reaches its time (tests, rehearsals, a recorded voyage).

Every source is polled (:meth:`AisSource.poll`, never blocking) from the flight's loop with the flight's UTC (the
vehicle's clock: at a simulator's speed-up, the simulated UTC).  A recording played to a flight at another time
keeps its timeline: :attr:`LiveShips.shift_s` (the flight's clock minus the reports') moves every stamped report
onto the flight's clock.  :class:`LiveShips` keeps each vessel's reports:
a report stamped (tag block) later than the flight's clock waits until its time, so a stream sent ahead of a
simulated clock is still received in order; a report without a time is stamped with its arrival.
"""

from __future__ import annotations

import math
import re
import socket
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from uavplan.errors import InputError, read_text_file
from uavplan.voyage.ais import MAX_SPEED_M_S, AisReadout, AisReport, NmeaDecoder, _time_and_sentence

__all__ = ["AisSource", "open_ais_source", "LiveShips", "SERIAL_BAUD"]

SERIAL_BAUD = 38400
"""AIS receivers' NMEA rate (IEC 61162-2)."""
_NET = re.compile(r"^(udp|tcp)://([^:/]*):(\d+)/?$")


class AisSource:
    """Lines of NMEA as they arrive; :meth:`poll` returns ``(line, arrival UTC)`` pairs without blocking, and
    :meth:`drain_notes` what the source has to say about itself (a dropped connection, a reconnection)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.notes: list[str] = []

    def drain_notes(self) -> list[str]:
        out, self.notes = self.notes, []
        return out

    def poll(self, now_utc_s: float) -> list[tuple[str, float]]:
        raise NotImplementedError

    def close(self) -> None:
        pass


class _Lines:
    """Bytes -> complete text lines (a stream's partial last line is kept for the next read)."""

    def __init__(self) -> None:
        self.rest = b""

    def split(self, data: bytes) -> list[str]:
        data = self.rest + data
        *lines, self.rest = data.replace(b"\r", b"\n").split(b"\n")
        return [ln.decode("ascii", errors="replace") for ln in lines if ln.strip()]


class UdpSource(AisSource):
    def __init__(self, host: str, port: int, url: str) -> None:
        super().__init__(url)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host or "0.0.0.0", port))
        except OSError as exc:
            self.sock.close()
            raise InputError(f"--ais {url}: cannot listen on UDP port {port} ({exc.strerror}); choose a free port")
        self.sock.setblocking(False)

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def poll(self, now_utc_s: float) -> list[tuple[str, float]]:
        out: list[tuple[str, float]] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except OSError:                      # nothing more now (BlockingIOError), or the socket closed
                return out
            out += [(ln, now_utc_s) for ln in _Lines().split(data + b"\n")]   # a datagram holds whole lines

    def close(self) -> None:
        self.sock.close()


class TcpSource(AisSource):
    RETRY_S = 2.0

    def __init__(self, host: str, port: int, url: str) -> None:
        super().__init__(url)
        self.addr, self._clock = (host or "127.0.0.1", port), time.monotonic
        self.sock: socket.socket | None = None
        self._lines = _Lines()
        self._next_try = -math.inf
        self._connect()
        if self.sock is None:
            raise InputError(f"--ais {url}: cannot connect to {self.addr[0]}:{port} ({self.notes[-1]}); "
                             "start the AIS server first or give its address")
        self.notes.clear()

    def _connect(self) -> None:
        self._next_try = self._clock() + self.RETRY_S
        try:
            s = socket.create_connection(self.addr, timeout=2.0)
        except OSError as exc:
            self.notes.append(exc.strerror or str(exc))
            return
        s.setblocking(False)
        self.sock, self._lines = s, _Lines()

    def poll(self, now_utc_s: float) -> list[tuple[str, float]]:
        if self.sock is None:
            if self._clock() >= self._next_try:
                self._connect()
                if self.sock is not None:
                    self.notes.append(f"AIS: reconnected to {self.url}")
            return []
        out: list[tuple[str, float]] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                data = b""
            if not data:                      # the server closed: try again later
                self.sock.close()
                self.sock = None
                self.notes.append(f"AIS: {self.url} closed the connection; reconnecting every {self.RETRY_S:g} s")
                return out
            out += [(ln, now_utc_s) for ln in self._lines.split(data)]

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()


class SerialSource(AisSource):
    def __init__(self, device: str, baud: int, url: str) -> None:
        import serial

        super().__init__(url)
        self._lines = _Lines()
        try:
            self.port = serial.Serial(device, baudrate=baud, timeout=0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise InputError(f"--ais {url}: cannot open the serial device {device} ({exc}); check the device and "
                             "that you may read it (the dialout group)") from None

    def poll(self, now_utc_s: float) -> list[tuple[str, float]]:
        data = self.port.read(65536)
        return [(ln, now_utc_s) for ln in self._lines.split(data)] if data else []

    def close(self) -> None:
        self.port.close()


class FileReplay(AisSource):
    """An NMEA file's lines, each released when the flight's UTC reaches its time (a line without a time goes out
    with the timed line before it: the second part of a multi-part message)."""

    def __init__(self, path: Path, url: str) -> None:
        super().__init__(url)
        text = read_text_file(path, InputError, "--ais file")
        self.lines: list[tuple[float, str]] = []
        scratch = AisReadout(source=url, kind="nmea")
        t_prev = None
        for line_no, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            usable, t_unix, _ = _time_and_sentence(line, f"{path}:{line_no}", scratch)
            t = t_unix if t_unix is not None else t_prev
            if t is None:
                raise InputError(f"--ais {path}:{line_no}: a replayed file needs each sentence's time (a tag block "
                                 "\\c:UNIX*hh\\ or a leading ISO time); this one has none")
            t_prev = t
            self.lines.append((float(t), line))
        if not self.lines:
            raise InputError(f"--ais {path}: no NMEA sentences in the file")
        self.lines.sort(key=lambda p: p[0])
        self.next = 0

    def poll(self, now_utc_s: float) -> list[tuple[str, float]]:
        out = []
        while self.next < len(self.lines) and self.lines[self.next][0] <= now_utc_s:
            out.append((self.lines[self.next][1], now_utc_s))
            self.next += 1
        return out


def open_ais_source(spec: str) -> AisSource:
    """The source ``spec`` names (see the module docstring); a clear :class:`InputError` when it cannot be opened."""
    m = _NET.match(spec)
    if m:
        kind, host, port = m.group(1), m.group(2), int(m.group(3))
        if not 0 < port < 65536:
            raise InputError(f"--ais {spec}: the port must be 1-65535")
        return UdpSource(host, port, spec) if kind == "udp" else TcpSource(host, port, spec)
    if spec.startswith(("udp:", "tcp:")):
        raise InputError(f"--ais {spec}: write udp://HOST:PORT (udp://:PORT to listen on every interface) or "
                         "tcp://HOST:PORT")
    if spec.startswith("serial://"):
        device, _, query = spec[len("serial://"):].partition("?")
        baud = SERIAL_BAUD
        for part in filter(None, query.split("&")):
            key, _, value = part.partition("=")
            if key != "baud" or not value.isdigit():
                raise InputError(f"--ais {spec}: the only option is ?baud=N, e.g. serial:///dev/ttyUSB0?baud=38400")
            baud = int(value)
        return SerialSource(device, baud, spec)
    path = Path(spec)
    if spec.startswith("/dev/") or re.fullmatch(r"COM\d+", spec):
        return SerialSource(spec, SERIAL_BAUD, spec)
    if not path.exists():
        raise InputError(f"--ais {spec}: no such file; give udp://HOST:PORT, tcp://HOST:PORT, a serial device or an "
                         "NMEA file to replay")
    return FileReplay(path, spec)


@dataclass
class LiveShips:
    """Every vessel's reports as the feed brings them, in time order on the flight's clock."""

    source: str
    shift_s: float = 0.0          # the flight's clock minus the reports' (a recording replayed: see LiveShip)
    decoder: NmeaDecoder = field(init=False)
    reports: dict[int, list[AisReport]] = field(default_factory=dict)
    waiting: list[AisReport] = field(default_factory=list)       # stamped after the flight's clock: not yet due
    dropped: list[tuple[str, str]] = field(default_factory=list)
    lines: int = 0

    def __post_init__(self) -> None:
        self.decoder = NmeaDecoder(self.source)

    def feed(self, lines: list[tuple[str, float]], now_utc_s: float) -> list[AisReport]:
        """Decode arrived lines; the reports now due (new, in time order)."""
        for line, arrived in lines:
            self.lines += 1
            got = self.decoder.feed(line, f"{self.source} line {self.lines}", arrived - self.shift_s)
            self.waiting += [replace(r, t_unix_s=r.t_unix_s + self.shift_s) for r in got]
        self.dropped = self.decoder.out.dropped
        due = sorted((r for r in self.waiting if r.t_unix_s <= now_utc_s + 1e-6), key=lambda r: r.t_unix_s)
        self.waiting = [r for r in self.waiting if r.t_unix_s > now_utc_s + 1e-6]
        new = []
        for r in due:
            kept = self.reports.setdefault(r.mmsi, [])
            if kept and r.t_unix_s <= kept[-1].t_unix_s + 1e-3:
                self.dropped.append((r.where, "not newer than the vessel's last report"))
                continue
            if kept and _jump_m_s(kept[-1], r) > MAX_SPEED_M_S:
                self.dropped.append((r.where, "impossible jump from the vessel's last report"))
                continue
            kept.append(r)
            new.append(r)
        return new

    def last(self, mmsi: int) -> AisReport | None:
        got = self.reports.get(mmsi)
        return got[-1] if got else None


def _jump_m_s(a: AisReport, b: AisReport) -> float:
    from pyproj import Geod

    _, _, dist_m = Geod(ellps="WGS84").inv(a.lon_deg, a.lat_deg, b.lon_deg, b.lat_deg)
    return 0.0 if dist_m <= 50.0 else dist_m / max(b.t_unix_s - a.t_unix_s, 1e-3)
