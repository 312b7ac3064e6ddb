"""A MAVLink connection for mission transfer: URL handling, heartbeats, autopilot discovery, signing.

URLs are pymavlink's: ``udpout:HOST:PORT`` sends to a listening vehicle, ``udpin:HOST:PORT``
listens for a vehicle that is the UDP client (ArduPilot SITL's ``--serial0
udpclient:127.0.0.1:14550`` and most radio bridges); ``tcp:HOST:PORT`` and serial devices
work too.  MAVSDK-style ``udpin://HOST:PORT`` is accepted and rewritten.

The link sends a GCS heartbeat once a second while it waits (a vehicle on ``udpin`` only
learns the ground station's address from its first packet) and discovers the autopilot
from its heartbeats, ignoring ground stations and other non-autopilot components.
"""

from __future__ import annotations

import collections
import hashlib
import os
import re
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from uavplan.errors import InputError, UploadError


def _load_pymavlink():
    """pymavlink's mavutil with the MAVLink 2 ardupilotmega dialect (signing, mission_type) — the process's
    environment left as it was: pymavlink picks the wire protocol from ``MAVLINK20`` when a dialect is loaded and
    sets ``MAVLINK_DIALECT`` on import, so both are set only while it loads.  Every connection then speaks MAVLink 2
    (the dialect module's WIRE_PROTOCOL_VERSION), and pymavlink's own switch on hearing MAVLink 2, which sets
    ``MAVLINK20`` process-wide, is never taken."""
    saved = {name: os.environ.get(name) for name in ("MAVLINK20", "MAVLINK_DIALECT")}
    os.environ["MAVLINK20"] = "1"
    try:
        from pymavlink import mavutil as module

        module.set_dialect("ardupilotmega")
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
    return module


mavutil = _load_pymavlink()

__all__ = ["Target", "MavLink", "LinkUrl", "load_signing_key", "normalise_url", "parse_url", "AUTOPILOT_NAMES"]

MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
AUTOPILOT_NAMES = {3: "ardupilot", 12: "px4"}


SERIAL_BAUDS = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000,
                2000000, 3000000)
_FORMS = "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial device (/dev/ttyUSB0[,BAUD], COM3[,BAUD])"


@dataclass(frozen=True)
class LinkUrl:
    """A validated ``--connect`` URL: ``kind`` is udpin/udpout/tcp/tcpin/serial."""

    kind: str
    host: str | None = None
    port: int | None = None
    device: str | None = None
    baud: int = 115200

    @property
    def pymavlink(self) -> str:
        if self.kind == "serial":
            assert self.device is not None      # parse_url gives a serial link its device
            return self.device
        return f"{self.kind}:{self.host}:{self.port}"


def parse_url(url: str, *, resolve: bool = True) -> LinkUrl:
    """Validate a ``--connect`` URL before anything is opened: the form, the port range (1-65535),
    the host (resolved, for the kinds that send to it), the serial device (it exists; the baud
    rate is a standard one).  MAVSDK-style ``udpin://h:p`` is accepted as well as pymavlink's
    ``udpin:h:p``; ``udp:`` means ``udpin:``.  Raises :class:`InputError` naming the fix."""
    import socket

    text = url.strip()
    m = re.fullmatch(r"(udpin|udpout|udp|tcp|tcpin)(?:://|:)(.*)", text)
    if m:
        kind = {"udp": "udpin"}.get(m.group(1), m.group(1))
        if m.group(2).startswith("[") or m.group(2).count(":") > 1:
            raise InputError(f"--connect {url!r}: IPv6 addresses are not supported (pymavlink links are IPv4); "
                             "give an IPv4 address or a host name")
        hp = re.fullmatch(r"([^:]*):([^:]*)", m.group(2))
        if hp is None or not hp.group(1):
            raise InputError(f"--connect {url!r}: expected {kind}:HOST:PORT, e.g. {kind}:127.0.0.1:14550")
        host, port_text = hp.group(1), hp.group(2)
        if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
            raise InputError(f"--connect {url!r}: port {port_text!r} must be an integer in 1-65535")
        if resolve:
            try:
                socket.getaddrinfo(host, int(port_text), socket.AF_INET, socket.SOCK_DGRAM if kind.startswith("udp")
                                   else socket.SOCK_STREAM)
            except (socket.gaierror, UnicodeError):
                raise InputError(f"--connect {url!r}: host {host!r} cannot be resolved; give an IP address or a "
                                 "name this machine resolves") from None
        return LinkUrl(kind=kind, host=host, port=int(port_text))
    if "://" in text or re.fullmatch(r"[a-z]+:.*", text) and not re.fullmatch(r"COM\d+(,\d+)?", text):
        raise InputError(f"--connect {url!r}: unknown link type; expected {_FORMS}")
    device, _, baud_text = text.partition(",")
    if not device:
        raise InputError(f"--connect {url!r}: expected {_FORMS}")
    baud = 115200
    if baud_text:
        if not baud_text.isdigit() or int(baud_text) not in SERIAL_BAUDS:
            raise InputError(f"--connect {url!r}: baud rate {baud_text!r} is not one of "
                             f"{', '.join(map(str, SERIAL_BAUDS))}")
        baud = int(baud_text)
    if not re.fullmatch(r"COM\d+", device) and not os.path.exists(device):
        raise InputError(f"--connect {url!r}: serial device {device} does not exist; expected {_FORMS}")
    if os.path.isdir(device) or os.path.isfile(device):
        raise InputError(f"--connect {url!r}: {device} is a {'directory' if os.path.isdir(device) else 'file'}, "
                         f"not a serial device; expected {_FORMS}")
    return LinkUrl(kind="serial", device=device, baud=baud)


