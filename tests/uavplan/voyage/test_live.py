"""The live AIS sources over real sockets and files: UDP datagrams (several sentences each), a TCP stream cut mid-line
and closed by the server (reconnected), a file replayed on a clock, and the reports due only when the flight's clock
reaches their tag-block time.  Positions are checked against the generator's own numbers (to AIS's resolution,
1/10000 minute), not against a decode of the same encoder."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from uavplan.errors import InputError
from uavplan.voyage.live import FileReplay, LiveShips, open_ais_source

from ...conftest import free_udp_port
from ...live_ais import nmea_position

T0 = 1_780_000_000
RES_DEG = 1.0 / 600_000.0          # AIS position resolution: 1/10000 min


def _lines(n: int, mmsi: int = 367000001, step_s: int = 10):
    """(t, line, lat, lon) of ``n`` reports heading north-east."""
    return [(T0 + k * step_s, nmea_position(mmsi, T0 + k * step_s, 36.0 + k * 1e-3, 121.0 + k * 1e-3, 9.0, 45.0),
             36.0 + k * 1e-3, 121.0 + k * 1e-3) for k in range(n)]


def _poll_until(src, ships, now, want: int, timeout_s: float = 5.0):
    got = []
    end = time.monotonic() + timeout_s
    while len(got) < want and time.monotonic() < end:
        got += ships.feed(src.poll(now), now)
        time.sleep(0.01)
    return got


def test_udp_datagrams_of_several_sentences_and_reports_held_until_their_time():
    port = free_udp_port()
    src = open_ais_source(f"udp://127.0.0.1:{port}")
    ships = LiveShips(source=src.url)
    lines = _lines(6)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for k in range(0, 6, 3):            # three sentences per datagram, as OpenCPN forwards them
            tx.sendto("\r\n".join(ln for _, ln, _, _ in lines[k:k + 3]).encode(), ("127.0.0.1", port))
        got = _poll_until(src, ships, T0 + 25, 3)         # the clock at T0 + 25 s: reports 0, 1, 2 are due
        assert [r.t_unix_s for r in got] == [T0, T0 + 10, T0 + 20]
        assert len(ships.waiting) == 3                    # the rest are stamped later than the flight's clock
        later = ships.feed(src.poll(T0 + 60), T0 + 60)
        assert [r.t_unix_s for r in later] == [T0 + 30, T0 + 40, T0 + 50] and not ships.waiting
        for r, (_, _, lat, lon) in zip(got + later, lines):
            assert abs(r.lat_deg - lat) <= RES_DEG and abs(r.lon_deg - lon) <= RES_DEG
            assert r.sog_m_s == pytest.approx(9.0, abs=0.06) and r.cog_deg == pytest.approx(45.0, abs=0.1)
    finally:
        tx.close()
        src.close()


def test_a_report_without_a_time_is_stamped_on_arrival_and_a_corrupt_one_is_counted():
    port = free_udp_port()
    src = open_ais_source(f"udp://:{port}")
    ships = LiveShips(source=src.url)
    bare = _lines(1)[0][1].split("\\")[-1]          # the sentence without its tag block
    corrupt = bare[:-2] + ("00" if not bare.endswith("00") else "11")
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        tx.sendto(f"{bare}\n{corrupt}\n".encode(), ("127.0.0.1", port))
        got = _poll_until(src, ships, T0 + 123.0, 1)
        assert len(got) == 1 and got[0].t_unix_s == T0 + 123.0
        assert [why for _, why in ships.dropped] == ["checksum"]
    finally:
        tx.close()
        src.close()


@pytest.mark.slow
def test_tcp_stream_cut_mid_line_then_closed_and_reconnected():
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(2)
    port = server.getsockname()[1]
    lines = [ln + "\r\n" for _, ln, _, _ in _lines(5)]
    first = "".join(lines[:2]) + lines[2][:20]           # two lines and the start of a third, in pieces

    def serve():
        conn, _ = server.accept()
        for k in range(0, len(first), 17):
            conn.sendall(first[k:k + 17].encode())
            time.sleep(0.01)
        time.sleep(0.2)
        conn.close()                                      # the server goes away mid-line
        conn, _ = server.accept()                         # and is back: the reconnection hears what follows
        conn.sendall("".join(lines[3:]).encode())
        time.sleep(0.5)
        conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    src = open_ais_source(f"tcp://127.0.0.1:{port}")
    src.RETRY_S = 0.1
    ships = LiveShips(source=src.url)
    try:
        got = _poll_until(src, ships, T0 + 100, 4)
        assert [r.t_unix_s for r in got] == [T0, T0 + 10, T0 + 30, T0 + 40]    # the cut line is lost with its link
        assert any("closed the connection" in n for n in src.notes) and any("reconnected" in n for n in src.notes)
    finally:
        src.close()
        server.close()
        thread.join(2.0)


def test_a_file_is_replayed_on_the_flights_clock(tmp_path):
    lines = _lines(5)
    path = tmp_path / "voyage.nmea"
    path.write_text("# a recording\n" + "\n".join(ln for _, ln, _, _ in lines) + "\n")
    src = open_ais_source(str(path))
    assert isinstance(src, FileReplay)
    ships = LiveShips(source=src.url)
    assert ships.feed(src.poll(T0 - 1), T0 - 1) == []
    assert [r.t_unix_s for r in ships.feed(src.poll(T0 + 15), T0 + 15)] == [T0, T0 + 10]
    assert [r.t_unix_s for r in ships.feed(src.poll(T0 + 1e6), T0 + 1e6)] == [T0 + 20, T0 + 30, T0 + 40]


@pytest.mark.parametrize("spec, needle", [
    ("udp:14550", "udp://HOST:PORT"),
    ("udp://:99999", "1-65535"),
    ("nowhere.nmea", "no such file"),
    ("/dev/ttyUSB_none", "serial device"),
    ("serial:///dev/ttyUSB_none?rate=9600", "?baud=N"),
])
def test_a_source_that_cannot_be_opened_is_named_with_the_fix(spec, needle):
    with pytest.raises(InputError, match=None) as exc:
        open_ais_source(spec)
    assert needle in str(exc.value) and spec in str(exc.value)


def test_a_file_without_times_cannot_be_replayed(tmp_path):
    bare = _lines(1)[0][1].split("\\")[-1]
    path = tmp_path / "untimed.nmea"
    path.write_text(bare + "\n")
    with pytest.raises(InputError, match="needs each sentence's time"):
        open_ais_source(str(path))


def test_an_impossible_jump_and_an_old_report_are_dropped():
    ships = LiveShips(source="test")
    a = nmea_position(1, T0, 36.0, 121.0, 9.0, 0.0)
    far = nmea_position(1, T0 + 10, 36.5, 121.0, 9.0, 0.0)          # 55 km in 10 s
    old = nmea_position(1, T0 - 5, 36.0, 121.0, 9.0, 0.0)
    got = ships.feed([(a, T0), (far, T0)], T0 + 20)
    got += ships.feed([(old, T0 + 20)], T0 + 20)                     # heard late, older than what we have
    assert [r.t_unix_s for r in got] == [T0]
    assert sorted(why for _, why in ships.dropped) == ["impossible jump from the vessel's last report",
                                                      "not newer than the vessel's last report"]


def test_a_serial_device_delivers_its_lines(tmp_path):
    """A pseudo-terminal stands in for a receiver's serial port: the kernel's tty, opened by pyserial as a device."""
    import os
    import pty

    master, slave = pty.openpty()
    src = open_ais_source(f"serial://{os.ttyname(slave)}?baud=38400")
    ships = LiveShips(source=src.url)
    lines = _lines(3)
    try:
        data = "".join(ln + "\r\n" for _, ln, _, _ in lines).encode()
        os.write(master, data[:50])                  # a line arrives in pieces, as at 38400 baud
        time.sleep(0.05)
        os.write(master, data[50:])
        got = _poll_until(src, ships, T0 + 100, 3)
        assert [r.t_unix_s for r in got] == [T0, T0 + 10, T0 + 20]
    finally:
        src.close()
        os.close(master)
        os.close(slave)