def normalise_url(url: str) -> str:
    """The pymavlink form of a validated ``--connect`` URL (see :func:`parse_url`)."""
    return parse_url(url, resolve=False).pymavlink


def load_signing_key(path: str | Path) -> bytes:
    """A 32-byte MAVLink 2 signing key from a file: 32 raw bytes, 64 hex digits, or a passphrase
    (hashed with SHA-256, as MAVProxy's ``signing setup`` does).  The key is never printed."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputError(f"--signing-key-file {p}: cannot read: {exc.strerror}") from None
    if len(raw) == 32:
        return raw
    text = raw.decode("utf-8", errors="replace").strip()
    if not text:
        raise InputError(f"--signing-key-file {p}: file is empty")
    if re.fullmatch(r"[0-9a-fA-F]{64}", text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode("utf-8")).digest()


@dataclass(frozen=True)
class Target:
    """The discovered autopilot: MAVLink ids, MAV_AUTOPILOT and MAV_TYPE."""

    system: int
    component: int
    autopilot: int
    vehicle_type: int

    @property
    def flavour(self) -> str | None:
        return AUTOPILOT_NAMES.get(self.autopilot)


class MavLink:
    """A pymavlink connection with the timing the mission protocol needs.

    Parameters
    ----------
    url : str — see module docstring
    source_system, source_component : int — our ids (255/190 = a mission planner GCS)
    signing_key : bytes or None — enables MAVLink 2 signing checks of incoming messages
    sign : bool — also sign what we send (needs ``signing_key``)
    """

    def __init__(self, url: str, *, source_system: int = 255, source_component: int = 190,
                 signing_key: bytes | None = None, sign: bool = False):
        self.link_url = parse_url(url)
        self.url = self.link_url.pymavlink
        if sign and signing_key is None:
            raise InputError("--sign needs --signing-key-file")
        self.conn = self._open(source_system, source_component)
        self.mav = self.conn.mav
        self.mavlink = mavutil.mavlink
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=sign)
        self._last_heartbeat = 0.0
        self.sent = 0
        self.received = 0
        self.backlog: collections.deque | None = None   # see keep_others()
        self._answer_timesync()

    def _answer_timesync(self) -> None:
        """Answer the vehicle's TIMESYNC requests (``tc1 = 0``) with our clock and its ``ts1``, as MAVSDK and
        ArduPilot do, whatever message the caller is waiting for: the answer says "everything you sent before
        ``ts1`` is read", which ``uavplan sim-vehicle --lockstep`` paces its clock by."""
        post = self.conn.post_message
        mav = self.conn.mav

        def answer_and_post(msg):
            if (msg.get_type() == "TIMESYNC" and msg.tc1 == 0 and msg.get_srcSystem() != mav.srcSystem
                    and getattr(msg, "target_system", 0) in (0, mav.srcSystem)):   # MAVLink 2's extension, if any
                try:
                    mav.timesync_send(time.monotonic_ns(), msg.ts1)
                except OSError:
                    pass              # a link going down: the next receive reports it
            post(msg)

        self.conn.post_message = answer_and_post

    def _open(self, source_system: int, source_component: int):
        """Open the pymavlink connection.  pymavlink's own prints (each TCP connect retry's
        "Connection refused sleeping") are swallowed: stdout stays machine-readable and a
        failure is the one line of the error raised here."""
        import contextlib
        import io

        # no dialect= here: pymavlink would load it again under the environment's MAVLINK20 (MAVLink 1 without it);
        # the MAVLink 2 ardupilotmega dialect is loaded once, at import (_load_pymavlink)
        kw: dict[str, Any] = {"source_system": source_system, "source_component": source_component}
        if self.link_url.kind == "serial":
            kw["baud"] = self.link_url.baud
        if self.link_url.kind == "tcp":
            kw.update(retries=3, reconnect_delay=0.5)
        else:
            kw["autoreconnect"] = True
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                return mavutil.mavlink_connection(self.url, **kw)
        except ImportError:
            raise UploadError(f"{self.url}: serial links need pyserial: pip install pyserial") from None
        except OSError as exc:  # includes serial.SerialException and ConnectionRefusedError
            reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
            raise UploadError(f"{self.url}: cannot open the connection: {reason}") from None
        except ValueError as exc:
            raise UploadError(f"{self.url}: cannot open the connection: {exc}") from None

    def record(self, path) -> None:
        """Record every message received from now on into a telemetry log (``.tlog``, as MAVProxy and
        QGroundControl write one: each message's bytes after its 8-byte big-endian UNIX time in us)."""
        self._tlog: BinaryIO | None = open(path, "wb")
        post = self.conn.post_message

        def record_and_post(msg):
            if msg.get_type() != "BAD_DATA":
                self._tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + msg.get_msgbuf())
            post(msg)

        self.conn.post_message = record_and_post

    def close(self) -> None:
        tlog = getattr(self, "_tlog", None)
        if tlog is not None:
            tlog.close()
            self._tlog = None
        try:
            self.conn.close()
        except OSError:
            pass

    def __enter__(self) -> "MavLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def heartbeat(self, *, force: bool = False) -> None:
        """Send our GCS heartbeat if a second has passed since the last one."""
        now = time.monotonic()
        if force or now - self._last_heartbeat >= 1.0:
            self._last_heartbeat = now
            try:
                self.mav.heartbeat_send(self.mavlink.MAV_TYPE_GCS, self.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            except OSError:
                pass  # udpin before the vehicle's first packet has no peer yet

    def send(self, msg) -> None:
        try:
            self.mav.send(msg)
        except OSError as exc:
            raise UploadError(f"{self.url}: send failed: {exc.strerror or exc}") from None
        self.sent += 1

    def keep_others(self) -> None:
        """From now on a reader waiting for some ``types`` (a mission upload in flight) leaves every other message in
        a backlog, which the next ``recv(None)`` returns first, in order: a flight monitor that uploads a mission
        while the vehicle flies loses none of its telemetry."""
        if self.backlog is None:
            self.backlog = collections.deque(maxlen=50_000)

    def recv(self, types: list[str] | None, timeout_s: float):
        """The next message of ``types`` within ``timeout_s`` (None on silence); heartbeats continue."""
        if types is None and self.backlog:
            return self.backlog.popleft()
        wanted = {types} if isinstance(types, str) else (set(types) if types is not None else None)
        deadline = time.monotonic() + timeout_s
        while True:
            self.heartbeat()
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            keep = self.backlog is not None and wanted is not None
            msg = self.conn.recv_match(type=None if keep else types, blocking=True, timeout=min(left, 0.2))
            if msg is not None and msg.get_type() != "BAD_DATA":
                self.received += 1
                if keep and wanted is not None and self.backlog is not None and msg.get_type() not in wanted:
                    self.backlog.append(msg)
                    continue
                return msg

    def wait_autopilot(self, *, timeout_s: float = 10.0, target_system: int | None = None,
                       target_component: int | None = None) -> Target:
        """Wait for an autopilot heartbeat (ground stations and non-autopilot components ignored)."""
        heard = []
        deadline = time.monotonic() + timeout_s
        self.heartbeat(force=True)
        while time.monotonic() < deadline:
            msg = self.recv(["HEARTBEAT"], deadline - time.monotonic())
            if msg is None:
                break
            system_id, component_id = msg.get_srcSystem(), msg.get_srcComponent()
            if msg.type == MAV_TYPE_GCS or msg.autopilot == MAV_AUTOPILOT_INVALID:
                heard.append(f"{system_id}/{component_id} (not an autopilot)")
                continue
            if target_system is not None and system_id != target_system:
                heard.append(f"{system_id}/{component_id}")
                continue
            if target_component is not None and component_id != target_component:
                heard.append(f"{system_id}/{component_id}")
                continue
            return Target(system_id, component_id, msg.autopilot, msg.type)
        want = "" if target_system is None else f" with system id {target_system}"
        want += "" if target_component is None else f" component {target_component}"
        others = f"; heard {', '.join(sorted(set(heard)))}" if heard else "; heard nothing"
        raise UploadError(f"{self.url}: no autopilot heartbeat{want} within {timeout_s:g} s{others}; "
                          "check the URL (udpin for a vehicle that connects to us, udpout for one that listens), "
                          "--target-system and signing")
